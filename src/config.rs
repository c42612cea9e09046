//! Every engine threshold in one documented place. A project's `project.toml` holds an
//! `[params]` table with these sections; anything left out takes the default documented here.
//! The CLI and the GUI both read and edit this one struct.

use serde::{Deserialize, Serialize};

/// All engine parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct EngineConfig {
    pub calibration: CalibrationConfig,
    pub triangulation: TriangulationConfig,
    pub features: FeatureConfig,
    pub matching: MatchingConfig,
    pub tracking: TrackingConfig,
    pub batch: BatchConfig,
}

impl EngineConfig {
    /// Checks the values that must lie in a range; returns the first offending field
    /// (`section.name`) and what is wrong. (Tracking's own values are checked by the tracker.)
    pub fn check(&self) -> std::result::Result<(), (String, String)> {
        let f = &self.features;
        let m = &self.matching;
        let t = &self.triangulation;
        let c = &self.calibration;
        let ranges: [(&str, f64, f64, f64); 17] = [
            ("features.canny_low", f.canny_low, 0.0, f64::MAX),
            ("features.canny_high", f.canny_high, 0.0, f64::MAX),
            ("features.crop_padding_px", f.crop_padding_px as f64, 0.0, 10_000.0),
            ("features.sift_contrast_threshold", f.sift_contrast_threshold, 0.0, f64::MAX),
            ("features.sift_edge_threshold", f.sift_edge_threshold, 0.0, f64::MAX),
            ("features.sift_octave_layers", f.sift_octave_layers as f64, 1.0, 100.0),
            ("features.sift_sigma", f.sift_sigma, 1e-6, f64::MAX),
            ("features.sift_full_resolution_max_px", f.sift_full_resolution_max_px as f64, 0.0, 100_000.0),
            ("features.sift_reuse_max_mean_abs_diff", f.sift_reuse_max_mean_abs_diff, 0.0, 255.0),
            ("features.sift_reuse_box_margin_px", f.sift_reuse_box_margin_px as f64, 0.0, 10_000.0),
            ("matching.ratio", m.ratio, 1e-9, 1.0),
            ("matching.max_sampson_px", m.max_sampson_px, 1e-9, f64::MAX),
            ("matching.centre_max_sampson_px", m.centre_max_sampson_px, 1e-9, f64::MAX),
            ("matching.association_max_residual_px", m.association_max_residual_px, 0.0, f64::MAX),
            ("triangulation.max_view_residual_px", t.max_view_residual_px, 1e-9, f64::MAX),
            ("triangulation.min_ray_angle_deg", t.min_ray_angle_deg, 0.0, 90.0),
            ("calibration.pnp_flag_residual_px", c.pnp_flag_residual_px, 0.0, f64::MAX),
        ];
        for (name, v, lo, hi) in ranges {
            if !(v.is_finite() && v >= lo && v <= hi) {
                let range = if hi == f64::MAX { format!("≥ {lo}") } else { format!("between {lo} and {hi}") };
                return Err((name.to_string(), format!("must be {range}, found {v}")));
            }
        }
        Ok(())
    }
}

/// Chessboard intrinsics, PnP extrinsics and bundle adjustment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// cornerSubPix `winSize`: half the side of the search window, pixels. Default 11 (a 23×23
    /// window), as OpenCV's calibration sample passes `(11, 11)`.
    pub subpix_half_window_px: i32,
    /// cornerSubPix stops after this many iterations (OpenCV sample: 30).
    pub subpix_max_iterations: i32,
    /// cornerSubPix stops when a corner moves less than this, pixels (OpenCV sample: 0.001).
    pub subpix_epsilon_px: f64,
    /// When calibrating from a video, use at most this many frames, spread evenly (more frames
    /// cost calibrateCamera time quadratically without improving a well-spread set).
    pub video_max_frames: usize,
    /// PnP: a point whose reprojection residual exceeds this is flagged in reports, pixels.
    pub pnp_flag_residual_px: f64,
    /// Bundle adjustment: also refine fx, fy, cx, cy of every camera (default: only poses and
    /// landmark positions; intrinsics come from a chessboard).
    pub refine_intrinsics: bool,
    /// Bundle adjustment: iterations of Levenberg–Marquardt at most.
    pub ba_max_iterations: usize,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            subpix_half_window_px: 11,
            subpix_max_iterations: 30,
            subpix_epsilon_px: 0.001,
            video_max_frames: 40,
            pnp_flag_residual_px: 5.0,
            refine_intrinsics: false,
            ba_max_iterations: 200,
        }
    }
}

/// N-view triangulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TriangulationConfig {
    /// Refine the DLT solution by minimising reprojection error (Levenberg–Marquardt).
    pub refine: bool,
    /// A view whose reprojection residual exceeds this is dropped (worst first) while at least
    /// two views remain, pixels. The paper reports 19.8 px mean error; 15 px keeps good views.
    pub max_view_residual_px: f64,
    /// Points whose rays meet at less than this angle are ill-conditioned and rejected, degrees.
    pub min_ray_angle_deg: f64,
    /// A triangulated bird must lie inside the box spanned by the project's known calibration
    /// points (the enclosure frame) grown by this margin, metres; a point outside the aviary is
    /// a wrong association. Negative turns the check off.
    pub volume_margin_m: f64,
    /// A bird triangulated from two views is dropped when more than this many other calibrated
    /// cameras should see it (it projects well inside their image) but have no detection box
    /// around that pixel: a ghost of a wrong association. Default 0: on the synthetic aviary
    /// (5 % missed detections, occlusions) 0 gave MOTA 0.55 against 0.39 with 1 and 0.30 with
    /// the check off; raise it where the detector misses many birds.
    pub max_views_without_box: usize,
}

impl Default for TriangulationConfig {
    fn default() -> Self {
        Self {
            refine: true,
            max_view_residual_px: 15.0,
            min_ray_angle_deg: 1.0,
            volume_margin_m: 0.2,
            max_views_without_box: 0,
        }
    }
}

