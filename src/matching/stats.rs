//! Matching statistics (the paper's Tables 2–3, and more): keypoints per camera, matches and the
//! share rejected by each rule, and — with ground truth — precision and recall of matches, of box
//! correspondences and of multi-view bird observations.

use super::associate::BirdObservation;
use super::pair::{MatchFate, PairMatches};
use serde::Serialize;
use std::collections::BTreeMap;

/// Running min / max / mean / std (Welford).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Summary {
    pub count: usize,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub std: f64,
    #[serde(skip)]
    m2: f64,
}

impl Summary {
    pub fn add(&mut self, v: f64) {
        if self.count == 0 {
            self.min = v;
            self.max = v;
        }
        self.count += 1;
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        let d = v - self.mean;
        self.mean += d / self.count as f64;
        self.m2 += d * (v - self.mean);
        self.std = if self.count > 1 { (self.m2 / (self.count - 1) as f64).sqrt() } else { 0.0 };
    }
}

/// Match counts of a pair (one frame or accumulated).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct MatchStats {
    /// Putative matches after the ratio test / cross-check.
    pub initial: usize,
    pub kept: usize,
    pub rejected_landmark: usize,
    pub rejected_epipolar: usize,
    pub rejected_both: usize,
    /// Passed the rules but voted for a box pair the clustering did not keep.
    pub rejected_cluster: usize,
    /// With truth: putative matches linking boxes of the same bird.
    pub correct_initial: usize,
    /// With truth: kept matches linking boxes of the same bird.
    pub correct_kept: usize,
    pub box_correspondences: usize,
    pub correct_box_correspondences: usize,
    pub has_truth: bool,
}

impl MatchStats {
    pub fn add(&mut self, o: &MatchStats) {
        self.initial += o.initial;
        self.kept += o.kept;
        self.rejected_landmark += o.rejected_landmark;
        self.rejected_epipolar += o.rejected_epipolar;
        self.rejected_both += o.rejected_both;
        self.rejected_cluster += o.rejected_cluster;
        self.correct_initial += o.correct_initial;
        self.correct_kept += o.correct_kept;
        self.box_correspondences += o.box_correspondences;
        self.correct_box_correspondences += o.correct_box_correspondences;
        self.has_truth |= o.has_truth;
    }

    /// Correct kept / all kept.
    pub fn precision(&self) -> Option<f64> {
        (self.has_truth && self.kept > 0).then(|| self.correct_kept as f64 / self.kept as f64)
    }

    /// Correct kept / all correct putative matches.
    pub fn recall(&self) -> Option<f64> {
        (self.has_truth && self.correct_initial > 0).then(|| self.correct_kept as f64 / self.correct_initial as f64)
    }

    /// Correct putative / all putative (what the ratio test alone achieves).
    pub fn initial_precision(&self) -> Option<f64> {
        (self.has_truth && self.initial > 0).then(|| self.correct_initial as f64 / self.initial as f64)
    }

    pub fn kept_fraction(&self) -> f64 {
        if self.initial == 0 {
            0.0
        } else {
            self.kept as f64 / self.initial as f64
        }
    }

    pub fn box_precision(&self) -> Option<f64> {
        (self.has_truth && self.box_correspondences > 0)
            .then(|| self.correct_box_correspondences as f64 / self.box_correspondences as f64)
    }
}

/// Counts one pair's frame; `bird(camera, box)` gives the true bird of a box when known.
/// The truth of a box: `None` without truth, else the birds it shows (empty: false positive).
pub type BoxTruth<'a> = &'a dyn Fn(usize, usize) -> Option<Vec<u32>>;

fn share_bird(x: &Option<Vec<u32>>, y: &Option<Vec<u32>>) -> bool {
    match (x, y) {
        (Some(a), Some(b)) => a.iter().any(|i| b.contains(i)),
        _ => false,
    }
}

pub fn pair_stats(p: &PairMatches, bird: BoxTruth<'_>) -> MatchStats {
    let mut s = MatchStats::default();
    let truth = |cam: usize, b: usize| bird(cam, b);
    s.has_truth = truth(p.camera_a, 0).is_some() || truth(p.camera_b, 0).is_some();
    let same = |a: usize, b: usize| -> bool { share_bird(&truth(p.camera_a, a), &truth(p.camera_b, b)) };
    for m in &p.matches {
        s.initial += 1;
        let ok = same(m.box_a, m.box_b);
        s.correct_initial += ok as usize;
        match m.fate {
            MatchFate::Kept => {
                s.kept += 1;
                s.correct_kept += ok as usize;
            }
            MatchFate::RejectedLandmark => s.rejected_landmark += 1,
            MatchFate::RejectedEpipolar => s.rejected_epipolar += 1,
            MatchFate::RejectedBoth => s.rejected_both += 1,
            MatchFate::RejectedCluster => s.rejected_cluster += 1,
        }
    }
    for c in &p.correspondences {
        s.box_correspondences += 1;
        s.correct_box_correspondences += same(c.box_a, c.box_b) as usize;
    }
    s
}

