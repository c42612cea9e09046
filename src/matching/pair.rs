//! One camera pair: its static context (landmark diagrams restricted to the landmarks both views
//! share, the fundamental matrix of the calibrated pair) and the matching of one frame.

use super::assign::max_assignment;
use super::knn::{match_descriptors, RawMatch};
use crate::config::{LandmarkReference, MatchingConfig};
use crate::detect::Detection;
use crate::features::FrameFeatures;
use crate::geometry::Camera;
use crate::landmarks::{BoundedVoronoi, Landmark2d};
use crate::Result;
use nalgebra::{Matrix3, Point2, Vector3};
use serde::Serialize;

/// What happened to a putative match.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MatchFate {
    Kept,
    RejectedLandmark,
    RejectedEpipolar,
    /// Both rules rejected it.
    RejectedBoth,
    /// It passed the rules but links two boxes that the clustering did not pair (it voted for a
    /// losing box pair).
    RejectedCluster,
}

/// A putative match with its fate, in both views' pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ViewMatch {
    pub keypoint_a: usize,
    pub keypoint_b: usize,
    pub box_a: usize,
    pub box_b: usize,
    pub a_px: [f64; 2],
    pub b_px: [f64; 2],
    /// L2 distance of the two SIFT descriptors.
    pub descriptor_distance: f64,
    /// Lowe's ratio: this distance over the second-best candidate's.
    pub ratio: f64,
    /// Sampson distance, pixels (when the pair is calibrated).
    pub sampson_px: Option<f64>,
    pub fate: MatchFate,
}

/// A one-to-one box correspondence of the pair, with the number of surviving matches that
/// voted for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoxCorrespondence {
    pub box_a: usize,
    pub box_b: usize,
    pub votes: usize,
}

/// The matches of one pair in one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairMatches {
    pub camera_a: usize,
    pub camera_b: usize,
    pub matches: Vec<ViewMatch>,
    pub correspondences: Vec<BoxCorrespondence>,
}

/// Static context of a camera pair for a run.
pub struct PairContext {
    pub camera_a: usize,
    pub camera_b: usize,
    /// Diagrams of the landmarks placed in both views (`None`: rule off or too few landmarks).
    pub voronoi_a: Option<BoundedVoronoi>,
    pub voronoi_b: Option<BoundedVoronoi>,
    /// Fundamental matrix on undistorted pixels, `x_bᵀ F x_a = 0`, and the two cameras.
    pub epipolar: Option<Epipolar>,
    /// Why a requested rule cannot run for this pair (reported to the user).
    pub warnings: Vec<String>,
}

/// Epipolar geometry of a calibrated pair.
#[derive(Debug, Clone)]
pub struct Epipolar {
    pub f: Matrix3<f64>,
    pub camera_a: Camera,
    pub camera_b: Camera,
}

impl Epipolar {
    /// `F = K_b⁻ᵀ [t]ₓ R K_a⁻¹` of the relative pose from A to B.
    pub fn new(a: &Camera, b: &Camera) -> Option<Self> {
        let ra = a.camera_from_world_rotation();
        let rb = b.camera_from_world_rotation();
        let r = rb * ra.transpose();
        let t = b.tvec - r * a.tvec;
        if t.norm() < 1e-9 {
            return None;
        }
        let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
        let e = tx * r;
        let f = b.k.try_inverse()?.transpose() * e * a.k.try_inverse()?;
        Some(Self { f, camera_a: a.clone(), camera_b: b.clone() })
    }

    /// Sampson distance of a pixel pair (distorted pixels; undistorted here), pixels.
    pub fn sampson_px(&self, a_px: [f64; 2], b_px: [f64; 2]) -> f64 {
        let ua = self.camera_a.undistort_pixel(&Point2::new(a_px[0], a_px[1]));
        let ub = self.camera_b.undistort_pixel(&Point2::new(b_px[0], b_px[1]));
        self.sampson_undistorted_px(ua, ub)
    }

    /// Sampson distance of every pair of two lists of pixels (distorted; each undistorted once,
    /// so it costs |a| + |b| undistortions instead of 2 · |a| · |b|), `[i][j]` for `a[i]`, `b[j]`:
    /// the same values as [`Self::sampson_px`].
    pub fn sampson_matrix_px(&self, a_px: &[[f64; 2]], b_px: &[[f64; 2]]) -> Vec<Vec<f64>> {
        let ua = undistorted(&self.camera_a, a_px);
        let ub = undistorted(&self.camera_b, b_px);
        self.sampson_matrix_undistorted_px(&ua, &ub)
    }

