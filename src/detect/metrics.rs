//! Detection precision and recall at an IoU threshold against ground-truth boxes (the synthetic
//! aviary's `gt_2d_<camera>.csv`). Each frame is matched greedily, strongest detection first, to
//! the unmatched truth box it overlaps most (PASCAL VOC's rule). Truth boxes of birds that are
//! mostly hidden are "don't care": a detection on one is neither a true nor a false positive, and
//! missing one is no miss.

use super::Detection;
use crate::io::read_csv;
use crate::Result;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A ground-truth box, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthBox {
    pub bird_id: u32,
    pub xmin: f64,
    pub ymin: f64,
    pub xmax: f64,
    pub ymax: f64,
    /// Fraction of the bird not hidden by the scene or other birds, 0–1.
    pub visible_fraction: f64,
}

/// Reads `gt_2d_<camera>.csv` (`frame,bird_id,xmin,ymin,xmax,ymax,visible_fraction`).
pub fn load_truth_boxes(path: &Path) -> Result<BTreeMap<usize, Vec<TruthBox>>> {
    #[derive(Deserialize)]
    struct Row {
        frame: usize,
        bird_id: u32,
        xmin: f64,
        ymin: f64,
        xmax: f64,
        ymax: f64,
        visible_fraction: f64,
    }
    let rows: Vec<Row> = read_csv(path)?;
    let mut out: BTreeMap<usize, Vec<TruthBox>> = BTreeMap::new();
    for r in rows {
        out.entry(r.frame).or_default().push(TruthBox {
            bird_id: r.bird_id,
            xmin: r.xmin,
            ymin: r.ymin,
            xmax: r.xmax,
            ymax: r.ymax,
            visible_fraction: r.visible_fraction,
        });
    }
    Ok(out)
}

/// Intersection over union of two boxes `[xmin, ymin, xmax, ymax]`.
pub fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// True/false positives and misses, summed over frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct DetectionCounts {
    pub true_positives: usize,
    pub false_positives: usize,
    pub misses: usize,
}

impl DetectionCounts {
    pub fn precision(&self) -> f64 {
        let n = self.true_positives + self.false_positives;
        if n == 0 {
            1.0
        } else {
            self.true_positives as f64 / n as f64
        }
    }
    pub fn recall(&self) -> f64 {
        let n = self.true_positives + self.misses;
        if n == 0 {
            1.0
        } else {
            self.true_positives as f64 / n as f64
        }
    }
    pub fn add(&mut self, other: DetectionCounts) {
        self.true_positives += other.true_positives;
        self.false_positives += other.false_positives;
        self.misses += other.misses;
    }
}

/// Matches one frame's detections to its truth boxes. Truth boxes with `visible_fraction` under
/// `min_visible` are don't-care.
pub fn match_frame(
    detections: &[Detection],
    truth: &[TruthBox],
    iou_threshold: f64,
    min_visible: f64,
) -> DetectionCounts {
    match_frame_counting(detections, truth, iou_threshold, &|t: &TruthBox| t.visible_fraction >= min_visible)
}

/// As [`match_frame`], with the truth boxes that count chosen by `counted` (the others are
/// don't-care).
pub fn match_frame_counting(
    detections: &[Detection],
    truth: &[TruthBox],
    iou_threshold: f64,
    counted: &dyn Fn(&TruthBox) -> bool,
) -> DetectionCounts {
    let mut order: Vec<usize> = (0..detections.len()).collect();
    order.sort_by(|&a, &b| detections[b].confidence.total_cmp(&detections[a].confidence));
    let tb = |t: &TruthBox| [t.xmin, t.ymin, t.xmax, t.ymax];
    let mut taken = vec![false; truth.len()];
    let mut counts = DetectionCounts::default();
    for i in order {
        let d = &detections[i];
        let db = [d.xmin, d.ymin, d.xmax, d.ymax];
        let best = (0..truth.len())
            .filter(|&k| !taken[k])
            .map(|k| (k, iou(db, tb(&truth[k]))))
            .filter(|(_, v)| *v >= iou_threshold)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((k, _)) => {
                taken[k] = true;
                if counted(&truth[k]) {
                    counts.true_positives += 1;
                }
            }
            None => counts.false_positives += 1,
        }
    }
    counts.misses = truth.iter().zip(&taken).filter(|(t, taken)| !**taken && counted(t)).count();
    counts
}

/// The synthetic aviary's bird states per frame (`gt_3d.csv`: `frame,bird_id,x,y,z,state`):
/// (frame, bird_id) → "perched", "flying", "hopping"…
pub fn load_bird_states(path: &Path) -> Result<std::collections::HashMap<(usize, u32), String>> {
    #[derive(Deserialize)]
    struct Row {
        frame: usize,
        bird_id: u32,
        state: String,
    }
    let rows: Vec<Row> = read_csv(path)?;
    Ok(rows.into_iter().map(|r| ((r.frame, r.bird_id), r.state)).collect())
}
