//! Tracking evaluation: CLEAR-MOT, identity metrics (IDF1) and HOTA, computed the way the
//! reference tools compute them, plus the paper's tracking table.
//!
//! Two reference implementations disagree on details, so both are implemented where they do:
//! - [`clear::MotAccumulator`] follows **py-motmetrics 1.4.0**: a pair may match iff its distance is
//!   defined (boxes: 1 − IoU ≤ 0.5; points: Euclidean distance ≤ threshold); correspondences of
//!   the previous match are kept while still valid, the rest is a minimum-distance assignment;
//!   MOTP is the mean *distance* of matches (1 − IoU for boxes, metres for points); MT counts
//!   tracked ratio ≥ 0.8, ML < 0.2; IDSW are its `SWITCH` events.
//! - [`clear::trackeval_clear`], [`identity::trackeval_identity`] and [`hota::hota`] follow
//!   **TrackEval**: matching maximises 1000·(same id as the previous timestep) + similarity among
//!   pairs with similarity ≥ 0.5; MOTP is the mean *similarity*; MT counts ratio > 0.8; HOTA is the
//!   mean over α = 0.05, 0.10, …, 0.95.
//!
//! Similarity of 3D points (for TrackEval's metrics and HOTA): s = max(0, 1 − d / (2·threshold)),
//! so s ≥ 0.5 exactly when d ≤ threshold (the same pairs motmetrics may match), s = 1 at d = 0,
//! and HOTA's α sweep asks for localisation from 1.9·threshold (α = 0.05) down to 0.1·threshold
//! (α = 0.95).
//!
//! What the product reports ([`EvalReport`]): CLEAR-MOT in motmetrics' convention (MOTP as a
//! distance, MT ≥ 0.8) as the headline, TrackEval's CLEAR beside it, IDF1 (identical in both but
//! for empty inputs), HOTA from TrackEval, and the paper's table (ID switches from motmetrics).

pub mod clear;
pub mod hota;
pub mod identity;
pub mod input;
pub mod paper;

pub use clear::{MotAccumulator, MotEvent, MotEventKind, MotMetrics, TrackEvalClear};
pub use hota::Hota;
pub use identity::IdentityMetrics;
pub use input::{read_mot_boxes, BoxRecord};
pub use paper::{PaperTable, ReprojectionStats};

use crate::track::output::PointRecord;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// One frame for motmetrics-style evaluation: ids and the distance of each (gt, prediction) pair,
/// row-major, `None` where the pair may not match.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceFrame {
    pub frame: i64,
    pub gt_ids: Vec<u64>,
    pub pred_ids: Vec<u64>,
    pub distances: Vec<Option<f64>>,
}

impl DistanceFrame {
    pub fn distance(&self, gt: usize, pred: usize) -> Option<f64> {
        self.distances[gt * self.pred_ids.len() + pred]
    }
}

/// One timestep for TrackEval-style evaluation: contiguous 0-based ids and similarities.
#[derive(Debug, Clone, PartialEq)]
pub struct SimilarityFrame {
    pub gt_ids: Vec<usize>,
    pub pred_ids: Vec<usize>,
    /// Row-major, gt × prediction.
    pub similarity: Vec<f64>,
}

impl SimilarityFrame {
    pub fn similarity(&self, gt: usize, pred: usize) -> f64 {
        self.similarity[gt * self.pred_ids.len() + pred]
    }
}

/// A whole sequence for TrackEval-style evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct SimilaritySequence {
    pub num_gt_ids: usize,
    pub num_pred_ids: usize,
    pub frames: Vec<SimilarityFrame>,
}

impl SimilaritySequence {
    pub fn num_gt_dets(&self) -> usize {
        self.frames.iter().map(|f| f.gt_ids.len()).sum()
    }
    pub fn num_pred_dets(&self) -> usize {
        self.frames.iter().map(|f| f.pred_ids.len()).sum()
    }
}

/// What is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EvalKind {
    /// 2D boxes, matched by IoU ≥ 0.5.
    Boxes,
    /// 3D points, matched by Euclidean distance ≤ threshold.
    Points,
}

/// Everything `aviary eval` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub kind: EvalKind,
    /// IoU threshold for boxes, metres for points.
    pub threshold: f64,
    pub fps: f64,
    /// CLEAR-MOT and identity metrics in py-motmetrics' convention (the headline numbers).
    pub motmetrics: MotMetrics,
    /// CLEAR-MOT in TrackEval's convention.
    pub trackeval_clear: TrackEvalClear,
    /// IDF1, IDP, IDR in TrackEval's convention.
    pub identity: IdentityMetrics,
    pub hota: Hota,
    pub paper: PaperTable,
    /// Points only: root mean square 3D error of the matched pairs, metres.
    pub rmse_m: Option<f64>,
}