    /// [`Self::sampson_matrix_px`] of pixels already undistorted by their cameras
    /// (`Camera::undistort_pixel`), as a caller that pairs one camera's pixels with several
    /// others has them.
    pub fn sampson_matrix_undistorted_px(&self, ua: &[Point2<f64>], ub: &[Point2<f64>]) -> Vec<Vec<f64>> {
        ua.iter().map(|a| ub.iter().map(|b| self.sampson_undistorted_px(*a, *b)).collect()).collect()
    }

    fn sampson_undistorted_px(&self, ua: Point2<f64>, ub: Point2<f64>) -> f64 {
        let xa = Vector3::new(ua.x, ua.y, 1.0);
        let xb = Vector3::new(ub.x, ub.y, 1.0);
        let fxa = self.f * xa;
        let ftxb = self.f.transpose() * xb;
        let num = xb.dot(&fxa);
        let den = fxa.x * fxa.x + fxa.y * fxa.y + ftxb.x * ftxb.x + ftxb.y * ftxb.y;
        if den <= 0.0 {
            return f64::INFINITY;
        }
        (num * num / den).sqrt()
    }
}

impl PairContext {
    /// Builds the pair's context from each view's placed landmarks (name, x, y) and optional
    /// calibrated cameras.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        camera_a: usize,
        camera_b: usize,
        landmarks_a: &[(String, f64, f64)],
        landmarks_b: &[(String, f64, f64)],
        size_a: (u32, u32),
        size_b: (u32, u32),
        calibrated: Option<(&Camera, &Camera)>,
        config: &MatchingConfig,
    ) -> Result<Self> {
        let mut warnings = Vec::new();
        let (mut voronoi_a, mut voronoi_b) = (None, None);
        if config.landmark_rule {
            let common: Vec<&String> =
                landmarks_a.iter().map(|l| &l.0).filter(|n| landmarks_b.iter().any(|m| &m.0 == *n)).collect();
            if common.len() < config.min_common_landmarks.max(1) {
                warnings.push(format!(
                    "only {} landmark(s) placed in both views (need {}): the landmark rule is skipped for this pair",
                    common.len(),
                    config.min_common_landmarks
                ));
            } else {
                let pick = |ls: &[(String, f64, f64)]| -> Vec<Landmark2d> {
                    ls.iter()
                        .filter(|l| common.contains(&&l.0))
                        .map(|l| Landmark2d { name: l.0.clone(), x_px: l.1, y_px: l.2 })
                        .collect()
                };
                voronoi_a = Some(BoundedVoronoi::new(&pick(landmarks_a), size_a.0, size_a.1)?);
                voronoi_b = Some(BoundedVoronoi::new(&pick(landmarks_b), size_b.0, size_b.1)?);
            }
        }
        let mut epipolar = None;
        if config.epipolar_rule || config.box_centre_association {
            match calibrated {
                Some((a, b)) => epipolar = Epipolar::new(a, b),
                None => warnings.push("the pair is not calibrated: the epipolar rule is skipped".into()),
            }
        }
        Ok(Self { camera_a, camera_b, voronoi_a, voronoi_b, epipolar, warnings })
    }

    /// Whether both points fall in cells of the same landmark (true when the rule is off).
    pub fn same_landmark(&self, a_px: [f64; 2], b_px: [f64; 2]) -> bool {
        match (&self.voronoi_a, &self.voronoi_b) {
            (Some(va), Some(vb)) => {
                let na = va.nearest_name(a_px[0], a_px[1]);
                na.is_some() && na == vb.nearest_name(b_px[0], b_px[1])
            }
            _ => true,
        }
    }

    /// Matches one frame of the pair.
    pub fn match_frame(
        &self,
        features_a: &FrameFeatures,
        features_b: &FrameFeatures,
        boxes_a: &[Detection],
        boxes_b: &[Detection],
        config: &MatchingConfig,
    ) -> Result<PairMatches> {
        self.match_frame_timed(features_a, features_b, boxes_a, boxes_b, config, None)
    }

    /// As [`Self::match_frame`], adding each step's thread-CPU time to `times` when given (the
    /// benchmark's hook; `None` reads no clock).
    pub fn match_frame_timed(
        &self,
        features_a: &FrameFeatures,
        features_b: &FrameFeatures,
        boxes_a: &[Detection],
        boxes_b: &[Detection],
        config: &MatchingConfig,
        times: Option<&mut PairStageTimes>,
    ) -> Result<PairMatches> {
        let mut lap = crate::bench::Lap::start(times.is_some());
        let raw =
            match_descriptors(&features_a.descriptors, &features_b.descriptors, config.ratio, config.cross_check)?;
        let matching_secs = lap.take();
        let mut matches: Vec<ViewMatch> =
            raw.iter().map(|m| self.judge(m, features_a, features_b, boxes_a, boxes_b, config)).collect();
        let rejection_secs = lap.take();
        let plausible = |a: usize, b: usize| self.plausible_pair(&boxes_a[a], &boxes_b[b], config);
        let correspondences = vote(&matches, boxes_a.len(), boxes_b.len(), config.min_votes, &plausible);
        for m in matches.iter_mut().filter(|m| m.fate == MatchFate::Kept) {
            if !correspondences.iter().any(|c| c.box_a == m.box_a && c.box_b == m.box_b) {
                m.fate = MatchFate::RejectedCluster;
            }
        }
        if let Some(t) = times {
            t.matching_secs += matching_secs;
            t.rejection_secs += rejection_secs;
            t.clustering_secs += lap.take();
        }
        Ok(PairMatches { camera_a: self.camera_a, camera_b: self.camera_b, matches, correspondences })
    }

    fn judge(
        &self,
        m: &RawMatch,
        fa: &FrameFeatures,
        fb: &FrameFeatures,
        boxes_a: &[Detection],
        boxes_b: &[Detection],
        config: &MatchingConfig,
    ) -> ViewMatch {
        let ka = fa.keypoints[m.a];
        let kb = fb.keypoints[m.b];
        let a_px = [ka.x_px, ka.y_px];
        let b_px = [kb.x_px, kb.y_px];
        let (ref_a, ref_b) = match config.landmark_reference {
            LandmarkReference::Keypoint => (a_px, b_px),
            LandmarkReference::BoxCentre => (boxes_a[ka.box_index].centre_px(), boxes_b[kb.box_index].centre_px()),
        };
        let landmark_ok = self.same_landmark(ref_a, ref_b);
        let sampson = self.epipolar.as_ref().map(|e| e.sampson_px(a_px, b_px));
        let epipolar_ok = !config.epipolar_rule || sampson.is_none_or(|s| s <= config.max_sampson_px);
        let fate = match (landmark_ok, epipolar_ok) {
            (true, true) => MatchFate::Kept,
            (false, true) => MatchFate::RejectedLandmark,
            (true, false) => MatchFate::RejectedEpipolar,
            (false, false) => MatchFate::RejectedBoth,
        };
        ViewMatch {
            keypoint_a: m.a,
            keypoint_b: m.b,
            box_a: ka.box_index,
            box_b: kb.box_index,
            a_px,
            b_px,
            descriptor_distance: m.distance,
            ratio: m.ratio,
            sampson_px: sampson,
            fate,
        }
    }

    /// [`Self::plausible_pair`] of every box of A with every box of B, `[a][b]`, from the box
    /// centres undistorted by the pair's cameras when the caller has them (`undistorted`: A's,
    /// B's), else undistorting each centre once here (the same results).
    pub fn plausible_pairs(
        &self,
        boxes_a: &[Detection],
        boxes_b: &[Detection],
        undistorted: Option<UndistortedPair<'_>>,
        config: &MatchingConfig,
    ) -> Vec<Vec<bool>> {
        match (&self.epipolar, config.epipolar_rule) {
            (Some(e), true) => sampson_of_centres(e, boxes_a, boxes_b, undistorted)
                .into_iter()
                .map(|row| row.into_iter().map(|s| s <= config.centre_max_sampson_px).collect())
                .collect(),
            _ => vec![vec![true; boxes_b.len()]; boxes_a.len()],
        }
    }

    /// Whether two boxes can show the same bird: their centres lie within
    /// `centre_max_sampson_px` of each other's epipolar line (always true when uncalibrated or
    /// when the epipolar rule is off).
    pub fn plausible_pair(&self, a: &Detection, b: &Detection, config: &MatchingConfig) -> bool {
        match (&self.epipolar, config.epipolar_rule) {
            (Some(e), true) => e.sampson_px(a.centre_px(), b.centre_px()) <= config.centre_max_sampson_px,
            _ => true,
        }
    }

    /// The SIFT-free fast path: pairs box centres by landmark cell and Sampson distance, one to
    /// one with the Hungarian method (score = margin under the threshold).
    pub fn associate_centres(
        &self,
        boxes_a: &[Detection],
        boxes_b: &[Detection],
        config: &MatchingConfig,
    ) -> PairMatches {
        self.associate_centres_with(boxes_a, boxes_b, None, config)
    }

    /// [`Self::associate_centres`], given the box centres undistorted by the pair's cameras when
    /// the caller has them (`undistorted`: A's, B's; the same result).
    pub fn associate_centres_with(
        &self,
        boxes_a: &[Detection],
        boxes_b: &[Detection],
        undistorted: Option<UndistortedPair<'_>>,
        config: &MatchingConfig,
    ) -> PairMatches {
        let mut scores = vec![vec![0i64; boxes_b.len()]; boxes_a.len()];
        if let Some(epi) = &self.epipolar {
            let sampson = sampson_of_centres(epi, boxes_a, boxes_b, undistorted);
            for (i, a) in boxes_a.iter().enumerate() {
                for (j, b) in boxes_b.iter().enumerate() {
                    let (ca, cb) = (a.centre_px(), b.centre_px());
                    if config.landmark_rule && !self.same_landmark(ca, cb) {
                        continue;
                    }
                    let s = sampson[i][j];
                    if s <= config.centre_max_sampson_px {
                        scores[i][j] = ((config.centre_max_sampson_px - s) * 1000.0) as i64 + 1;
                    }
                }
            }
        }
        let correspondences = max_assignment(&scores)
            .into_iter()
            .map(|(a, b)| BoxCorrespondence { box_a: a, box_b: b, votes: 1 })
            .collect();
        PairMatches { camera_a: self.camera_a, camera_b: self.camera_b, matches: Vec::new(), correspondences }
    }
}

