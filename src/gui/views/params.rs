//! The parameter panel: edits `project.spec.params` ([`EngineConfig`]). Each config section is
//! one small function listed in [`SECTIONS`]; adding a section means writing its function and
//! adding one line there. Every field shows its unit and, on hover, what it does.

use crate::config::{
    AssignmentMethod, BatchConfig, CalibrationConfig, EngineConfig, FeatureConfig, LandmarkReference, MatchingConfig,
    SiftInput, TrackingConfig, TriangulationConfig,
};
use egui::emath::Numeric;
use egui::Ui;
use std::ops::RangeInclusive;

/// One section of the panel.
pub struct Section {
    pub title: &'static str,
    /// Draws the section's fields; returns whether one changed.
    pub fields: fn(&mut Ui, &mut EngineConfig) -> bool,
    /// Resets the section to its defaults.
    pub reset: fn(&mut EngineConfig),
}

/// The panel's sections, in order.
pub const SECTIONS: &[Section] = &[
    Section { title: "Calibration", fields: calibration_ui, reset: |c| c.calibration = CalibrationConfig::default() },
    Section {
        title: "Triangulation",
        fields: triangulation_ui,
        reset: |c| c.triangulation = TriangulationConfig::default(),
    },
    Section { title: "Masks and SIFT", fields: features_ui, reset: |c| c.features = FeatureConfig::default() },
    Section { title: "Matching and rejection", fields: matching_ui, reset: |c| c.matching = MatchingConfig::default() },
    Section { title: "Tracking", fields: tracking_ui, reset: |c| c.tracking = TrackingConfig::default() },
    Section { title: "Batch stitching", fields: batch_ui, reset: |c| c.batch = BatchConfig::default() },
];

/// A numeric field: label (help on hover), value with unit.
pub fn number<T: Numeric>(
    ui: &mut Ui,
    label: &str,
    value: &mut T,
    range: RangeInclusive<T>,
    unit: &str,
    help: &str,
) -> bool {
    let name = ui.label(label).on_hover_text(help);
    let suffix = if unit.is_empty() { String::new() } else { format!(" {unit}") };
    let changed = ui
        .add(egui::DragValue::new(value).range(range).suffix(suffix))
        .labelled_by(name.id)
        .on_hover_text(help)
        .changed();
    ui.end_row();
    changed
}

/// A yes/no field.
pub fn flag(ui: &mut Ui, label: &str, value: &mut bool, help: &str) -> bool {
    let changed = ui.checkbox(value, label).on_hover_text(help).changed();
    ui.label("");
    ui.end_row();
    changed
}

/// A short line of text.
pub fn text(ui: &mut Ui, label: &str, value: &mut String, help: &str) -> bool {
    let name = ui.label(label).on_hover_text(help);
    let changed = ui
        .add(egui::TextEdit::singleline(value).desired_width(140.0))
        .labelled_by(name.id)
        .on_hover_text(help)
        .changed();
    ui.end_row();
    changed
}

/// One of a few values.
pub fn choice<T: PartialEq + Copy>(ui: &mut Ui, label: &str, value: &mut T, options: &[(T, &str)], help: &str) -> bool {
    let name = ui.label(label).on_hover_text(help);
    let before = *value;
    let current = options.iter().find(|(v, _)| v == value).map(|(_, n)| *n).unwrap_or("?");
    let combo = egui::ComboBox::from_id_salt(label).selected_text(current).show_ui(ui, |ui| {
        for (v, name) in options {
            ui.selectable_value(value, *v, *name);
        }
    });
    combo.response.labelled_by(name.id).on_hover_text(help);
    ui.end_row();
    *value != before
}

fn calibration_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let c = &mut config.calibration;
    let mut changed = false;
    changed |= number(
        ui,
        "sub-pixel window (half side)",
        &mut c.subpix_half_window_px,
        1..=50,
        "px",
        "cornerSubPix search window: half its side (11 gives 23x23, as OpenCV's sample)",
    );
    changed |= number(
        ui,
        "sub-pixel iterations",
        &mut c.subpix_max_iterations,
        1..=1000,
        "",
        "cornerSubPix stops after this many iterations",
    );
    changed |= number(
        ui,
        "sub-pixel epsilon",
        &mut c.subpix_epsilon_px,
        1e-6..=1.0,
        "px",
        "cornerSubPix stops when a corner moves less than this",
    );
    changed |= number(
        ui,
        "video frames at most",
        &mut c.video_max_frames,
        3..=500,
        "",
        "chessboard from a video: use at most this many frames spread over the segment",
    );
    changed |= number(
        ui,
        "flag residuals above",
        &mut c.pnp_flag_residual_px,
        0.1..=1000.0,
        "px",
        "PnP: points whose residual exceeds this are shown in red",
    );
    changed |= flag(ui, "refine intrinsics", &mut c.refine_intrinsics, "bundle adjustment also refines fx, fy, cx, cy");
    changed |= number(
        ui,
        "bundle adjustment iterations",
        &mut c.ba_max_iterations,
        1..=10000,
        "",
        "Levenberg-Marquardt iterations at most",
    );
    changed
}