/// What SIFT describes inside each detection's mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SiftInput {
    /// The grey image under the mask (default: descriptors see the bird's texture).
    #[default]
    GreyUnderMask,
    /// The paper's code: SIFT runs on the binary mask image itself (silhouette shape only).
    MaskImage,
}

/// Masking (Canny + lateral fill inside each box) and SIFT keypoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureConfig {
    /// Canny lower hysteresis threshold (the paper's code: 100).
    pub canny_low: f64,
    /// Canny upper hysteresis threshold (the paper's code: 200).
    pub canny_high: f64,
    pub sift_input: SiftInput,
    /// SIFT runs on a crop around each box padded by this many pixels (context for the
    /// descriptor; keypoints must still lie in the mask). 16 px covers SIFT's smallest octaves.
    pub crop_padding_px: i32,
    /// Keep at most this many keypoints per box, strongest first (0 = no limit).
    pub max_keypoints_per_box: usize,
    /// SIFT contrast threshold (OpenCV default 0.04); lower finds more keypoints on small birds.
    pub sift_contrast_threshold: f64,
    /// SIFT edge threshold (OpenCV default 10).
    pub sift_edge_threshold: f64,
    /// SIFT octave layers (OpenCV default 3).
    pub sift_octave_layers: i32,
    /// SIFT Gaussian sigma of octave 0 (OpenCV default 1.6).
    pub sift_sigma: f64,
    /// Crops (box + padding) whose shorter side is longer than this, pixels, go to SIFT at half
    /// resolution. OpenCV's SIFT always doubles its input (first octave −1) to find keypoints
    /// smaller than a pixel's scale; on a large box that costs 4× the pixels for the finest
    /// keypoints (size ≲ 4 px) only, while birds of 10–80 px give crops up to ≈ 112 px and stay at
    /// full resolution. 0 = every crop at full resolution (the paper's way; default: on encl4's
    /// large GoPro3 box, 160 cuts SIFT from 22 to 8 ms per camera-frame but also the pair's
    /// putative matches from 26 to 10 over 30 frames, see README "Benchmarks").
    pub sift_full_resolution_max_px: i32,
    /// A box whose crop is unchanged since an earlier frame of the camera — its pixels differ
    /// from that crop's by at most this mean absolute difference, grey levels — takes that
    /// frame's keypoints and descriptors instead of running SIFT again (perched birds, static
    /// false positives). 0 = off: SIFT on every crop of every frame (the paper's way). A
    /// first computation is exactly SIFT under the mask (see `features`), a reuse holds the
    /// keypoints in this frame's mask. Off by default: with it a frame's keypoints depend on the
    /// frames before it, so a frame looked at alone (the app's match view) or a batch chunk's
    /// first frame can differ slightly from the same frame inside a run. Measured at 2 on the
    /// rendered demo (60 frames, 5 cameras): 65 % of crops reuse, full pipeline CPU 165 → 116 ms
    /// per frame, match precision 0.9984 → 0.9994, recall 0.562 → 0.550, box precision
    /// 0.996 → 0.999; on encl4's GoPro3+4 at 1.5–3: 67–84 % reuse, 63 → 46–34 ms per frame pair
    /// (README "Benchmarks").
    pub sift_reuse_max_mean_abs_diff: f64,
    /// With reuse on, SIFT keeps the keypoints of the box grown by this many pixels, so that a
    /// later box that moved by up to this much (detector jitter) still finds them, pixels.
    pub sift_reuse_box_margin_px: i32,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            canny_low: 100.0,
            canny_high: 200.0,
            sift_input: SiftInput::GreyUnderMask,
            crop_padding_px: 16,
            max_keypoints_per_box: 0,
            sift_contrast_threshold: 0.04,
            sift_edge_threshold: 10.0,
            sift_octave_layers: 3,
            sift_sigma: 1.6,
            sift_full_resolution_max_px: 0,
            sift_reuse_max_mean_abs_diff: 0.0,
            sift_reuse_box_margin_px: 8,
        }
    }
}

/// Which point of a match the landmark rule measures from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkReference {
    /// The keypoint's own position (the paper's code).
    #[default]
    Keypoint,
    /// The centre of the keypoint's detection box (the paper's overview).
    BoxCentre,
}

