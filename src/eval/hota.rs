//! HOTA (Luiten et al., IJCV 2021) exactly as TrackEval computes it: a global alignment score per
//! (gt, prediction) id pair, per-frame matching that maximises alignment × similarity, then for
//! each α = 0.05, 0.10, …, 0.95 detection (DetA), association (AssA) and localisation (LocA)
//! accuracy; the reported numbers are means over the 19 α values.

use super::SimilaritySequence;
use crate::track::assignment::{min_cost_assignment, CostMatrix};
use serde::{Deserialize, Serialize};

/// The α thresholds: 0.05 to 0.95 in steps of 0.05 (as `np.arange(0.05, 0.99, 0.05)`).
pub fn alphas() -> Vec<f64> {
    (0..19).map(|i| 0.05 + 0.05 * i as f64).collect()
}

/// HOTA and its parts: per-α arrays and their means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct Hota {
    pub HOTA: f64,
    pub DetA: f64,
    pub AssA: f64,
    pub DetRe: f64,
    pub DetPr: f64,
    pub AssRe: f64,
    pub AssPr: f64,
    pub LocA: f64,
    pub OWTA: f64,
    /// Per α (19 values), in the order of [`alphas`].
    pub per_alpha: HotaPerAlpha,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct HotaPerAlpha {
    pub HOTA: Vec<f64>,
    pub DetA: Vec<f64>,
    pub AssA: Vec<f64>,
    pub DetRe: Vec<f64>,
    pub DetPr: Vec<f64>,
    pub AssRe: Vec<f64>,
    pub AssPr: Vec<f64>,
    pub LocA: Vec<f64>,
    pub OWTA: Vec<f64>,
    pub HOTA_TP: Vec<f64>,
    pub HOTA_FN: Vec<f64>,
    pub HOTA_FP: Vec<f64>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// TrackEval's `HOTA.eval_sequence`.
pub fn hota(seq: &SimilaritySequence) -> Hota {
    let alphas = alphas();
    let na = alphas.len();
    let (ng, np) = (seq.num_gt_ids, seq.num_pred_ids);
    let mut tp = vec![0.0; na];
    let mut fn_ = vec![0.0; na];
    let mut fp = vec![0.0; na];
    let mut loca = vec![0.0; na];
    let mut ass_a = vec![0.0; na];
    let mut ass_re = vec![0.0; na];
    let mut ass_pr = vec![0.0; na];
    let gt_dets = seq.num_gt_dets() as f64;
    let pred_dets = seq.num_pred_dets() as f64;
    if pred_dets == 0.0 || gt_dets == 0.0 {
        if pred_dets == 0.0 {
            fn_ = vec![gt_dets; na];
        } else {
            fp = vec![pred_dets; na];
        }
        loca = vec![1.0; na];
    } else {
        let mut potential = vec![0.0; ng * np];
        let mut gt_count = vec![0.0; ng];
        let mut pred_count = vec![0.0; np];
        for f in &seq.frames {
            let (nr, nc) = (f.gt_ids.len(), f.pred_ids.len());
            let row_sum: Vec<f64> = (0..nr).map(|i| (0..nc).map(|j| f.similarity(i, j)).sum()).collect();
            let col_sum: Vec<f64> = (0..nc).map(|j| (0..nr).map(|i| f.similarity(i, j)).sum()).collect();
            for i in 0..nr {
                for j in 0..nc {
                    let s = f.similarity(i, j);
                    let denom = col_sum[j] + row_sum[i] - s;
                    if denom > f64::EPSILON {
                        potential[f.gt_ids[i] * np + f.pred_ids[j]] += s / denom;
                    }
                }
            }
            for &g in &f.gt_ids {
                gt_count[g] += 1.0;
            }
            for &t in &f.pred_ids {
                pred_count[t] += 1.0;
            }
        }
        let global: Vec<f64> =
            (0..ng * np).map(|k| potential[k] / (gt_count[k / np] + pred_count[k % np] - potential[k])).collect();
        let mut matches = vec![vec![0.0; ng * np]; na];
        for f in &seq.frames {
            let (nr, nc) = (f.gt_ids.len(), f.pred_ids.len());
            if nr == 0 {
                fp.iter_mut().for_each(|v| *v += nc as f64);
                continue;
            }
            if nc == 0 {
                fn_.iter_mut().for_each(|v| *v += nr as f64);
                continue;
            }
            let costs = CostMatrix::from_fn(nr, nc, |i, j| {
                Some(-(global[f.gt_ids[i] * np + f.pred_ids[j]] * f.similarity(i, j)))
            });
            let pairs = min_cost_assignment(&costs);
            for (a, &alpha) in alphas.iter().enumerate() {
                let ok: Vec<(usize, usize)> = pairs
                    .iter()
                    .filter(|p| f.similarity(p.row, p.col) >= alpha - f64::EPSILON)
                    .map(|p| (p.row, p.col))
                    .collect();
                let n = ok.len() as f64;
                tp[a] += n;
                fn_[a] += nr as f64 - n;
                fp[a] += nc as f64 - n;
                for &(i, j) in &ok {
                    loca[a] += f.similarity(i, j);
                    matches[a][f.gt_ids[i] * np + f.pred_ids[j]] += 1.0;
                }
            }
        }
        for a in 0..na {
            let (mut sa, mut sr, mut sp) = (0.0, 0.0, 0.0);
            for k in 0..ng * np {
                let m = matches[a][k];
                if m == 0.0 {
                    continue;
                }
                let (g, t) = (gt_count[k / np], pred_count[k % np]);
                sa += m * (m / (g + t - m).max(1.0));
                sr += m * (m / g.max(1.0));
                sp += m * (m / t.max(1.0));
            }
            ass_a[a] = sa / tp[a].max(1.0);
            ass_re[a] = sr / tp[a].max(1.0);
            ass_pr[a] = sp / tp[a].max(1.0);
        }
        for a in 0..na {
            loca[a] = loca[a].max(1e-10) / tp[a].max(1e-10);
        }
    }
    let det_re: Vec<f64> = (0..na).map(|a| tp[a] / (tp[a] + fn_[a]).max(1.0)).collect();
    let det_pr: Vec<f64> = (0..na).map(|a| tp[a] / (tp[a] + fp[a]).max(1.0)).collect();
    let det_a: Vec<f64> = (0..na).map(|a| tp[a] / (tp[a] + fn_[a] + fp[a]).max(1.0)).collect();
    let hota: Vec<f64> = (0..na).map(|a| (det_a[a] * ass_a[a]).sqrt()).collect();
    let owta: Vec<f64> = (0..na).map(|a| (det_re[a] * ass_a[a]).sqrt()).collect();
    Hota {
        HOTA: mean(&hota),
        DetA: mean(&det_a),
        AssA: mean(&ass_a),
        DetRe: mean(&det_re),
        DetPr: mean(&det_pr),
        AssRe: mean(&ass_re),
        AssPr: mean(&ass_pr),
        LocA: mean(&loca),
        OWTA: mean(&owta),
        per_alpha: HotaPerAlpha {
            HOTA: hota,
            DetA: det_a,
            AssA: ass_a,
            DetRe: det_re,
            DetPr: det_pr,
            AssRe: ass_re,
            AssPr: ass_pr,
            LocA: loca,
            OWTA: owta,
            HOTA_TP: tp,
            HOTA_FN: fn_,
            HOTA_FP: fp,
        },
    }
}