/// Squared distance of two points.
fn dist2(a: &nalgebra::Point3<f64>, b: &nalgebra::Point3<f64>) -> f64 {
    (a - b).norm_squared()
}

/// Groups records by frame (sorted).
fn by_frame<T, K: Ord + Copy>(items: &[T], key: impl Fn(&T) -> K) -> BTreeMap<K, Vec<&T>> {
    let mut m: BTreeMap<K, Vec<&T>> = BTreeMap::new();
    for it in items {
        m.entry(key(it)).or_default().push(it);
    }
    m
}

/// Distance frames for 3D points (every frame present in either table); a pair may match iff
/// its squared distance is at most `threshold_m²` (as motmetrics' `norm2squared_matrix`).
pub fn point_distance_frames(gt: &[PointRecord], pred: &[PointRecord], threshold_m: f64) -> Vec<DistanceFrame> {
    let g = by_frame(gt, |r| r.frame);
    let p = by_frame(pred, |r| r.frame);
    let frames: BTreeSet<i64> = g.keys().chain(p.keys()).copied().collect();
    let empty = Vec::new();
    frames
        .into_iter()
        .map(|f| {
            let gs = g.get(&f).unwrap_or(&empty);
            let ps = p.get(&f).unwrap_or(&empty);
            let mut distances = Vec::with_capacity(gs.len() * ps.len());
            for a in gs {
                for b in ps {
                    let d2 = dist2(&a.position_m, &b.position_m);
                    distances.push((d2 <= threshold_m * threshold_m).then(|| d2.sqrt()));
                }
            }
            DistanceFrame {
                frame: f,
                gt_ids: gs.iter().map(|r| r.id).collect(),
                pred_ids: ps.iter().map(|r| r.id).collect(),
                distances,
            }
        })
        .collect()
}

/// Relabels ids to 0-based contiguous indices in increasing order.
fn relabel(ids: impl Iterator<Item = u64>) -> BTreeMap<u64, usize> {
    let set: BTreeSet<u64> = ids.collect();
    set.into_iter().enumerate().map(|(i, id)| (id, i)).collect()
}

/// Similarity sequence for 3D points over the frames present in either table, with
/// s = max(0, 1 − d / (2·threshold)).
pub fn point_similarity_sequence(gt: &[PointRecord], pred: &[PointRecord], threshold_m: f64) -> SimilaritySequence {
    let gmap = relabel(gt.iter().map(|r| r.id));
    let pmap = relabel(pred.iter().map(|r| r.id));
    let g = by_frame(gt, |r| r.frame);
    let p = by_frame(pred, |r| r.frame);
    let frames: BTreeSet<i64> = g.keys().chain(p.keys()).copied().collect();
    let empty = Vec::new();
    let frames = frames
        .into_iter()
        .map(|f| {
            let gs = g.get(&f).unwrap_or(&empty);
            let ps = p.get(&f).unwrap_or(&empty);
            let mut similarity = Vec::with_capacity(gs.len() * ps.len());
            for a in gs {
                for b in ps {
                    let d = dist2(&a.position_m, &b.position_m).sqrt();
                    similarity.push((1.0 - d / (2.0 * threshold_m)).max(0.0));
                }
            }
            SimilarityFrame {
                gt_ids: gs.iter().map(|r| gmap[&r.id]).collect(),
                pred_ids: ps.iter().map(|r| pmap[&r.id]).collect(),
                similarity,
            }
        })
        .collect();
    SimilaritySequence { num_gt_ids: gmap.len(), num_pred_ids: pmap.len(), frames }
}

/// IoU of two (x, y, w, h) boxes, as motmetrics' `boxiou` (0 when they do not intersect).
pub fn box_iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let (ax1, ay1) = (a[0] + a[2], a[1] + a[3]);
    let (bx1, by1) = (b[0] + b[2], b[1] + b[3]);
    let iw = (ax1.min(bx1) - a[0].max(b[0])).max(0.0);
    let ih = (ay1.min(by1) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    if inter == 0.0 {
        return 0.0;
    }
    let area_a = a[2].max(0.0) * a[3].max(0.0);
    let area_b = b[2].max(0.0) * b[3].max(0.0);
    inter / (area_a + area_b - inter)
}