/// Cross-view matching, outlier rejection and clustering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatchingConfig {
    /// Lowe's ratio test: keep a match when best / second-best distance < this (Lowe suggests
    /// 0.8; 0.7 measured better on the synthetic aviary's look-alike birds).
    pub ratio: f64,
    /// Keep only mutual best matches (the paper's code used crossCheck=True).
    pub cross_check: bool,
    /// The paper's rule: the nearest landmark must agree in both views.
    pub landmark_rule: bool,
    pub landmark_reference: LandmarkReference,
    /// A camera pair needs at least this many landmarks placed in both views for the landmark
    /// rule; with fewer the rule is skipped for the pair and the run reports it.
    pub min_common_landmarks: usize,
    /// Beyond the paper: reject matches whose Sampson distance to the epipolar geometry exceeds
    /// `max_sampson_px` (needs calibrated cameras).
    pub epipolar_rule: bool,
    /// Sampson distance threshold, pixels (first-order distance to the epipolar line pair).
    /// The epipolar thresholds here suit an accurate calibration (the synthetic aviary's is
    /// exact; 1.5 px kept precision 1.0 at recall 0.73 there): set them to about twice your
    /// calibration's reprojection RMS, or the rule rejects true matches.
    pub max_sampson_px: f64,
    /// A box pair needs at least this many surviving matches to be a correspondence.
    pub min_votes: usize,
    /// Fast path (no SIFT): box centres are associated across views by landmark cell, epipolar
    /// distance and triangulation consistency.
    pub box_centre_association: bool,
    /// Fast path: largest Sampson distance of two box centres to pair them, pixels (box centres
    /// of one bird differ by part of a body length between views).
    pub centre_max_sampson_px: f64,
    /// Joining views into one bird: the box centres of all its views must triangulate with every
    /// view's residual under this, pixels (box centres of one bird agree to a few pixels; a wrong
    /// pairing is off by a bird's distance). Needs calibration; 0 turns the check off.
    pub association_max_residual_px: f64,
    /// SIFT path: in each camera pair, the boxes SIFT left without a correspondence are also
    /// paired by their centres as on the fast path (landmark cell, `centre_max_sampson_px`), and
    /// those pairs join the cross-view association after every SIFT correspondence, under the
    /// same triangulation check — so a bird with too few surviving matches still triangulates.
    /// The match statistics and the match view show SIFT's correspondences only. Default on:
    /// rendered 10 s demo (seed 1, full image pipeline) IDF1 0.827 → 0.895, HOTA 0.727 → 0.806,
    /// MOTA 0.868 → 0.948, 8 ID switches both, 3D RMSE 2.48 → 2.36 cm; 4 s demo IDF1
    /// 0.860 → 0.947, MOTA 0.843 → 0.974 (the box-centre fast path: 0.968 / 0.976).
    pub centre_fill_in: bool,
    /// In a run, SIFT also on the boxes no box of another view could pair with. A SIFT
    /// correspondence (and the centre fill-in) needs the two boxes' centres within
    /// `centre_max_sampson_px` of each other's epipolar lines; a box with no such partner in any
    /// camera pair whose frames are at hand (a false detection, a bird only one camera sees, a
    /// box cut by a frame's edge) can pair with nothing, so its SIFT matches would be voted down.
    /// Off (the default), such boxes get no keypoints in a run or in `aviary bench`; their
    /// descriptors then no longer compete in the other boxes' ratio tests, so a match among
    /// pairable boxes is found as before or, where an unpairable box held the nearest or
    /// second-nearest descriptor, a match may be found that was not (only where a view is left
    /// with a single descriptor can no ratio be tested). On: SIFT on them too, as `aviary match`
    /// and the app's match view always do. Needs the epipolar rule and a calibrated pair (without
    /// them every box counts as pairable).
    pub sift_unpairable_boxes: bool,
}

impl Default for MatchingConfig {
    fn default() -> Self {
        Self {
            ratio: 0.7,
            cross_check: false,
            landmark_rule: true,
            landmark_reference: LandmarkReference::Keypoint,
            min_common_landmarks: 3,
            epipolar_rule: true,
            max_sampson_px: 1.5,
            min_votes: 1,
            box_centre_association: false,
            centre_max_sampson_px: 4.0,
            association_max_residual_px: 4.0,
            centre_fill_in: true,
            sift_unpairable_boxes: false,
        }
    }
}

/// How tracks and observations are paired each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AssignmentMethod {
    /// Global minimum-cost assignment (Kuhn–Munkres) on Mahalanobis costs — the default.
    #[default]
    Hungarian,
    /// The paper's baseline: each prediction takes its nearest observation (Euclidean), nearest
    /// pairs first, inside the same gate. Kept to show what the global assignment improves.
    Greedy,
}