fn triangulation_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let t = &mut config.triangulation;
    let mut changed = false;
    changed |= flag(ui, "refine (LM)", &mut t.refine, "refine the DLT point by minimising the reprojection error");
    changed |= number(
        ui,
        "max view residual",
        &mut t.max_view_residual_px,
        0.1..=1000.0,
        "px",
        "a view whose residual exceeds this is dropped (worst first) while two views remain",
    );
    changed |= number(
        ui,
        "min ray angle",
        &mut t.min_ray_angle_deg,
        0.0..=90.0,
        "deg",
        "points whose rays meet at a smaller angle are rejected as ill-conditioned",
    );
    changed |= number(
        ui,
        "volume margin",
        &mut t.volume_margin_m,
        -1.0..=10.0,
        "m",
        "a bird must lie inside the box of the known calibration points grown by this; negative turns the check off",
    );
    changed |= number(
        ui,
        "views without a box at most",
        &mut t.max_views_without_box,
        0..=20,
        "",
        "a two-view bird is dropped when more calibrated cameras than this should see it but have no box there",
    );
    changed
}

fn features_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let f = &mut config.features;
    let mut changed = false;
    changed |= number(
        ui,
        "Canny low threshold",
        &mut f.canny_low,
        0.0..=1000.0,
        "",
        "Canny's lower hysteresis threshold (the paper's code: 100)",
    );
    changed |= number(
        ui,
        "Canny high threshold",
        &mut f.canny_high,
        0.0..=1000.0,
        "",
        "Canny's upper hysteresis threshold (the paper's code: 200)",
    );
    changed |= choice(
        ui,
        "SIFT input",
        &mut f.sift_input,
        &[(SiftInput::GreyUnderMask, "grey image under the mask"), (SiftInput::MaskImage, "mask image (paper's code)")],
        "what SIFT describes inside each detection's mask",
    );
    changed |= number(
        ui,
        "crop padding",
        &mut f.crop_padding_px,
        0..=256,
        "px",
        "SIFT runs on a crop around each box padded by this much",
    );
    changed |= number(
        ui,
        "keypoints per box at most",
        &mut f.max_keypoints_per_box,
        0..=10000,
        "",
        "strongest first; 0 = no limit",
    );
    changed |= number(
        ui,
        "SIFT contrast threshold",
        &mut f.sift_contrast_threshold,
        0.0..=1.0,
        "",
        "OpenCV default 0.04; lower finds more keypoints on small birds",
    );
    changed |= number(ui, "SIFT edge threshold", &mut f.sift_edge_threshold, 0.0..=100.0, "", "OpenCV default 10");
    changed |= number(ui, "SIFT octave layers", &mut f.sift_octave_layers, 1..=10, "", "OpenCV default 3");
    changed |=
        number(ui, "SIFT sigma", &mut f.sift_sigma, 0.1..=10.0, "", "Gaussian sigma of octave 0 (OpenCV default 1.6)");
    changed |= number(
        ui,
        "SIFT full resolution up to",
        &mut f.sift_full_resolution_max_px,
        0..=10_000,
        "px",
        "crops with a longer shorter side go to SIFT at half resolution (0 = never)",
    );
    changed |= number(
        ui,
        "reuse unchanged crops up to",
        &mut f.sift_reuse_max_mean_abs_diff,
        0.0..=255.0,
        "grey levels",
        "a crop whose pixels differ from an earlier frame's by at most this mean takes that frame's keypoints (0 = SIFT on every frame)",
    );
    changed |= number(
        ui,
        "reuse box margin",
        &mut f.sift_reuse_box_margin_px,
        0..=256,
        "px",
        "keypoints are kept this far around a box, so a box that moved this much still reuses them",
    );
    changed
}