/// Thread-CPU seconds of one pair's matching steps (filled by [`PairContext::match_frame_timed`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairStageTimes {
    /// Descriptor kNN with the ratio test (and cross check).
    pub matching_secs: f64,
    /// The landmark and epipolar rules applied to every match.
    pub rejection_secs: f64,
    /// Voting matches into box correspondences.
    pub clustering_secs: f64,
}

/// Votes kept matches per (box A, box B) and resolves a one-to-one correspondence by
/// assignment; box pairs that `plausible` refuses get no votes.
pub fn vote(
    matches: &[ViewMatch],
    boxes_a: usize,
    boxes_b: usize,
    min_votes: usize,
    plausible: &dyn Fn(usize, usize) -> bool,
) -> Vec<BoxCorrespondence> {
    let mut votes = vec![vec![0i64; boxes_b]; boxes_a];
    for m in matches.iter().filter(|m| m.fate == MatchFate::Kept) {
        if m.box_a < boxes_a && m.box_b < boxes_b {
            votes[m.box_a][m.box_b] += 1;
        }
    }
    for (a, row) in votes.iter_mut().enumerate() {
        for (b, v) in row.iter_mut().enumerate() {
            if *v > 0 && !plausible(a, b) {
                *v = 0;
            }
        }
    }
    max_assignment(&votes)
        .into_iter()
        .filter(|(a, b)| votes[*a][*b] as usize >= min_votes.max(1))
        .map(|(a, b)| BoxCorrespondence { box_a: a, box_b: b, votes: votes[a][b] as usize })
        .collect()
}

/// The box centres of a pair's two cameras, undistorted by them (A's, B's).
pub type UndistortedPair<'a> = (&'a [Point2<f64>], &'a [Point2<f64>]);

/// A camera's pixels undistorted (`Camera::undistort_pixel`).
pub fn undistorted(camera: &Camera, px: &[[f64; 2]]) -> Vec<Point2<f64>> {
    px.iter().map(|p| camera.undistort_pixel(&Point2::new(p[0], p[1]))).collect()
}

/// Sampson distances of two lists of boxes' centres, from the undistorted centres when given.
fn sampson_of_centres(
    epi: &Epipolar,
    boxes_a: &[Detection],
    boxes_b: &[Detection],
    undistorted: Option<UndistortedPair<'_>>,
) -> Vec<Vec<f64>> {
    match undistorted {
        Some((ua, ub)) => epi.sampson_matrix_undistorted_px(ua, ub),
        None => epi.sampson_matrix_px(&centres(boxes_a), &centres(boxes_b)),
    }
}

/// The centres of boxes, pixels.
pub fn centres(boxes: &[Detection]) -> Vec<[f64; 2]> {
    boxes.iter().map(Detection::centre_px).collect()
}