/// 3D multi-bird tracking: Kalman filter, gating, lifecycle, gap closing and ID-switch candidates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackingConfig {
    /// Pairing of predictions and observations each frame (`"hungarian"` or `"greedy"`).
    pub assignment: AssignmentMethod,
    /// Track-driven association: each frame, live tracks (confirmed first) claim the detection
    /// boxes their predictions project onto, by a global assignment per camera gated like a
    /// single-view pixel, and are triangulated from the boxes they claimed; only the boxes no
    /// track explains are associated across views (the per-frame matching) to start new tracks.
    /// Off: tracks take the per-frame triangulated birds, as the paper does. Default on (a
    /// wrong cross-view association of one frame can no longer pull a track onto a ghost).
    pub claim_boxes: bool,
    /// With `claim_boxes`: a box that contains the projected predictions of this many confirmed
    /// tracks or more is taken for a merged box of birds close together (its centre lies between
    /// them) and updates none of them; 0 turns the check off. Default 2.
    pub shared_box_tracks: u32,
    /// With `shared_box_tracks`: a track's projected prediction counts for a box only when that
    /// box is also the nearest box (centre to prediction) in its camera. Without it, a bird's own
    /// box that also holds a close neighbour's prediction (10–15 cm apart, 30–50 px at 3 m) was
    /// taken for merged, both tracks lost that view exactly while close and swapped on coming
    /// out. Default on (release, `--fast`, 0.1 m: ID switches 20 s 10 → 3, 60 s 11 → 6, 300 s
    /// seed 11 162 → 141, 300 s seed 12 155 → 112; IDF1 0.923 → 0.965, 0.920 → 0.901,
    /// 0.405 → 0.390, 0.397 → 0.475; MOTA up on all four).
    pub shared_box_nearest: bool,
    /// With `claim_boxes`: whether a run also masks and describes (SIFT) the boxes that live
    /// tracks claimed (or set aside as merged) at the start of the frame. Such boxes update only
    /// their track and start none, so their SIFT matches would go unused. Off (the default), they
    /// get no keypoints: the centre fill-in (`matching.centre_fill_in`) pairs them across views
    /// as it pairs any box SIFT left without a correspondence, so a box no track claimed is still
    /// recognised as another view of a claimed bird; the run's match statistics (`summary.json`,
    /// `frame_stats.csv`) then count the SIFT matches of the unclaimed boxes only. On: SIFT on
    /// every box, as `aviary match` and the app's match view do for a frame alone; so does a run
    /// with `matching.centre_fill_in` off (a claimed box would then not be paired at all). The
    /// box-centre fast path runs no SIFT either way.
    pub sift_claimed_boxes: bool,
    /// Power spectral density of the white jerk driving the constant-acceleration model, m²/s⁵.
    /// Default 3000 (σ ≈ 300 m/s³ of jerk per frame at 30 fps): a bird leaving a perch reaches
    /// 20–30 m/s² within a few frames; 400 loses such take-offs, 8000 only adds noise (with the
    /// perched mode, 1000 / 2000 / 3000 / 5000 gave IDF1 0.56 / 0.58 / 0.86 / 0.58 at 60 s).
    pub jerk_psd_m2_per_s5: f64,
    /// A second motion mode for perched birds (an interacting-multiple-model filter): the
    /// position holds still up to a small drift, and the mode probabilities move to the
    /// constant-acceleration model within a few frames of a take-off. Off: the
    /// constant-acceleration model alone, as the paper. Default on.
    pub perched_mode: bool,
    /// Perched mode: drift of a perched bird's position per frame, per axis, metres. Default
    /// 0.003 (60 s synthetic aviary: IDF1 0.86 with 0.002, 0.92 with 0.003).
    pub perched_drift_std_m: f64,
    /// Perched mode: mean time a bird stays perched, seconds (the probability per frame of a
    /// take-off is frame time ÷ this). Default 5 (on the synthetic aviary, whose birds perch
    /// 2.5 s on average, 5 kept more identities than 2.5 or 10: IDF1 0.87 / 0.80 / 0.85 at 60 s).
    pub perched_mean_secs: f64,
    /// Perched mode: mean time a bird keeps moving before it settles, seconds. Default 1.
    pub moving_mean_secs: f64,
    /// A confirmed track whose perched probability was at least `perched_coast_probability` at
    /// its last update coasts through up to this many missed frames (a perched bird stays where
    /// it is while a neighbour hides it or their boxes merge). Default 90 (3 s at 30 fps).
    pub perched_max_coast_frames: u32,
    /// See `perched_max_coast_frames`. Default 0.8.
    pub perched_coast_probability: f64,
    /// Standard deviation of a triangulated position, per axis, metres (with
    /// `triangulated_view_std_px`, the part of a claimed point's error that its views' geometry
    /// does not explain). Default 0.02: box centres of partly hidden or flapping birds stray 1–3 cm
    /// from the body. With the geometric covariance of 3 px, on the four 300 s synthetic scenes
    /// (release `--fast`) 0.02 against 0.025 gave IDF1 0.570 / 0.532 / 0.692 / 0.693 against
    /// 0.488 / 0.527 / 0.708 / 0.671, ID switches 222 against 219 in all, RMSE ≤ 2.00 cm on all
    /// four (2.07 cm on one with 0.025); 0.015 was worse (seed 11: 88 switches).
    pub position_std_m: f64,
    /// A point triangulated from the boxes a track claimed updates the track with the covariance
    /// `position_std_m`² on every axis plus the covariance its views' geometry gives when each
    /// view's pixel has this error per axis (the inverse of Σ Jᵀ J / σ² over the views' projection
    /// Jacobians), pixels; 0 = `position_std_m` alone. Two views at a narrow angle then say
    /// little about the depth along their rays, and a point pulled along them by a neighbour's
    /// box no longer drags the track. Default 3 (300 s synthetic scenes, release `--fast`, ID
    /// switches with 0 / 1.9 / 3.3 / 6 px: seed 11 92 / 94 / 81 / –, seed 12 85 / 63 / 71 / –,
    /// flights apart seed 11 59 / 33 / 35 / –, seed 12 70 / 48 / 43 / 48).
    pub triangulated_view_std_px: f64,
    /// Standard deviation of a single-view observation's pixel, per axis, pixels. Default 6 (a box
    /// centre's jitter; 3 gave IDF1 0.54, 4 0.75, 6 0.76, 8 0.75 on the 60 s synthetic aviary).
    pub pixel_std_px: f64,
    /// Initial velocity uncertainty of a new track, per axis, m/s. Default 3 (birds fly 2–6 m/s).
    pub initial_velocity_std_m_per_s: f64,
    /// Initial acceleration uncertainty of a new track, per axis, m/s². Default 10.
    pub initial_acceleration_std_m_per_s2: f64,
    /// Mahalanobis gate for 3D observations (χ² with 3 degrees of freedom). Default 16.27, the
    /// 99.9 % quantile.
    pub gate_chi2_3d: f64,
    /// Robust update of a track near another (χ², 3 degrees of freedom): a point it claimed whose
    /// Mahalanobis distance d² to its prediction exceeds this updates it with the point's
    /// covariance widened by d² / this value (a Huber-like weight), so one stray point — from a
    /// box cut by the image's edge or holding two birds — turns the track's velocity less
    /// towards its neighbour; 0 = off. Applies while another track's prediction is within
    /// `robust_neighbour_m`. Default 8 (release `--fast`, `eval --threshold 0.1`, twelve 300 s
    /// synthetic scenes, seeds 11–16, flights free and 0.1 m apart: ID switches 640 → 621, mean
    /// IDF1 0.615 → 0.630, RMSE unchanged; the 20 s seeds 3 and 5 and 60 s seed 5 scenes
    /// unchanged. 4 gave 590 and 0.646 on the long scenes but 4 → 7 switches on 20 s seed 3 and
    /// 14 → 16 on 60 s seed 5).
    pub robust_update_chi2_3d: f64,
    /// See `robust_update_chi2_3d`: the distance between two tracks' predictions within which it
    /// applies, metres; 0 = to every track. Default 0.3 (0.15: no gain on the long scenes; every
    /// track with 4: 595 switches on them, and more on the short ones).
    pub robust_neighbour_m: f64,
    /// Mahalanobis gate for single-view observations (χ² with 2 degrees of freedom). Default
    /// 13.82, the 99.9 % quantile.
    pub gate_chi2_2d: f64,
    /// Hard cap on the distance between a prediction and a 3D observation, metres, whatever the
    /// covariance says. Default 1 (with the perched mode the mixture likelihood does the work; on
    /// the 60 s synthetic aviary 0.5 gave IDF1 0.69 against 0.75 with 1).
    pub max_gate_distance_m: f64,
    /// Hard cap on the distance between a prediction and a single-view observation's ray,
    /// metres. A track seen by one camera is uncertain along that camera's ray, which another
    /// camera sees as a long streak; without a cap any stray box on the streak could pull it.
    /// Default 0.5: with the perched mode a perched track's gate is tight anyway, and a tighter
    /// cap loses birds at take-off (60 s synthetic aviary: IDF1 0.58 with 0.15, 0.64 with 0.25,
    /// 0.75 with 0.5 together with `max_gate_distance_m` 1).
    pub max_single_view_ray_distance_m: f64,
    /// A tentative track is confirmed after this many updates. Default 3.
    pub confirm_hits: u32,
    /// A tentative track is dropped after this many consecutive misses. Default 1.
    pub tentative_max_misses: u32,
    /// A tentative track is confirmed only once one of its updates was triangulated from at least
    /// this many views. Default 2 (no extra condition). With 3, a wrong two-view association (a
    /// ghost, consistent by construction, persisting for seconds) cannot start a track, since three
    /// rays of different birds almost never meet: on 60 s box-centre scenes this lifts IDF1
    /// and MOTA (see the tracker notes), but tracks of birds seen by two cameras only never start.
    pub confirm_min_views: u32,
    /// Assignment cost added to a triangulated observation with fewer than `confirm_min_views`
    /// views (the negative-log-likelihood cost of the Mahalanobis gate), so that a track prefers a
    /// well-seen point over a ghost near it. Default 6.
    pub low_view_cost: f64,
    /// While a track coasts or is seen by single cameras only, its acceleration decays with this time constant, seconds (a bird's
    /// manoeuvre rarely outlasts a few frames; extrapolating it over a long gap throws the
    /// prediction metres away). Default 0.1.
    pub coast_acceleration_decay_secs: f64,
    /// A confirmed track coasts (prediction only) through up to this many consecutive missed
    /// frames and ends after one more. Default 10 (⅓ s at 30 fps); gap closing links longer gaps.
    pub max_coast_frames: u32,
    /// No new track starts within this distance of a track updated this frame, metres (a second
    /// 3D point of the same bird). Default 0.04: two birds' centres are rarely closer.
    pub birth_min_separation_m: f64,
    /// Offline gap closing links a track end to a later track start at most this long after,
    /// seconds; 0 disables it. Default 2.
    pub gap_close_max_secs: f64,
    /// Gap closing: the straight-line speed needed to bridge a gap may not exceed this, m/s.
    /// Default 8 (above the 2–6 m/s flight speeds of small aviary birds).
    pub gap_close_max_speed_m_per_s: f64,
    /// Gap closing: Mahalanobis gate between the predicted and the observed start (χ², 3 dof).
    /// Default 16.27.
    pub gap_close_gate_chi2: f64,
    /// Gap closing: a track may still be linked to a track that started up to this many frames
    /// before it ended; the earlier track then ends at its last triangulated point before the
    /// later one starts, which must lie within `max_coast_frames` of it (the frames after are
    /// dropped). A track that lost its bird is pulled along by
    /// stray single-view rays or a neighbour's boxes for a few frames before it ends, while
    /// the bird itself is already followed by a new track, so the two overlap and could not be
    /// linked. 0: no overlap. Default 30 (1 s at 30 fps; release, `--fast`, 0.1 m, 300 s
    /// scenes, free flights seeds 11/12 and flights 0.10 m apart seeds 11/12: IDF1 0.570 →
    /// 0.583, 0.532 → 0.565, 0.692 → 0.698, 0.693 → 0.707; HOTA 0.557 → 0.572, 0.529 → 0.536,
    /// 0.674 → 0.676, 0.639 → 0.646; ID switches 73 → 70, 65 → 61, 38 → 36, 46 → 45; 10 frames
    /// linked fewer, 60 the same as 30; the 20 s and 60 s scenes unchanged).
    pub gap_close_max_overlap_frames: u32,
    /// Tracks (after gap closing) with fewer updates than this are dropped as clutter. Default 5.
    pub min_track_hits: u32,
    /// Offline encounter resolution (`track::encounters`): two tracks closer than this form an
    /// encounter that is decided again with the frames on both sides (keep or swap the
    /// identities, by the IMM likelihood of the joined point sequences), metres; 0 disables it.
    /// Default 0 (off): on the synthetic aviary it does not pay. Its swaps there are birds
    /// landing next to one that takes off, merged in several views, and the tracks' points carry
    /// no motion evidence either way (of 21 encounters truth shows swapped on the 300 s seed-11
    /// scene, half score within ±5 of keeping). With 0.3 and margin 20, IDF1 20 s 0.965 → 0.965,
    /// 60 s 0.901 → 0.941, 300 s seed 11 0.390 → 0.374, seed 12 0.475 → 0.483; margin 40:
    /// 0.965, 0.901, 0.404, 0.475 (README, tracking figures).
    pub encounter_distance_m: f64,
    /// Encounter resolution: frames before and after an encounter whose triangulated points
    /// enter the scored sequences (each track needs 3 on each side). Default 8.
    pub encounter_window_frames: u32,
    /// Encounter resolution: jerk PSD of the motion model the hypotheses are scored with,
    /// m²/s⁵; 0 uses `jerk_psd_m2_per_s5`. Default 0 (300 m²/s⁵ separated the true swaps of the
    /// 300 s scene no better: 11 of 21 against 28 false at margin 5, where 0 gave 8 against 9).
    pub encounter_jerk_psd_m2_per_s5: f64,
    /// Encounter resolution: runs of close frames separated by at most this many frames form
    /// one encounter. Default 3.
    pub encounter_merge_gap_frames: u32,
    /// Encounter resolution: the identities are swapped only when keeping them costs more than
    /// swapping (at the best cut frame) by over this, in negative log likelihood ×2 summed over
    /// both tracks. Default 20.
    pub encounter_swap_margin: f64,
    /// Offline smoothing of the finished trajectories (`track::smoothing`): each track's
    /// observations run through the tracker's motion model forwards and backwards in time and the
    /// two estimates are fused at every frame, so a written position uses the observations after
    /// it as well as before (a perched bird's boxes are averaged over its whole stay). Changes
    /// only the positions and velocities written. Default on.
    pub smooth_trajectories: bool,
    /// Memory of a run: a live track keeps its last this many frames in memory and writes the
    /// older ones to a temporary file (`track::spill`: unlinked, in the folder that holds the run
    /// folder, ≈ 170 bytes a point) whenever it holds twice as many, and an
    /// ended track keeps only the frames gap closing needs, so a run's memory stays flat however
    /// long it is; the finish reads each trajectory back once. The trajectories are bit for bit
    /// those of a run keeping everything in memory. 0: keep every point in memory. Default 300
    /// (10 s at 30 fps); never fewer than `perched_max_coast_frames` or `max_coast_frames` + 2,
    /// nor than an ended track keeps (`gap_close_max_overlap_frames` + `max_coast_frames` + 2).
    pub memory_tail_frames: u32,
    /// Identity vote (`track::vote`): after the run, its detections are tracked again in eleven
    /// passes on box centres — backwards in time with the run's settings, and forwards and
    /// backwards with each of `robust_update_chi2_3d` 4, `triangulation.max_view_residual_px`
    /// 10, `pixel_std_px` 8, `jerk_psd_m2_per_s5` 2000 and `position_std_m` 0.025
    /// (`track::vote::vote_variants`) — and the run's trajectories are relinked wherever most of
    /// the twelve voices (the run itself one of them) say a bird goes on into another track.
    /// Only identities change (every point written is the run's own, gaps between joined pieces
    /// are bridged).
    /// Costs eleven tracking passes (no decoding, no SIFT; as many at once as there are cores:
    /// ≈ 4.5 min of CPU per 5 minutes of 20 birds). On eight 300 s synthetic scenes (20 birds):
    /// ID switches 392 → 317 and mean IDF1 0.648 → 0.700, every scene better in both; on short
    /// scenes mixed (20 s seed 5: 0 → 2 switches; 60 s seed 5: 14 → 15; 20 s seed 3: 4 → 3).
    /// Default off.
    pub identity_vote: bool,
    /// Identity vote: a run's point and a pass's point at most this far apart in a frame follow
    /// the same bird, metres. Default 0.05 (2.5 × the synthetic aviary's 3D RMSE).
    pub identity_vote_match_m: f64,
    /// Identity vote: a pass's track going on into another piece of the run at most this many
    /// frames after one ends is a vote for that link. Default 90 (3 s at 30 fps).
    pub identity_vote_window_frames: u32,
    /// Identity vote: pieces a relink left without a successor and a predecessor are paired
    /// nearest first when the end of one is at most this far from the start of the other,
    /// metres. Default 0.3.
    pub identity_vote_fallback_m: f64,
    /// Identity vote: a link other than the run's own needs at least this share of all the
    /// voices (the passes and the run). Default 0: the most votes win (ties keep the run's own).
    /// 0.5 gave IDF1 0.711 and 28 switches against 0.730 and 27 on the 300 s seed-11 scene
    /// (flights apart), and changed none of the short scenes' figures; 0.6 / 0.7 mended none of
    /// their wrong relinks either.
    pub identity_vote_min_share: f64,
    /// Identity by leg bands (`track::bands`): when the project has a roster (`birds.csv`:
    /// `bird_id,band_left,band_right`) and band readings of its detection boxes
    /// (`detections/<camera>_bands.csv`: `frame,det_index,colour`), each finished trajectory is
    /// cut where it meets another track and every piece is named after the bird whose bands its
    /// boxes showed; the written `track_id` is then the roster's `bird_id` (pieces no reading
    /// names keep an id above the roster's). Default on (does nothing without both files).
    pub band_identity: bool,
    /// Band identity: two tracks closer than this meet, and each is cut where they came
    /// closest, metres. Default 0.25.
    pub band_cut_distance_m: f64,
    /// Band identity: a piece is named only when its readings favour one bird over every other
    /// by at least this log-likelihood, nats. Default 12 (with the default misread share, about
    /// four readings more of the bird's colours than of the next bird's; see README, *Identity
    /// by leg bands*, for how the defaults were chosen on the image reader's readings).
    pub band_min_margin: f64,
    /// Band identity: one camera's readings count for at most this much, nats, in a piece's
    /// margin between two birds (so a piece is named by one camera only when `band_min_margin`
    /// is below this). Default 9 (with the default margin, two cameras must agree).
    pub band_camera_cap: f64,
    /// Band identity: two named pieces at the same time exchange names when their readings
    /// favour the exchange by at least this, nats; and where two tracks' names are exchanged
    /// across a meeting, the exchange moves to the frame of the meeting their readings favour
    /// when that betters the names as they stand by more than this; 0 never. Default 3.
    pub band_swap_margin: f64,
    /// Band identity: a piece no reading names takes the name of the one bird whose
    /// observations stop where it starts and start again where it stops (the tracker lost the
    /// bird and began a new track for it), when the two ends meet within this distance, metres:
    /// each side extrapolated with its velocity to the middle of the gap, as gap closing does;
    /// 0 never. Default 0.25.
    pub band_fill_gate_m: f64,
    /// Band identity: share of readings that name a colour the bird does not wear (a misread,
    /// the plumage taken for a band, or a neighbour's band in the box). Default 0.05 (the band
    /// reader was right in 93.7–98.0 % of its readings per camera on rendered video).
    pub band_misread_share: f64,
    /// Band identity: colours the band reader does not report, comma-separated (a bird wearing
    /// one is known by its other band). Default "white" (on rendered video the reader cannot
    /// tell a white band from a wing bar).
    pub band_unreadable_colours: String,
    /// ID-switch candidates: two tracks closer than this form an encounter, metres. Default 0.12.
    pub switch_close_distance_m: f64,
    /// ID-switch candidates: a track moving faster than this between two rows jumped, m/s.
    /// Default 12 (well above a small bird's flight speed).
    pub max_plausible_speed_m_per_s: f64,
    /// ID-switch candidates: a track that ran this many frames or more in a row on at most one
    /// view (coasted, bridged, or seen in a single camera) and is triangulated again is listed
    /// (`reacquired`): the bird it takes up may not be the one it lost. 0 turns it off. Default
    /// 5: on the four 300 s synthetic scenes it adds 44–68 candidates each and flags 2–8 more of
    /// the identity changes (seed 11 with flights apart 26 → 32 of 38), where raising
    /// `switch_close_distance_m` to 0.16 m added about 250–300 close approaches each for a similar
    /// gain (README, tracking figures).
    pub switch_weak_evidence_frames: u32,
    /// ID-switch review: candidates about the same tracks within this many frames of each other
    /// form one review event, listed once at its worst candidate (module `track::switches`). 0
    /// lists every candidate on its own. Default 30 (one second at 30 fps): on the four 300 s
    /// synthetic scenes a list 19–24 % shorter, whose first 25 events hold 17 / 25 / 36 / 40 of
    /// the identity changes where the first 25 candidates held 12 / 21 / 34 / 38 (README, Runs).
    pub switch_event_window_frames: u32,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            assignment: AssignmentMethod::Hungarian,
            claim_boxes: true,
            shared_box_tracks: 2,
            shared_box_nearest: true,
            sift_claimed_boxes: false,
            jerk_psd_m2_per_s5: 3000.0,
            perched_mode: true,
            perched_drift_std_m: 0.003,
            perched_mean_secs: 5.0,
            moving_mean_secs: 1.0,
            perched_max_coast_frames: 90,
            perched_coast_probability: 0.8,
            position_std_m: 0.02,
            pixel_std_px: 6.0,
            initial_velocity_std_m_per_s: 3.0,
            initial_acceleration_std_m_per_s2: 10.0,
            gate_chi2_3d: 16.27,
            robust_update_chi2_3d: 8.0,
            robust_neighbour_m: 0.3,
            gate_chi2_2d: 13.82,
            max_gate_distance_m: 1.0,
            max_single_view_ray_distance_m: 0.5,
            confirm_hits: 3,
            tentative_max_misses: 1,
            confirm_min_views: 2,
            low_view_cost: 6.0,
            coast_acceleration_decay_secs: 0.1,
            max_coast_frames: 10,
            birth_min_separation_m: 0.04,
            gap_close_max_secs: 2.0,
            gap_close_max_speed_m_per_s: 8.0,
            gap_close_gate_chi2: 16.27,
            gap_close_max_overlap_frames: 30,
            min_track_hits: 5,
            encounter_distance_m: 0.0,
            encounter_window_frames: 8,
            encounter_jerk_psd_m2_per_s5: 0.0,
            encounter_merge_gap_frames: 3,
            encounter_swap_margin: 20.0,
            smooth_trajectories: true,
            memory_tail_frames: 300,
            identity_vote: false,
            identity_vote_match_m: 0.05,
            identity_vote_window_frames: 90,
            identity_vote_fallback_m: 0.3,
            identity_vote_min_share: 0.0,
            band_identity: true,
            band_cut_distance_m: 0.25,
            band_min_margin: 12.0,
            band_camera_cap: 9.0,
            band_swap_margin: 3.0,
            band_fill_gate_m: 0.25,
            band_misread_share: 0.05,
            band_unreadable_colours: "white".into(),
            triangulated_view_std_px: 3.0,
            switch_close_distance_m: 0.12,
            switch_weak_evidence_frames: 5,
            switch_event_window_frames: 30,
            max_plausible_speed_m_per_s: 12.0,
        }
    }
}

