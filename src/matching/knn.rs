//! Brute-force L2 k-NN matching of SIFT descriptors with Lowe's ratio test and optional
//! cross-check (mutual best match).

use crate::Result;
use opencv::core::{DMatch, Mat, MatTraitConst, Vector, NORM_L2};
use opencv::features2d::BFMatcher;
use opencv::prelude::*;

/// A putative match between keypoint `a` of the first view and `b` of the second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawMatch {
    pub a: usize,
    pub b: usize,
    /// Descriptor distance (L2).
    pub distance: f64,
    /// best / second-best distance (1.0 when there is no second neighbour).
    pub ratio: f64,
}

fn best_two(matcher: &BFMatcher, query: &Mat, train: &Mat) -> Result<Vec<Option<(usize, f64, f64)>>> {
    let mut knn = Vector::<Vector<DMatch>>::new();
    matcher.knn_train_match_def(query, train, &mut knn, 2)?;
    let mut out = vec![None; query.rows() as usize];
    for m in knn.iter() {
        if m.is_empty() {
            continue;
        }
        let first = m.get(0)?;
        let second = if m.len() > 1 { m.get(1)?.distance as f64 } else { f64::INFINITY };
        let q = first.query_idx as usize;
        if q < out.len() {
            out[q] = Some((first.train_idx as usize, first.distance as f64, second));
        }
    }
    Ok(out)
}

/// Matches descriptors of view A against view B.
pub fn match_descriptors(a: &Mat, b: &Mat, ratio: f64, cross_check: bool) -> Result<Vec<RawMatch>> {
    if a.rows() == 0 || b.rows() == 0 {
        return Ok(Vec::new());
    }
    let matcher = BFMatcher::new(NORM_L2, false)?;
    let forward = best_two(&matcher, a, b)?;
    let backward = if cross_check { Some(best_two(&matcher, b, a)?) } else { None };
    let mut out = Vec::new();
    for (ia, m) in forward.iter().enumerate() {
        let Some((ib, d1, d2)) = *m else { continue };
        let r = if d2.is_finite() && d2 > 0.0 { d1 / d2 } else { 1.0 };
        // With a single candidate there is no ratio to test; keep it only under cross-check.
        let passes_ratio = if d2.is_finite() { r < ratio } else { cross_check };
        if !passes_ratio {
            continue;
        }
        if let Some(back) = &backward {
            if back.get(ib).copied().flatten().map(|(j, _, _)| j) != Some(ia) {
                continue;
            }
        }
        out.push(RawMatch { a: ia, b: ib, distance: d1, ratio: r });
    }
    Ok(out)
}
