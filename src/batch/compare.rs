//! Checking a stitched result against ground truth at the chunk boundaries: which predicted
//! identity follows each ground-truth bird just before and just after each cut. A bird whose
//! identity a single run kept across a cut but the stitched result changed there is an identity
//! the stitching broke.

use crate::track::output::PointRecord;
use serde::Serialize;
use std::collections::BTreeMap;

/// One ground-truth bird at one cut.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BoundaryIdentity {
    pub cut_frame: i64,
    pub bird_id: u64,
    /// The predicted track matched to the bird at its last matched frame before the cut (within
    /// the window), and at its first matched frame from the cut on.
    pub before: Option<u64>,
    pub after: Option<u64>,
}

impl BoundaryIdentity {
    /// Whether one predicted identity followed the bird across the cut.
    pub fn kept(&self) -> bool {
        self.before.is_some() && self.before == self.after
    }
}

/// Matches ground truth to predictions in each frame of `[cut − window, cut + window)` around
/// each cut (one-to-one, minimum total distance, pairs within `threshold_m`), and reports each
/// bird's identity before and after the cut.
pub fn boundary_identities(
    gt: &[PointRecord],
    pred: &[PointRecord],
    cuts: &[i64],
    window_frames: i64,
    threshold_m: f64,
) -> Vec<BoundaryIdentity> {
    let group = |rows: &[PointRecord]| {
        let mut m: BTreeMap<i64, Vec<(u64, nalgebra::Point3<f64>)>> = BTreeMap::new();
        for r in rows {
            m.entry(r.frame).or_default().push((r.id, r.position_m));
        }
        m
    };
    let (g, p) = (group(gt), group(pred));
    let empty = Vec::new();
    let matched_in = |frame: i64| -> BTreeMap<u64, u64> {
        let gs = g.get(&frame).unwrap_or(&empty);
        let ps = p.get(&frame).unwrap_or(&empty);
        let scores: Vec<Vec<i64>> = gs
            .iter()
            .map(|(_, a)| {
                ps.iter()
                    .map(|(_, b)| {
                        let d = (a - b).norm();
                        if d <= threshold_m {
                            ((1.0 - d / threshold_m) * 1e6).round() as i64 + 1
                        } else {
                            0
                        }
                    })
                    .collect()
            })
            .collect();
        crate::matching::assign::max_assignment(&scores).into_iter().map(|(i, j)| (gs[i].0, ps[j].0)).collect()
    };
    let mut out = Vec::new();
    for &cut in cuts {
        let mut before: BTreeMap<u64, u64> = BTreeMap::new();
        let mut after: BTreeMap<u64, u64> = BTreeMap::new();
        for f in cut - window_frames..cut {
            before.extend(matched_in(f));
        }
        for f in (cut..cut + window_frames).rev() {
            after.extend(matched_in(f));
        }
        let birds: std::collections::BTreeSet<u64> =
            g.range(cut - window_frames..cut + window_frames).flat_map(|(_, v)| v.iter().map(|(id, _)| *id)).collect();
        for bird_id in birds {
            out.push(BoundaryIdentity {
                cut_frame: cut,
                bird_id,
                before: before.get(&bird_id).copied(),
                after: after.get(&bird_id).copied(),
            });
        }
    }
    out
}

/// The (cut, bird) pairs the `reference` kept across a cut and `candidate` did not.
pub fn broken_identities(reference: &[BoundaryIdentity], candidate: &[BoundaryIdentity]) -> Vec<BoundaryIdentity> {
    reference
        .iter()
        .filter(|r| r.kept())
        .filter_map(|r| {
            let c = candidate.iter().find(|c| c.cut_frame == r.cut_frame && c.bird_id == r.bird_id);
            match c {
                Some(c) if c.kept() => None,
                Some(c) => Some(c.clone()),
                None => Some(BoundaryIdentity { before: None, after: None, ..r.clone() }),
            }
        })
        .collect()
}

/// Ground-truth birds tracked for at least 20 % of their frames (motmetrics' mostly and
/// partially tracked).
pub fn tracked_birds(eval: &crate::eval::EvalReport) -> u64 {
    eval.motmetrics.mostly_tracked + eval.motmetrics.partially_tracked
}