/// Batch processing in chunks (`aviary batch`): linking the chunks' tracks across boundaries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BatchConfig {
    /// Two tracks of adjacent chunks agree in a frame of their overlap when their 3D positions
    /// are at most this far apart, metres. Default 0.05: both chunks triangulate the same
    /// detections, so one bird's two tracks agree to millimetres except where one coasts; two
    /// birds are rarely within 5 cm of each other.
    pub stitch_max_distance_m: f64,
    /// Two tracks may be linked only if they agree in at least this many frames of the
    /// overlap. Default 5 (the tracker's `min_track_hits`), so a few coincident frames of two
    /// birds passing each other cannot link them.
    pub stitch_min_shared_frames: u32,
}

impl Default for BatchConfig {
    fn default() -> Self {
        Self { stitch_max_distance_m: 0.05, stitch_min_shared_frames: 5 }
    }
}

/// Which detector makes a project's boxes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DetectorKind {
    /// A YOLOv5/YOLOv8/YOLO11 model exported to ONNX, run by ONNX Runtime.
    Onnx,
    /// Model-free background subtraction for static cameras (the default: needs no model).
    #[default]
    Bgsub,
    /// Boxes imported from another tool's files (nothing to run).
    Csv,
}

/// How an ONNX model's output is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OnnxLayout {
    /// From the shape `[1, A, B]`: A < B is YOLOv8/11 (`[1, 4+C, N]`), otherwise YOLOv5.
    #[default]
    Auto,
    /// `[1, N, 5+C]`: cx, cy, w, h, objectness, C class scores per row.
    Yolov5,
    /// `[1, 4+C, N]`: cx, cy, w, h, C class scores per column (no objectness).
    Yolov8,
}