/// Distance frames for boxes (frames present in either file): 1 − IoU, matchable iff ≤ 1 − `min_iou`.
pub fn box_distance_frames(gt: &[BoxRecord], pred: &[BoxRecord], min_iou: f64) -> Vec<DistanceFrame> {
    let g = by_frame(gt, |r| r.frame);
    let p = by_frame(pred, |r| r.frame);
    let frames: BTreeSet<i64> = g.keys().chain(p.keys()).copied().collect();
    let empty = Vec::new();
    frames
        .into_iter()
        .map(|f| {
            let gs = g.get(&f).unwrap_or(&empty);
            let ps = p.get(&f).unwrap_or(&empty);
            let mut distances = Vec::with_capacity(gs.len() * ps.len());
            for a in gs {
                for b in ps {
                    let d = 1.0 - box_iou(&a.bbox, &b.bbox);
                    distances.push((d <= 1.0 - min_iou).then_some(d));
                }
            }
            DistanceFrame {
                frame: f,
                gt_ids: gs.iter().map(|r| r.id).collect(),
                pred_ids: ps.iter().map(|r| r.id).collect(),
                distances,
            }
        })
        .collect()
}

/// Similarity sequence for boxes over timesteps 1..=last frame (MOTChallenge frames are 1-based;
/// TrackEval evaluates every frame of the sequence), similarity = IoU.
pub fn box_similarity_sequence(gt: &[BoxRecord], pred: &[BoxRecord]) -> SimilaritySequence {
    let gmap = relabel(gt.iter().map(|r| r.id));
    let pmap = relabel(pred.iter().map(|r| r.id));
    let g = by_frame(gt, |r| r.frame);
    let p = by_frame(pred, |r| r.frame);
    let last = g.keys().chain(p.keys()).copied().max().unwrap_or(0);
    let first = g.keys().chain(p.keys()).copied().min().unwrap_or(1).min(1);
    let empty = Vec::new();
    let frames = (first..=last)
        .map(|f| {
            let gs = g.get(&f).unwrap_or(&empty);
            let ps = p.get(&f).unwrap_or(&empty);
            let mut similarity = Vec::with_capacity(gs.len() * ps.len());
            for a in gs {
                for b in ps {
                    similarity.push(box_iou(&a.bbox, &b.bbox));
                }
            }
            SimilarityFrame {
                gt_ids: gs.iter().map(|r| gmap[&r.id]).collect(),
                pred_ids: ps.iter().map(|r| pmap[&r.id]).collect(),
                similarity,
            }
        })
        .collect();
    SimilaritySequence { num_gt_ids: gmap.len(), num_pred_ids: pmap.len(), frames }
}

/// Evaluates 3D trajectories against ground truth.
pub fn evaluate_points(gt: &[PointRecord], pred: &[PointRecord], threshold_m: f64, fps: f64) -> EvalReport {
    let frames = point_distance_frames(gt, pred, threshold_m);
    let mut acc = MotAccumulator::new();
    for f in &frames {
        acc.update(f);
    }
    let motmetrics = acc.metrics();
    let seq = point_similarity_sequence(gt, pred, threshold_m);
    let matched: Vec<f64> = acc.matched_distances().collect();
    let rmse_m =
        (!matched.is_empty()).then(|| (matched.iter().map(|d| d * d).sum::<f64>() / matched.len() as f64).sqrt());
    let reproj: Vec<f64> =
        pred.iter().filter(|r| r.n_views.is_none_or(|n| n >= 2)).filter_map(|r| r.reproj_px).collect();
    let paper = PaperTable::new(&acc, &frames, fps, Some(ReprojectionStats::from_values(&reproj)));
    EvalReport {
        kind: EvalKind::Points,
        threshold: threshold_m,
        fps,
        motmetrics,
        trackeval_clear: clear::trackeval_clear(&seq),
        identity: identity::trackeval_identity(&seq),
        hota: hota::hota(&seq),
        paper,
        rmse_m,
    }
}

/// Evaluates 2D boxes (MOTChallenge) with IoU ≥ 0.5.
pub fn evaluate_boxes(gt: &[BoxRecord], pred: &[BoxRecord], fps: f64) -> EvalReport {
    let frames = box_distance_frames(gt, pred, 0.5);
    let mut acc = MotAccumulator::new();
    for f in &frames {
        acc.update(f);
    }
    let seq = box_similarity_sequence(gt, pred);
    EvalReport {
        kind: EvalKind::Boxes,
        threshold: 0.5,
        fps,
        motmetrics: acc.metrics(),
        trackeval_clear: clear::trackeval_clear(&seq),
        identity: identity::trackeval_identity(&seq),
        hota: hota::hota(&seq),
        paper: PaperTable::new(&acc, &frames, fps, None),
        rmse_m: None,
    }
}