fn matching_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let m = &mut config.matching;
    let mut changed = false;
    changed |= number(
        ui,
        "ratio test",
        &mut m.ratio,
        0.0..=1.0,
        "",
        "keep a match when best / second-best distance is below this (Lowe: 0.8)",
    );
    changed |= flag(ui, "cross-check", &mut m.cross_check, "keep only mutual best matches (the paper's code)");
    changed |= flag(
        ui,
        "landmark rule",
        &mut m.landmark_rule,
        "the paper's rule: the nearest landmark must agree in both views",
    );
    changed |= choice(
        ui,
        "landmark rule measures from",
        &mut m.landmark_reference,
        &[
            (LandmarkReference::Keypoint, "the keypoint (paper's code)"),
            (LandmarkReference::BoxCentre, "the box centre"),
        ],
        "which point of a match the landmark rule looks up",
    );
    changed |= number(
        ui,
        "common landmarks at least",
        &mut m.min_common_landmarks,
        0..=100,
        "",
        "a camera pair needs this many landmarks placed in both views for the landmark rule",
    );
    changed |= flag(
        ui,
        "epipolar rule",
        &mut m.epipolar_rule,
        "reject matches far from the epipolar geometry (needs calibrated cameras)",
    );
    changed |= number(ui, "max Sampson distance", &mut m.max_sampson_px, 0.0..=1000.0, "px", "epipolar rule threshold");
    changed |= number(
        ui,
        "votes at least",
        &mut m.min_votes,
        1..=1000,
        "",
        "a box pair needs this many surviving matches to be a correspondence",
    );
    changed |= flag(
        ui,
        "box-centre association",
        &mut m.box_centre_association,
        "fast path without SIFT: associate box centres by landmark cell and epipolar distance",
    );
    changed |= flag(
        ui,
        "fill in with box centres",
        &mut m.centre_fill_in,
        "SIFT path: boxes SIFT left unpaired are also paired by their centres, after every SIFT correspondence",
    );
    changed |= flag(
        ui,
        "SIFT on unpairable boxes too",
        &mut m.sift_unpairable_boxes,
        "off: a run runs no SIFT on a box that no box of another view could pair with (none within the box-centre max Sampson of its epipolar line: a false detection, a bird one camera sees); on: on those too",
    );
    changed |= number(
        ui,
        "box-centre max Sampson",
        &mut m.centre_max_sampson_px,
        0.0..=1000.0,
        "px",
        "fast path: largest Sampson distance of two box centres to pair them",
    );
    changed |= number(
        ui,
        "association max residual",
        &mut m.association_max_residual_px,
        0.0..=1000.0,
        "px",
        "joining views into one bird: every view's triangulation residual must stay under this; 0 turns it off",
    );
    changed
}