/// The project's detector: `[detector]` in project.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// `"onnx"`, `"bgsub"` (default) or `"csv"`.
    pub kind: DetectorKind,
    pub onnx: OnnxDetectorConfig,
    pub bgsub: BgSubConfig,
    /// The band reader (`aviary bands`, `detect::bands`).
    pub bands: BandReaderConfig,
}

/// A band colour as it looks on the footage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BandColour {
    /// The name `birds.csv` uses (`band_left`, `band_right`), any case.
    pub name: String,
    /// Red, green, blue, 0–1.
    pub rgb: [f64; 3],
}

impl BandColour {
    fn new(name: &str, rgb: [f64; 3]) -> Self {
        Self { name: name.into(), rgb }
    }
}

/// Reading leg-band colours inside detection boxes: `[detector.bands]` in project.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BandReaderConfig {
    /// The background is the per-pixel median of this many frames spread over the video.
    /// Default 25.
    pub background_frames: usize,
    /// A pixel belongs to the bird when its colour channels differ from the background by more
    /// than this in sum, grey levels. Default 40.
    pub foreground_min_diff: f64,
    /// A pixel shows a band colour within this many degrees of its hue… Default 12.
    pub hue_tolerance_deg: f64,
    /// …with at least this share of its saturation… Default 0.9 (on rendered video 0.8 read
    /// the body's brown as orange now and then: 94 % of the readings right against 97 %).
    pub min_saturation_share: f64,
    /// …and this share of its value (brightness). Default 0.5.
    pub min_value_share: f64,
    /// A colour is read in a box with at least this many such pixels. Default 2.
    pub min_pixels: usize,
    /// Colours never read, comma-separated. Default "white" (as pale as the plumage's wing
    /// bar: on rendered video 111 of 137 white readings were wrong).
    pub unreadable: String,
    /// The band colours as they look on the footage. Defaults: the synthetic aviary's eight
    /// (red, yellow, green, blue, white, orange, purple, pink, as rendered: the nominal colour
    /// 25 % greyed and darkened to 0.85).
    pub colours: Vec<BandColour>,
}

