//! The paper's tracking table (Moradi et al. 2025, Table 4): ID switches in total and per minute,
//! the share of ground-truth birds tracked continuously for over 10, 30 and 60 s, and
//! reprojection error statistics.
//!
//! "Tracked continuously" for a bird: its longest run of consecutive frames (of its own ground
//! truth) in which it is matched (motmetrics' matching) to one and the same predicted id; a frame
//! where it is missed or matched to another id ends the run. ID switches are motmetrics'
//! `SWITCH` events; minutes are the frames evaluated divided by fps·60.

use super::clear::MotAccumulator;
use super::DistanceFrame;
use serde::{Deserialize, Serialize};

/// Mean ± std (population), min, max and the share under 25 px of reprojection errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ReprojectionStats {
    pub count: usize,
    pub mean_px: Option<f64>,
    pub std_px: Option<f64>,
    pub min_px: Option<f64>,
    pub max_px: Option<f64>,
    /// Percentage (0–100) of values below 25 px, the paper's threshold.
    pub pct_under_25px: Option<f64>,
}

impl ReprojectionStats {
    pub fn from_values(values: &[f64]) -> Self {
        let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Self::default();
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        Self {
            count: v.len(),
            mean_px: Some(mean),
            std_px: Some(var.sqrt()),
            min_px: v.iter().copied().reduce(f64::min),
            max_px: v.iter().copied().reduce(f64::max),
            pct_under_25px: Some(100.0 * v.iter().filter(|&&x| x < 25.0).count() as f64 / n),
        }
    }
}

/// One ground-truth bird's longest continuous run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BirdRun {
    pub bird_id: u64,
    pub longest_run_secs: f64,
    /// The predicted id of that run (`None` if never matched).
    pub track_id: Option<u64>,
}

/// The paper's table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperTable {
    pub id_switches: u64,
    pub minutes: f64,
    pub id_switches_per_minute: f64,
    pub gt_birds: usize,
    pub pct_tracked_over_10s: f64,
    pub pct_tracked_over_30s: f64,
    pub pct_tracked_over_60s: f64,
    pub birds: Vec<BirdRun>,
    /// Reprojection errors of the predictions' triangulated rows (points only).
    pub reprojection: Option<ReprojectionStats>,
}

impl PaperTable {
    pub fn new(
        acc: &MotAccumulator,
        frames: &[DistanceFrame],
        fps: f64,
        reprojection: Option<ReprojectionStats>,
    ) -> Self {
        let metrics = acc.metrics();
        let minutes = frames.len() as f64 / fps / 60.0;
        let mut birds = Vec::new();
        for (bird_id, history) in acc.gt_histories() {
            let (mut best, mut best_id) = (0usize, None);
            let (mut run, mut run_id, mut prev_frame): (usize, Option<u64>, Option<i64>) = (0, None, None);
            for (frame, matched) in history {
                let continues = matched.is_some() && matched == run_id && prev_frame == Some(frame - 1);
                run = if continues {
                    run + 1
                } else if matched.is_some() {
                    1
                } else {
                    0
                };
                run_id = matched;
                prev_frame = Some(frame);
                if run > best {
                    best = run;
                    best_id = run_id;
                }
            }
            birds.push(BirdRun { bird_id, longest_run_secs: best as f64 / fps, track_id: best_id });
        }
        let pct = |secs: f64| {
            if birds.is_empty() {
                0.0
            } else {
                100.0 * birds.iter().filter(|b| b.longest_run_secs > secs).count() as f64 / birds.len() as f64
            }
        };
        Self {
            id_switches: metrics.num_switches,
            minutes,
            id_switches_per_minute: if minutes > 0.0 { metrics.num_switches as f64 / minutes } else { 0.0 },
            gt_birds: birds.len(),
            pct_tracked_over_10s: pct(10.0),
            pct_tracked_over_30s: pct(30.0),
            pct_tracked_over_60s: pct(60.0),
            birds,
            reprojection,
        }
    }
}