/// Multi-view observation counts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ObservationStats {
    pub observations: usize,
    /// All views of the observation show the same true bird.
    pub correct: usize,
    pub views: usize,
    pub has_truth: bool,
}

impl ObservationStats {
    pub fn precision(&self) -> Option<f64> {
        (self.has_truth && self.observations > 0).then(|| self.correct as f64 / self.observations as f64)
    }

    pub fn add(&mut self, o: &ObservationStats) {
        self.observations += o.observations;
        self.correct += o.correct;
        self.views += o.views;
        self.has_truth |= o.has_truth;
    }
}

pub fn observation_stats(obs: &[BirdObservation], bird: BoxTruth<'_>) -> ObservationStats {
    let mut s = ObservationStats::default();
    for o in obs {
        s.observations += 1;
        s.views += o.views.len();
        s.has_truth |= o.views.iter().any(|(c, b)| bird(*c, *b).is_some());
        // Correct when one bird is inside every view's box.
        let ids: Vec<Vec<u32>> = o.views.iter().map(|(c, b)| bird(*c, *b).unwrap_or_default()).collect();
        if ids[0].iter().any(|i| ids.iter().all(|v| v.contains(i))) {
            s.correct += 1;
        }
    }
    s
}

/// How many of a run's boxes SIFT described and why the others were left out, for `aviary
/// run`, `aviary bench` and the app's Report tab: "SIFT on 180 of 9248 boxes (1.9 %): 9000
/// claimed by tracks, 68 unpairable". `unpairable`: boxes no box of another view could pair with
/// (`matching.sift_unpairable_boxes`); the rest of those not described were claimed by tracks.
pub fn sift_boxes_note(boxes: usize, described: usize, unpairable: usize) -> String {
    let pct = if boxes > 0 { 100.0 * described as f64 / boxes as f64 } else { 0.0 };
    let claimed = boxes.saturating_sub(described + unpairable);
    let mut why = Vec::new();
    if claimed > 0 {
        why.push(format!("{claimed} claimed by tracks"));
    }
    if unpairable > 0 {
        why.push(format!("{unpairable} unpairable"));
    }
    let why = if why.is_empty() { String::new() } else { format!(": {}", why.join(", ")) };
    format!("SIFT on {described} of {boxes} boxes ({pct:.1} %){why}")
}

/// Statistics of a whole run of `aviary match`.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct RunMatchStats {
    pub frames: usize,
    /// Detection boxes of the frames, and those SIFT described (in a run, the ones no track had
    /// claimed, unless `tracking.sift_claimed_boxes`, and that a box of another view could pair
    /// with, unless `matching.sift_unpairable_boxes`; none on the box-centre fast path).
    pub boxes: usize,
    pub described_boxes: usize,
    /// Boxes left out of SIFT because no box of another view could pair with them (those a track
    /// claimed as well are counted as claimed).
    pub unpairable_boxes: usize,
    /// Keypoints per frame, by camera name.
    pub keypoints: BTreeMap<String, Summary>,
    /// Per pair "A,B".
    pub pairs: BTreeMap<String, PairReport>,
    pub all_pairs: PairReport,
    /// Multi-view observations as associated.
    pub observations: ObservationStats,
    /// The triangulated birds (views that disagreed dropped).
    pub birds: ObservationStats,
    pub warnings: Vec<String>,
}

/// A pair's accumulated counts and the rates derived from them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct PairReport {
    pub counts: MatchStats,
    pub kept_fraction: f64,
    pub rejected_landmark_fraction: f64,
    pub rejected_epipolar_fraction: f64,
    pub rejected_both_fraction: f64,
    pub rejected_cluster_fraction: f64,
    pub initial_precision: Option<f64>,
    pub precision: Option<f64>,
    pub recall: Option<f64>,
    pub box_precision: Option<f64>,
}

impl PairReport {
    pub fn from_counts(c: MatchStats) -> Self {
        let f = |n: usize| if c.initial == 0 { 0.0 } else { n as f64 / c.initial as f64 };
        Self {
            counts: c,
            kept_fraction: c.kept_fraction(),
            rejected_landmark_fraction: f(c.rejected_landmark),
            rejected_epipolar_fraction: f(c.rejected_epipolar),
            rejected_both_fraction: f(c.rejected_both),
            rejected_cluster_fraction: f(c.rejected_cluster),
            initial_precision: c.initial_precision(),
            precision: c.precision(),
            recall: c.recall(),
            box_precision: c.box_precision(),
        }
    }
}