impl Default for BandReaderConfig {
    fn default() -> Self {
        Self {
            background_frames: 25,
            foreground_min_diff: 40.0,
            hue_tolerance_deg: 12.0,
            min_saturation_share: 0.9,
            min_value_share: 0.5,
            min_pixels: 2,
            unreadable: "white".into(),
            colours: vec![
                BandColour::new("red", [0.613, 0.123, 0.123]),
                BandColour::new("yellow", [0.74, 0.676, 0.198]),
                BandColour::new("green", [0.131, 0.482, 0.195]),
                BandColour::new("blue", [0.169, 0.271, 0.666]),
                BandColour::new("white", [0.816, 0.816, 0.816]),
                BandColour::new("orange", [0.747, 0.429, 0.142]),
                BandColour::new("purple", [0.45, 0.195, 0.545]),
                BandColour::new("pink", [0.8, 0.514, 0.641]),
            ],
        }
    }
}

/// A YOLO model run through ONNX Runtime.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnnxDetectorConfig {
    /// The `.onnx` file, relative to the project folder (or absolute). Default empty (none).
    pub model: String,
    pub layout: OnnxLayout,
    /// Side of the square network input, pixels, used only when the model's input size is
    /// dynamic. Default 640 (the Ultralytics export size).
    pub input_size_px: u32,
    /// A box is kept when its score (YOLOv5: objectness × class score) reaches this. Default
    /// 0.25 (Ultralytics `conf`).
    pub confidence_threshold: f64,
    /// Non-maximum suppression: of two boxes of one class overlapping by more than this IoU,
    /// the weaker is dropped. Default 0.45 (Ultralytics `iou` for YOLOv5).
    pub nms_iou_threshold: f64,
    /// Class ids kept (empty: all). Default `[14]`, COCO's "bird"; a fine-tuned one-class model
    /// needs `[0]`.
    pub classes: Vec<u32>,
    /// At most this many boxes per frame after NMS, strongest first. Default 300.
    pub max_detections: usize,
    /// ONNX Runtime intra-op threads; 0 lets the runtime choose (one per core). Default 0.
    pub threads: usize,
    /// Frames of a camera run through the model as one batch when its batch dimension is
    /// dynamic (an export with `dynamic=True`); a model with a fixed batch of 1 runs frame by
    /// frame. The boxes do not depend on it. Default 4.
    pub batch_frames: usize,
}

