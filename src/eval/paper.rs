//! The paper's tracking table (Moradi et al. 2025, Table 4): ID switches in total and per minute,
//! the share of ground-truth birds tracked continuously for over 10, 30 and 60 s, and
//! reprojection error statistics.
//!
//! "Tracked continuously" for a bird: its longest run in which it is matched (motmetrics'
//! matching) to one and the same predicted id. A match to another id ends the run; so does being
//! unmatched for longer than [`CONTINUITY_GAP_SECS`] (a short occlusion during which the
//! prediction strays beyond the match threshold does not break an identity). The run lasts from
//! its first to its last matched frame. The strict variant (`*_strict`) lets no unmatched frame
//! pass. ID switches are motmetrics' `SWITCH` events; minutes are the frames evaluated divided by
//! fps·60.

use super::clear::MotAccumulator;
use super::DistanceFrame;
use serde::{Deserialize, Serialize};

/// Longest unmatched stretch a continuous run may contain, seconds.
pub const CONTINUITY_GAP_SECS: f64 = 1.0;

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
    /// Longest run allowing unmatched stretches up to [`CONTINUITY_GAP_SECS`].
    pub longest_run_secs: f64,
    /// The predicted id of that run (`None` if never matched).
    pub track_id: Option<u64>,
    /// Longest run of consecutive matched frames.
    pub longest_strict_run_secs: f64,
}

/// Longest run in a bird's history (frame, matched id); `max_gap_frames` unmatched frames may
/// pass inside a run. Returns (frames from first to last match, id).
fn longest_run(history: &[(i64, Option<u64>)], max_gap_frames: i64) -> (i64, Option<u64>) {
    let mut best: (i64, Option<u64>) = (0, None);
    // The current run: its id, first and last matched frame.
    let mut run: Option<(u64, i64, i64)> = None;
    for &(frame, matched) in history {
        if let Some((id, first, last)) = run {
            let broken = frame - last - 1 > max_gap_frames || matched.is_some_and(|m| m != id);
            if broken {
                run = None;
            } else if matched == Some(id) {
                run = Some((id, first, frame));
            }
        }
        if run.is_none() {
            if let Some(m) = matched {
                run = Some((m, frame, frame));
            }
        }
        if let Some((id, first, last)) = run {
            if last - first + 1 > best.0 {
                best = (last - first + 1, Some(id));
            }
        }
    }
    best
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
    /// As `pct_tracked_over_60s` with no unmatched frame allowed in a run.
    pub pct_tracked_over_60s_strict: f64,
    pub continuity_gap_secs: f64,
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
        let max_gap = (CONTINUITY_GAP_SECS * fps).floor() as i64;
        for (bird_id, history) in acc.gt_histories() {
            // Unmatched frames are explicit in the history; only frames where the bird is absent
            // from the ground truth are skipped, and those count as gap as well.
            let (frames, track_id) = longest_run(&history, max_gap);
            let (strict, _) = longest_run(&history, 0);
            birds.push(BirdRun {
                bird_id,
                longest_run_secs: frames as f64 / fps,
                track_id,
                longest_strict_run_secs: strict as f64 / fps,
            });
        }
        let pct_of = |secs: f64, strict: bool| {
            if birds.is_empty() {
                0.0
            } else {
                let run = |b: &BirdRun| if strict { b.longest_strict_run_secs } else { b.longest_run_secs };
                100.0 * birds.iter().filter(|b| run(b) > secs).count() as f64 / birds.len() as f64
            }
        };
        let pct = |secs: f64| pct_of(secs, false);
        Self {
            id_switches: metrics.num_switches,
            minutes,
            id_switches_per_minute: if minutes > 0.0 { metrics.num_switches as f64 / minutes } else { 0.0 },
            gt_birds: birds.len(),
            pct_tracked_over_10s: pct(10.0),
            pct_tracked_over_30s: pct(30.0),
            pct_tracked_over_60s: pct(60.0),
            pct_tracked_over_60s_strict: pct_of(60.0, true),
            continuity_gap_secs: CONTINUITY_GAP_SECS,
            birds,
            reprojection,
        }
    }
}
