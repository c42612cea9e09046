//! Brute-force L2 k-NN matching of SIFT descriptors with Lowe's ratio test and optional
//! cross-check (mutual best match): the results of OpenCV's `BFMatcher` (`knnMatch`, k = 2, both
//! ways), from one distance matrix instead of two.

use crate::Result;
use opencv::core::{self, Mat, MatTraitConst, MatTraitConstManual, CV_32F};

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

/// The nearest and second-nearest entry of a sequence of distances: `(index, d1, d2)`, with
/// OpenCV's tie rule (an equal distance never displaces an earlier index); `d2` is infinite when
/// there is one entry only.
fn best_two(distances: impl Iterator<Item = f32>) -> Option<(usize, f64, f64)> {
    let (mut best, mut d1, mut d2) = (None, f32::INFINITY, f32::INFINITY);
    for (j, d) in distances.enumerate() {
        if d < d1 {
            d2 = d1;
            d1 = d;
            best = Some(j);
        } else if d < d2 {
            d2 = d;
        }
    }
    best.map(|j| (j, d1 as f64, d2 as f64))
}

/// Matches descriptors of view A against view B.
pub fn match_descriptors(a: &Mat, b: &Mat, ratio: f64, cross_check: bool) -> Result<Vec<RawMatch>> {
    if a.rows() == 0 || b.rows() == 0 {
        return Ok(Vec::new());
    }
    // One distance matrix serves both directions (the cross-check's backward matching is its
    // columns): the same L2 values OpenCV's brute-force matcher computes, half the work.
    let mut dist = Mat::default();
    // K = 0: the full matrix, no index output.
    core::batch_distance_def(a, b, &mut dist, CV_32F, &mut core::no_array())?;
    let (rows, cols) = (a.rows() as usize, b.rows() as usize);
    let d = dist.data_typed::<f32>()?;
    let forward: Vec<Option<(usize, f64, f64)>> =
        (0..rows).map(|i| best_two(d[i * cols..(i + 1) * cols].iter().copied())).collect();
    let backward: Option<Vec<Option<(usize, f64, f64)>>> =
        cross_check.then(|| (0..cols).map(|j| best_two((0..rows).map(|i| d[i * cols + j]))).collect());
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