impl Default for OnnxDetectorConfig {
    fn default() -> Self {
        Self {
            model: String::new(),
            layout: OnnxLayout::Auto,
            input_size_px: 640,
            confidence_threshold: 0.25,
            nms_iou_threshold: 0.45,
            classes: vec![14],
            max_detections: 300,
            threads: 0,
            batch_frames: 4,
        }
    }
}

/// Background subtraction against a temporal-median background. Pixel sizes suit 1080p
/// footage of birds 10–80 px long; scale them with the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BgSubConfig {
    /// The background is the per-pixel median of this many frames spread evenly over the whole
    /// video. Default 25: a bird that stays in one place for fewer than half of them (about
    /// half the video) vanishes from the background; one that stays longer becomes background.
    pub background_frames: usize,
    /// A pixel is foreground when its largest colour-channel difference from the background
    /// exceeds this, grey levels (0–255). Default 15: on the synthetic aviary (H.264) 15 gave
    /// precision 0.72 against 0.39 with 30 (a dull bird falls apart at 30) and 0.70 with 10.
    pub diff_threshold: f64,
    /// Morphological opening (removes specks), side of the square kernel, pixels; 0 skips it.
    /// Default 3.
    pub open_px: i32,
    /// Morphological closing (joins a bird's parts), side of the square kernel, pixels; 0 skips
    /// it. Default 7.
    pub close_px: i32,
    /// Connected components with fewer foreground pixels are dropped. Default 20.
    pub min_area_px: i32,
    /// A box whose longer side is shorter than this is dropped, pixels. Default 6.
    pub min_side_px: f64,
    /// A box whose longer side exceeds this is dropped (lighting change, a person), pixels.
    /// Default 160 (twice the largest bird).
    pub max_side_px: f64,
    /// A box longer than this many times its width (or the reverse) is dropped (bars, cables
    /// moving in the wind). Default 5.
    pub max_aspect: f64,
    /// Components whose boxes come closer than this are one bird (a bird whose middle matches
    /// the background falls apart into pieces), pixels; 0 merges only overlapping boxes.
    /// Default 8. The size and aspect filters apply to the merged boxes.
    pub merge_gap_px: f64,
    /// Boxes grow by this on every side, pixels (the mask misses the bird's low-contrast rim).
    /// Default 1.
    pub box_padding_px: f64,
}

impl Default for BgSubConfig {
    fn default() -> Self {
        Self {
            background_frames: 25,
            diff_threshold: 15.0,
            open_px: 3,
            close_px: 7,
            min_area_px: 20,
            min_side_px: 6.0,
            max_side_px: 160.0,
            max_aspect: 5.0,
            merge_gap_px: 8.0,
            box_padding_px: 1.0,
        }
    }
}