fn tracking_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let t = &mut config.tracking;
    let mut changed = false;
    changed |= choice(
        ui,
        "assignment",
        &mut t.assignment,
        &[(AssignmentMethod::Hungarian, "Hungarian (global)"), (AssignmentMethod::Greedy, "greedy nearest (paper)")],
        "how predictions and observations are paired each frame",
    );
    changed |= flag(
        ui,
        "tracks claim their boxes",
        &mut t.claim_boxes,
        "tracks take the boxes their predictions project onto in each camera and are triangulated from them; only unexplained boxes start tracks",
    );
    changed |= flag(
        ui,
        "SIFT on claimed boxes too",
        &mut t.sift_claimed_boxes,
        "off: a run runs SIFT only on the boxes no track claimed (claimed ones update only their track; the centre fill-in still pairs them across views), several times faster; on: on every box, so the run's match statistics cover all of them",
    );
    changed |= number(
        ui,
        "merged box: tracks inside",
        &mut t.shared_box_tracks,
        0..=20,
        "",
        "a box around this many confirmed tracks' predictions is taken for a merged box and updates none of them; 0 = off",
    );
    changed |= flag(
        ui,
        "merged box: nearest box only",
        &mut t.shared_box_nearest,
        "a prediction counts for a box only when that box is also the nearest one to it (two close birds seen as two boxes keep them)",
    );
    changed |= number(
        ui,
        "jerk noise PSD",
        &mut t.jerk_psd_m2_per_s5,
        0.0..=1e6,
        "m2/s5",
        "white jerk driving the constant-acceleration Kalman model",
    );
    changed |= flag(
        ui,
        "perched mode",
        &mut t.perched_mode,
        "a second motion mode for perched birds (IMM filter): the position holds still while a bird sits, and the filter switches to constant acceleration at take-off",
    );
    changed |= number(
        ui,
        "perched drift",
        &mut t.perched_drift_std_m,
        0.0..=1.0,
        "m/frame",
        "how far a perched bird's position may drift per frame, per axis",
    );
    changed |= number(
        ui,
        "mean perched time",
        &mut t.perched_mean_secs,
        0.01..=3600.0,
        "s",
        "how long a bird stays perched on average (sets the take-off probability per frame)",
    );
    changed |= number(
        ui,
        "mean moving time",
        &mut t.moving_mean_secs,
        0.01..=3600.0,
        "s",
        "how long a bird keeps moving on average before it settles",
    );
    changed |= number(
        ui,
        "perched coast frames",
        &mut t.perched_max_coast_frames,
        0..=10000,
        "frames",
        "a perched track (probability at least the value below) coasts through this many missed frames",
    );
    changed |= number(
        ui,
        "perched coast probability",
        &mut t.perched_coast_probability,
        0.0..=1.0,
        "",
        "perched probability at the last update above which the perched coast limit applies",
    );
    changed |= number(
        ui,
        "3D position std",
        &mut t.position_std_m,
        0.0..=10.0,
        "m",
        "standard deviation of a triangulated position, per axis",
    );
    changed |= number(
        ui,
        "triangulated view std",
        &mut t.triangulated_view_std_px,
        0.0..=100.0,
        "px",
        "pixel error per view that shapes a claimed point's covariance along its rays; 0 = the position std alone",
    );
    changed |= number(
        ui,
        "pixel std",
        &mut t.pixel_std_px,
        0.0..=100.0,
        "px",
        "standard deviation of a single-view observation",
    );
    changed |= number(
        ui,
        "initial velocity std",
        &mut t.initial_velocity_std_m_per_s,
        0.0..=100.0,
        "m/s",
        "velocity uncertainty of a new track",
    );
    changed |= number(
        ui,
        "initial acceleration std",
        &mut t.initial_acceleration_std_m_per_s2,
        0.0..=1000.0,
        "m/s2",
        "acceleration uncertainty of a new track",
    );
    changed |= number(
        ui,
        "3D gate (chi2, 3 dof)",
        &mut t.gate_chi2_3d,
        0.0..=1000.0,
        "",
        "Mahalanobis gate for 3D observations (16.27: 99.9 %)",
    );
    changed |= number(
        ui,
        "robust update above (chi2)",
        &mut t.robust_update_chi2_3d,
        0.0..=1000.0,
        "",
        "a point farther than this from the prediction of a track with a neighbour counts less (0: off)",
    );
    changed |= number(
        ui,
        "robust update neighbour",
        &mut t.robust_neighbour_m,
        0.0..=10.0,
        "m",
        "the robust update applies while another track is this near (0: always)",
    );
    changed |= number(
        ui,
        "2D gate (chi2, 2 dof)",
        &mut t.gate_chi2_2d,
        0.0..=1000.0,
        "",
        "Mahalanobis gate for single-view observations (13.82: 99.9 %)",
    );
    changed |= number(
        ui,
        "max gate distance",
        &mut t.max_gate_distance_m,
        0.0..=100.0,
        "m",
        "hard cap between a prediction and a 3D observation",
    );
    changed |= number(
        ui,
        "confirm after hits",
        &mut t.confirm_hits,
        1..=100,
        "",
        "a tentative track is confirmed after this many updates",
    );
    changed |= number(
        ui,
        "tentative misses",
        &mut t.tentative_max_misses,
        0..=100,
        "",
        "a tentative track is dropped after this many consecutive misses",
    );
    changed |= number(
        ui,
        "single-view ray distance",
        &mut t.max_single_view_ray_distance_m,
        0.0..=10.0,
        "m",
        "hard cap between a prediction and a single-view observation's ray",
    );
    changed |= number(
        ui,
        "confirm with views at least",
        &mut t.confirm_min_views,
        2..=20,
        "",
        "a tentative track is confirmed only once an update was triangulated from this many views",
    );
    changed |= number(
        ui,
        "low-view cost",
        &mut t.low_view_cost,
        0.0..=1000.0,
        "",
        "assignment cost added to a point seen by fewer views than 'confirm with views', so tracks prefer well-seen points",
    );
    changed |= number(
        ui,
        "coast acceleration decay",
        &mut t.coast_acceleration_decay_secs,
        0.0..=100.0,
        "s",
        "while coasting or seen by single cameras, a track's acceleration decays with this time constant",
    );
    changed |= number(
        ui,
        "coast frames",
        &mut t.max_coast_frames,
        0..=1000,
        "frames",
        "a confirmed track coasts through this many missed frames",
    );
    changed |= number(
        ui,
        "birth separation",
        &mut t.birth_min_separation_m,
        0.0..=10.0,
        "m",
        "no new track starts this close to a track updated this frame",
    );
    changed |= number(
        ui,
        "gap closing up to",
        &mut t.gap_close_max_secs,
        0.0..=600.0,
        "s",
        "link a track end to a later start at most this long after; 0 disables",
    );
    changed |= number(
        ui,
        "gap closing max speed",
        &mut t.gap_close_max_speed_m_per_s,
        0.0..=100.0,
        "m/s",
        "straight-line speed needed to bridge a gap may not exceed this",
    );
    changed |= number(
        ui,
        "gap closing gate (chi2)",
        &mut t.gap_close_gate_chi2,
        0.0..=1000.0,
        "",
        "Mahalanobis gate between predicted and observed start",
    );
    changed |= number(
        ui,
        "gap closing overlap up to",
        &mut t.gap_close_max_overlap_frames,
        0..=10000,
        "frames",
        "a track that goes on this many frames after a later one starts can still be linked to it (its frames after its last 3D point before the start are dropped)",
    );
    changed |=
        number(ui, "min track hits", &mut t.min_track_hits, 0..=1000, "", "shorter tracks are dropped as clutter");
    changed |= number(
        ui,
        "encounter resolution distance",
        &mut t.encounter_distance_m,
        0.0..=10.0,
        "m",
        "offline: two tracks closer than this are decided again (keep or swap) with the frames on both sides; 0 = off",
    );
    changed |= number(
        ui,
        "encounter window",
        &mut t.encounter_window_frames,
        0..=1000,
        "frames",
        "frames before and after an encounter whose points score keep and swap",
    );
    changed |= number(
        ui,
        "encounter jerk PSD",
        &mut t.encounter_jerk_psd_m2_per_s5,
        0.0..=1e6,
        "m2/s5",
        "motion model the encounter hypotheses are scored with; 0 = the tracker's",
    );
    changed |= number(
        ui,
        "encounter merge gap",
        &mut t.encounter_merge_gap_frames,
        0..=1000,
        "frames",
        "close runs this few frames apart form one encounter",
    );
    changed |= number(
        ui,
        "encounter swap margin",
        &mut t.encounter_swap_margin,
        0.0..=1e6,
        "",
        "swap only when keeping costs more than swapping by over this (negative log likelihood x2)",
    );
    changed |= flag(
        ui,
        "smooth trajectories",
        &mut t.smooth_trajectories,
        "offline: each written position also uses the frames after it (forward and backward filter fused)",
    );
    changed |= number(
        ui,
        "frames kept in memory",
        &mut t.memory_tail_frames,
        0..=1_000_000,
        "frames",
        "a live track keeps its last this many frames in memory and the older ones in a temporary file, so a long run's memory stays flat (the same trajectories); 0 = all in memory",
    );
    changed |= flag(
        ui,
        "identity vote",
        &mut t.identity_vote,
        "offline: track the detections again in 11 passes (backwards in time, and with small changes of the settings) and relink the run's tracks where most passes say a bird goes on into another track; only identities change",
    );
    changed |= number(
        ui,
        "vote: same bird within",
        &mut t.identity_vote_match_m,
        0.0..=10.0,
        "m",
        "a run's point and a pass's point this close in a frame follow the same bird",
    );
    changed |= number(
        ui,
        "vote: link window",
        &mut t.identity_vote_window_frames,
        0..=100_000,
        "frames",
        "a pass's track going on into another piece of the run within this many frames votes for that link",
    );
    changed |= number(
        ui,
        "vote: fallback pairing",
        &mut t.identity_vote_fallback_m,
        0.0..=10.0,
        "m",
        "pieces a relink left alone are paired nearest first when this close",
    );
    changed |= number(
        ui,
        "vote: share for a relink",
        &mut t.identity_vote_min_share,
        0.0..=1.0,
        "",
        "a link other than the run's own needs at least this share of all the voices (passes and run)",
    );
    changed |= flag(
        ui,
        "identity by leg bands",
        &mut t.band_identity,
        "offline, when the project has birds.csv (bird_id,band_left,band_right) and band readings (detections/<camera>_bands.csv): cut every track where it meets another and name each piece after the bird whose bands its boxes showed; track ids become the roster's bird ids",
    );
    changed |= number(
        ui,
        "bands: cut where tracks meet within",
        &mut t.band_cut_distance_m,
        0.0..=10.0,
        "m",
        "two tracks closer than this meet, and each is cut where they came closest",
    );
    changed |= number(
        ui,
        "bands: margin to name a piece",
        &mut t.band_min_margin,
        0.0..=1000.0,
        "nats",
        "a piece is named only when its readings favour one bird over every other by this log-likelihood",
    );
    changed |= number(
        ui,
        "bands: one camera counts at most",
        &mut t.band_camera_cap,
        0.0..=1000.0,
        "nats",
        "one camera's readings count for at most this much in a piece's margin, so that one camera alone cannot name a piece",
    );
    changed |= number(
        ui,
        "bands: exchange names by",
        &mut t.band_swap_margin,
        0.0..=1000.0,
        "nats",
        "two named pieces at the same time exchange names when their readings favour it by this much, and an exchange of names across a meeting of two tracks moves to the frame the readings favour by more than this; 0 never",
    );
    changed |= number(
        ui,
        "bands: carry a bird on within",
        &mut t.band_fill_gate_m,
        0.0..=10.0,
        "m",
        "a piece no reading names takes the name of the one bird whose observations stop where it starts and start again where it stops, when the ends meet within this distance; 0 never",
    );
    changed |= number(
        ui,
        "bands: misread share",
        &mut t.band_misread_share,
        0.0001..=0.9999,
        "",
        "share of readings that name a colour the bird does not wear",
    );
    changed |= text(
        ui,
        "bands: unreadable colours",
        &mut t.band_unreadable_colours,
        "colours the band reader does not report, comma-separated (a bird wearing one is known by its other band)",
    );
    changed |= number(
        ui,
        "ID-switch encounter distance",
        &mut t.switch_close_distance_m,
        0.0..=10.0,
        "m",
        "two tracks closer than this form an encounter",
    );
    changed |= number(
        ui,
        "implausible speed",
        &mut t.max_plausible_speed_m_per_s,
        0.0..=1000.0,
        "m/s",
        "a track moving faster than this between two rows jumped",
    );
    changed |= number(
        ui,
        "ID-switch weak evidence",
        &mut t.switch_weak_evidence_frames,
        0..=100_000,
        "frames",
        "a track triangulated again after this many frames in a row on at most one view is listed (reacquired); 0 = off",
    );
    changed |= number(
        ui,
        "ID-switch review window",
        &mut t.switch_event_window_frames,
        0..=100_000,
        "frames",
        "candidates about the same tracks within this many frames form one review event; 0 = every candidate alone",
    );
    changed
}

