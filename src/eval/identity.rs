//! Identity metrics (Ristani et al. 2016): IDTP, IDFP, IDFN from one global assignment of ground
//! truth ids to predicted ids, then IDP, IDR and IDF1. Both reference tools solve the same
//! problem; they differ only in how an empty input divides (motmetrics: NaN, TrackEval: 0).

use super::SimilaritySequence;
use crate::track::assignment::{min_cost_assignment, CostMatrix};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Frame counts the global assignment needs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IdCounts {
    /// Frames in which each gt id appears.
    pub gt_frames: BTreeMap<u64, u64>,
    /// Frames in which each predicted id appears.
    pub pred_frames: BTreeMap<u64, u64>,
    /// Frames in which a (gt, predicted) pair could match (distance within the threshold).
    pub pair_frames: BTreeMap<(u64, u64), u64>,
}

/// IDTP, IDFP, IDFN and the ratios.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentityMetrics {
    pub idtp: u64,
    pub idfp: u64,
    pub idfn: u64,
    pub idp: f64,
    pub idr: f64,
    pub idf1: f64,
}

/// The raw counts from the optimal bipartite assignment; the ratios are left to the caller's
/// convention (`idp`, `idr`, `idf1` are filled TrackEval's way).
pub fn id_measures(c: &IdCounts) -> IdentityMetrics {
    let gts: Vec<(u64, u64)> = c.gt_frames.iter().map(|(k, v)| (*k, *v)).collect();
    let preds: Vec<(u64, u64)> = c.pred_frames.iter().map(|(k, v)| (*k, *v)).collect();
    let (no, nh) = (gts.len(), preds.len());
    let n = no + nh;
    // Rows: gt ids then one "unmatched" row per prediction; columns: predictions then one
    // "unmatched" column per gt id. fp and fn of each cell, as motmetrics builds them.
    let cell = |r: usize, col: usize| -> Option<(u64, u64)> {
        match (r < no, col < nh) {
            (true, true) => {
                let tp = c.pair_frames.get(&(gts[r].0, preds[col].0)).copied().unwrap_or(0);
                Some((preds[col].1 - tp, gts[r].1 - tp))
            }
            (true, false) => (col - nh == r).then_some((0, gts[r].1)),
            (false, true) => (r - no == col).then_some((preds[col].1, 0)),
            (false, false) => Some((0, 0)),
        }
    };
    let costs = CostMatrix::from_fn(n, n, |r, col| cell(r, col).map(|(fp, fn_)| (fp + fn_) as f64));
    let (mut idfp, mut idfn) = (0u64, 0u64);
    for p in min_cost_assignment(&costs) {
        if let Some((fp, fn_)) = cell(p.row, p.col) {
            idfp += fp;
            idfn += fn_;
        }
    }
    let total_gt: u64 = gts.iter().map(|g| g.1).sum();
    let idtp = total_gt - idfn;
    let (tp, fp, fn_) = (idtp as f64, idfp as f64, idfn as f64);
    IdentityMetrics {
        idtp,
        idfp,
        idfn,
        idr: tp / (tp + fn_).max(1.0),
        idp: tp / (tp + fp).max(1.0),
        idf1: tp / (tp + 0.5 * fp + 0.5 * fn_).max(1.0),
    }
}

/// TrackEval's `Identity` metric (THRESHOLD 0.5 on similarity).
pub fn trackeval_identity(seq: &SimilaritySequence) -> IdentityMetrics {
    let mut c = IdCounts::default();
    for f in &seq.frames {
        for (i, &g) in f.gt_ids.iter().enumerate() {
            *c.gt_frames.entry(g as u64).or_default() += 1;
            for (j, &t) in f.pred_ids.iter().enumerate() {
                if f.similarity(i, j) >= 0.5 {
                    *c.pair_frames.entry((g as u64, t as u64)).or_default() += 1;
                }
            }
        }
        for &t in &f.pred_ids {
            *c.pred_frames.entry(t as u64).or_default() += 1;
        }
    }
    id_measures(&c)
}