fn batch_ui(ui: &mut Ui, config: &mut EngineConfig) -> bool {
    let b = &mut config.batch;
    let mut changed = false;
    changed |= number(
        ui,
        "stitch agreement distance",
        &mut b.stitch_max_distance_m,
        0.0..=10.0,
        "m",
        "two chunks' tracks agree in an overlap frame when this close",
    );
    changed |= number(
        ui,
        "stitch min agreeing frames",
        &mut b.stitch_min_shared_frames,
        0..=10_000,
        "frames",
        "two chunks' tracks are linked only if they agree in this many overlap frames",
    );
    changed
}

/// Draws every section into `ui`, editing `params`; returns whether anything changed.
pub fn params_ui(ui: &mut Ui, params: &mut EngineConfig) -> bool {
    let mut changed = false;
    ui.heading("Parameters");
    ui.label("Saved with the project (project.toml [params]). Hover a name for what it does.");
    egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
        for section in SECTIONS {
            egui::CollapsingHeader::new(section.title).default_open(true).show(ui, |ui| {
                egui::Grid::new(section.title).num_columns(2).show(ui, |ui| {
                    changed |= (section.fields)(ui, params);
                });
                if ui.small_button("Reset to defaults").clicked() {
                    (section.reset)(params);
                    changed = true;
                }
            });
        }
    });
    changed
}
