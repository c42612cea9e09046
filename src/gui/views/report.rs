//! The report of a run, from its `summary.json`, `frame_stats.csv` and trajectories: matching
//! and rejection per camera pair (the paper's tables, with a bar chart of the rejection
//! fractions), the share of matches each rule rejected frame by frame (a plot), keypoints per
//! camera, tracking statistics, the metrics against ground truth when the project has it (MOTA,
//! IDF1, HOTA) for the engine's trajectories and for the trajectories after the review's
//! corrections, and a histogram of the trajectories' reprojection errors.

use crate::gui::runs::CorrectedEvaluation;
use crate::pipeline::FrameStatsRow;
use crate::track::corrections::Correction;
use crate::track::output::TrajectoryRow;
use egui::{Color32, RichText};
use serde_json::Value;

/// The number at a `/`-separated path of the summary.
pub fn number(summary: &Value, path: &str) -> Option<f64> {
    path.split('/').try_fold(summary, |v, key| v.get(key))?.as_f64()
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "-".into())
}

fn percent(v: Option<f64>) -> String {
    v.map(|x| format!("{:.1} %", 100.0 * x)).unwrap_or_else(|| "-".into())
}

/// Histogram bins of the reprojection errors: `(bin start px, count)` with `width_px` bins.
pub fn reprojection_histogram(rows: &[TrajectoryRow], width_px: f64) -> Vec<(f64, usize)> {
    let values: Vec<f64> = rows.iter().filter_map(|r| r.reproj_px).filter(|v| v.is_finite() && *v >= 0.0).collect();
    let Some(max) = values.iter().copied().reduce(f64::max) else { return Vec::new() };
    let n = ((max / width_px).floor() as usize + 1).min(200);
    let mut bins = vec![0usize; n];
    for v in values {
        bins[((v / width_px).floor() as usize).min(n - 1)] += 1;
    }
    bins.into_iter().enumerate().map(|(i, c)| (i as f64 * width_px, c)).collect()
}

/// Width of a reprojection histogram bin, pixels.
pub const HISTOGRAM_BIN_PX: f64 = 0.25;

/// What the report shows.
pub struct ReportInput<'a> {
    pub summary: &'a Value,
    pub rows: &'a [TrajectoryRow],
    pub frame_stats: &'a [FrameStatsRow],
    /// The review's corrections of this run.
    pub corrections: &'a [Correction],
    /// The metrics of the corrected trajectories, when evaluated for `corrections`.
    pub corrected: Option<&'a CorrectedEvaluation>,
    /// Whether the project has ground truth (the corrected metrics are computed then).
    pub has_ground_truth: bool,
    /// The scrubber's frame (a cursor in the per-frame plot).
    pub frame: i64,
}

/// One series of the per-frame rejection plot: its name and the count it plots.
type Series = (&'static str, fn(&FrameStatsRow) -> usize, Color32);

/// The per-frame plot's series: the share of each frame's matches with this fate.
pub const FRAME_SERIES: [Series; 5] = [
    ("all rules", |r| r.rejected_by_rules(), Color32::from_rgb(240, 240, 240)),
    ("landmark rule", |r| r.rejected_landmark, Color32::from_rgb(255, 200, 60)),
    ("epipolar rule", |r| r.rejected_epipolar, Color32::from_rgb(80, 170, 255)),
    ("both rules", |r| r.rejected_both, Color32::from_rgb(255, 100, 200)),
    ("cluster", |r| r.rejected_cluster, Color32::from_rgb(150, 150, 150)),
];

/// A series of the per-frame plot: `(frame, % of that frame's matches)`, frames without
/// matches left out.
pub fn frame_percentages(rows: &[FrameStatsRow], count: fn(&FrameStatsRow) -> usize) -> Vec<[f64; 2]> {
    rows.iter().filter_map(|r| Some([r.frame as f64, 100.0 * r.fraction(count(r))?])).collect()
}

/// Median, 95th percentile and maximum of the finite reprojection errors, pixels.
pub fn reprojection_quantiles(rows: &[TrajectoryRow]) -> Option<[f64; 3]> {
    let mut v: Vec<f64> = rows.iter().filter_map(|r| r.reproj_px).filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Some([at(0.5), at(0.95), v[v.len() - 1]])
}

/// The metrics against ground truth, as `(label, path under evaluation/, digits)`.
pub const EVAL_ROWS: [(&str, &str, usize); 5] = [
    ("MOTA", "motmetrics/mota", 3),
    ("IDF1", "identity/idf1", 3),
    ("HOTA", "hota/HOTA", 3),
    ("ID switches", "motmetrics/num_switches", 0),
    ("3D RMSE (m)", "rmse_m", 3),
];

/// Draws the report; returns a frame clicked in the per-frame plot.
pub fn report_ui(ui: &mut egui::Ui, input: &ReportInput<'_>) -> Option<i64> {
    let mut clicked = None;
    egui::ScrollArea::both().id_salt("report").auto_shrink([false, false]).show(ui, |ui| {
        // Columns keep their width; the area scrolls sideways instead of squeezing them.
        ui.style_mut().wrap_mode = Some(egui::TextWrapMode::Extend);
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| tracking_ui(ui, input.summary));
            ui.separator();
            if let Some(bands) = input.summary.pointer("/tracking/bands") {
                ui.vertical(|ui| bands_ui(ui, bands));
                ui.separator();
            }
            ui.vertical(|ui| ground_truth_ui(ui, input));
            ui.separator();
            ui.vertical(|ui| reprojection_ui(ui, input.rows));
            ui.separator();
            ui.vertical(|ui| pairs_ui(ui, input.summary));
        });
        ui.separator();
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| clicked = per_frame_ui(ui, input));
            ui.separator();
            ui.vertical(|ui| keypoints_ui(ui, input.summary));
        });
    });
    clicked
}

fn pairs_ui(ui: &mut egui::Ui, summary: &Value) {
    use egui_plot::{Bar, BarChart, Legend, Plot};
    ui.strong("Matching and rejection per camera pair");
    let pairs: Vec<(String, Value)> = summary
        .pointer("/matching/pairs")
        .and_then(Value::as_object)
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default();
    if pairs.is_empty() {
        ui.label(RichText::new("no per-pair statistics in this run (a stitched batch keeps them per chunk)").weak());
        return;
    }
    let all = summary.pointer("/matching/all_pairs").cloned().unwrap_or(Value::Null);
    let boxes = summary.pointer("/matching/boxes").and_then(Value::as_u64);
    let described = summary.pointer("/matching/described_boxes").and_then(Value::as_u64);
    let unpairable = summary.pointer("/matching/unpairable_boxes").and_then(Value::as_u64).unwrap_or(0);
    if let (Some(boxes), Some(described)) = (boxes, described) {
        if described < boxes && (described > 0 || unpairable > 0) {
            let note = crate::matching::stats::sift_boxes_note(boxes as usize, described as usize, unpairable as usize);
            ui.label(RichText::new(note).weak()).on_hover_text(
                "SIFT was not run on every box. A box claimed by a track updates only its track (the centre \
                 fill-in still pairs it across views); an unpairable box has no box in another view within \
                 the box-centre Sampson distance of its epipolar line, so nothing could pair with it. Turn on \
                 'SIFT on claimed boxes too' (Parameters, Tracking) or 'SIFT on unpairable boxes too' \
                 (Parameters, Matching) and run again to match every box.",
            );
        }
    }
    if number(&all, "counts/initial") == Some(0.0) && described.is_some_and(|d| d > 0) {
        ui.label(RichText::new("SIFT described boxes but matched none across views in this run").weak());
        return;
    }
    if number(&all, "counts/initial") == Some(0.0) && unpairable > 0 {
        ui.label(
            RichText::new("no SIFT matches in this run: no box was left that a box of another view could pair with")
                .weak(),
        );
        return;
    }
    if number(&all, "counts/initial") == Some(0.0) {
        ui.label(
            RichText::new(
                "no SIFT matches in this run (box centres only): uncheck 'Box centres only' in the Run panel \
                 to measure matching and rejection",
            )
            .weak(),
        );
        return;
    }
    egui::Grid::new("pairs-table").striped(true).num_columns(8).show(ui, |ui| {
        let headers = [
            ("pair", "the two cameras"),
            ("matches", "putative SIFT matches after the ratio test"),
            ("kept", "share of the matches kept"),
            ("landmark", "share rejected by the landmark (Voronoi cell) rule"),
            ("epipolar", "share rejected by the epipolar rule"),
            ("cluster", "share that passed the rules but voted for a box pair the clustering dropped"),
            ("precision", "kept matches linking the same true bird (ground truth only)"),
            ("recall", "correct matches that were kept (ground truth only)"),
        ];
        for (h, tip) in headers {
            ui.strong(h).on_hover_text(tip);
        }
        ui.end_row();
        for (name, p) in pairs.iter().map(|(k, v)| (k.as_str(), v)).chain([("all pairs", &all)]) {
            ui.label(name);
            ui.label(fmt(number(p, "counts/initial"), 0));
            ui.label(percent(number(p, "kept_fraction")));
            ui.label(percent(number(p, "rejected_landmark_fraction")));
            ui.label(percent(number(p, "rejected_epipolar_fraction")));
            ui.label(percent(number(p, "rejected_cluster_fraction")));
            ui.label(fmt(number(p, "precision"), 3));
            ui.label(fmt(number(p, "recall"), 3));
            ui.end_row();
        }
    });
    let series = [
        ("landmark rule", "rejected_landmark_fraction"),
        ("epipolar rule", "rejected_epipolar_fraction"),
        ("cluster", "rejected_cluster_fraction"),
    ];
    let charts: Vec<BarChart> = series
        .iter()
        .enumerate()
        .map(|(k, (name, key))| {
            let bars = pairs
                .iter()
                .enumerate()
                .map(|(i, (_, p))| {
                    Bar::new(i as f64 + (k as f64 - 1.0) * 0.25, 100.0 * number(p, key).unwrap_or(0.0)).width(0.22)
                })
                .collect();
            BarChart::new(*name, bars)
        })
        .collect();
    Plot::new("rejections")
        .height(140.0)
        .width(360.0)
        .legend(Legend::default())
        .y_axis_label("rejected (% of matches)")
        .allow_scroll(false)
        .show(ui, |plot| {
            for c in charts {
                plot.bar_chart(c);
            }
        });
}

fn tracking_ui(ui: &mut egui::Ui, summary: &Value) {
    ui.strong("Tracking");
    egui::Grid::new("tracking-table").striped(true).num_columns(2).show(ui, |ui| {
        let rows_t = [
            ("tracks", "tracking/tracks", 0),
            ("gap links", "tracking/gap_links", 0),
            ("dropped short tracks", "tracking/dropped_short_tracks", 0),
            ("coasted points", "tracking/coasted_points", 0),
            ("bridged points", "tracking/bridged_points", 0),
            ("mean track (s)", "tracking/mean_track_secs", 2),
            ("longest track (s)", "tracking/longest_track_secs", 2),
            ("triangulated birds", "matching/birds/observations", 0),
        ];
        for (label, path, digits) in rows_t {
            ui.label(label);
            ui.label(fmt(number(summary, path), digits));
            ui.end_row();
        }
    });
}

/// What naming by leg bands did (`tracking.bands` of `summary.json`).
fn bands_ui(ui: &mut egui::Ui, bands: &Value) {
    let count = |key: &str| bands.get(key).and_then(Value::as_u64).unwrap_or(0);
    ui.strong("Leg bands").on_hover_text(
        "tracks named after the roster's birds (birds.csv) from the band readings of their boxes; \
         Parameters › Tracking › bands",
    );
    egui::Grid::new("bands-table").striped(true).num_columns(2).show(ui, |ui| {
        let rows = [
            (
                "birds named",
                format!("{} of {}", count("birds_named"), count("roster_birds")),
                "roster birds with rows under their id",
            ),
            (
                "rows under a bird's id",
                percent(Some(count("named_points") as f64 / count("points").max(1) as f64)),
                "share of the trajectory rows written under a roster bird's id",
            ),
            ("pieces", count("pieces").to_string(), "the tracks cut where they meet another track"),
            ("named by readings", count("named_by_readings").to_string(), "pieces whose own band readings named them"),
            (
                "named after a neighbour",
                count("named_by_neighbour").to_string(),
                "pieces that took the name of the piece before or after them",
            ),
            (
                "filling a gap",
                count("named_by_fill").to_string(),
                "pieces that carried a bird across a gap in its own track",
            ),
            ("unnamed", count("unnamed").to_string(), "pieces written under ids above the roster's"),
        ];
        for (label, value, tip) in rows {
            ui.label(label).on_hover_text(tip);
            ui.label(value);
            ui.end_row();
        }
    });
    for group in bands.get("indistinguishable").and_then(Value::as_array).into_iter().flatten() {
        let ids: Vec<String> = group.as_array().into_iter().flatten().map(|i| i.to_string()).collect();
        ui.colored_label(
            super::runs::WARNING,
            format!("birds {} show the same readable colours: not told apart", ids.join(", ")),
        );
    }
}

fn ground_truth_ui(ui: &mut egui::Ui, input: &ReportInput<'_>) {
    let Some(raw) = input.summary.get("evaluation") else {
        ui.label(RichText::new("no ground truth in this project (gt_3d.csv): no MOTA / IDF1 / HOTA").weak());
        return;
    };
    ui.strong("Against ground truth");
    let corrected = input.corrected.and_then(|c| c.report.as_ref().ok());
    let show_corrected = !input.corrections.is_empty() && input.has_ground_truth;
    egui::Grid::new("eval-table").striped(true).num_columns(3).show(ui, |ui| {
        ui.label("");
        ui.strong("engine").on_hover_text("the trajectories as the run wrote them");
        if show_corrected {
            ui.strong("corrected")
                .on_hover_text(format!("after the {} correction(s) of the ID-switch review", input.corrections.len()));
        }
        ui.end_row();
        for (label, path, digits) in EVAL_ROWS {
            ui.label(label);
            ui.label(fmt(number(raw, path), digits));
            if show_corrected {
                match corrected {
                    Some(c) => ui.label(fmt(number(c, path), digits)),
                    None => ui.label(RichText::new("...").weak()),
                };
            }
            ui.end_row();
        }
    });
    if let Some(Err(e)) = input.corrected.map(|c| &c.report) {
        ui.colored_label(Color32::LIGHT_RED, format!("the corrected trajectories could not be scored: {e}"));
    }
    if input.corrections.is_empty() {
        ui.label(RichText::new("Corrections made in the ID-switch review (left panel) are scored here too.").weak());
    } else if !input.has_ground_truth {
        ui.label(RichText::new("the project's gt_3d.csv is gone: corrections cannot be scored").weak());
    }
}

fn reprojection_ui(ui: &mut egui::Ui, rows: &[TrajectoryRow]) {
    use egui_plot::{Bar, BarChart, Plot};
    ui.strong("Reprojection error of the trajectories");
    let bins = reprojection_histogram(rows, HISTOGRAM_BIN_PX);
    if bins.is_empty() {
        ui.label(RichText::new("no reprojection errors recorded").weak());
        return;
    }
    if let Some([median, p95, max]) = reprojection_quantiles(rows) {
        ui.label(format!("median {median:.2} px, 95 % below {p95:.2} px, max {max:.2} px"));
    }
    let bars = bins
        .iter()
        .map(|(x, c)| Bar::new(x + HISTOGRAM_BIN_PX / 2.0, *c as f64).width(HISTOGRAM_BIN_PX * 0.9))
        .collect();
    Plot::new("reprojection")
        .height(160.0)
        .width(320.0)
        .x_axis_label("px")
        .y_axis_label("points")
        .allow_scroll(false)
        .show(ui, |plot| plot.bar_chart(BarChart::new("points", bars)));
}

fn per_frame_ui(ui: &mut egui::Ui, input: &ReportInput<'_>) -> Option<i64> {
    use egui_plot::{Legend, Line, Plot, VLine};
    ui.strong("Rejected matches per frame");
    if input.frame_stats.is_empty() {
        ui.label(RichText::new("this run has no per-frame statistics (frame_stats.csv)").weak());
        return None;
    }
    if input.frame_stats.iter().all(|r| r.matches == 0) {
        ui.label(
            RichText::new("no SIFT matches in this run (box centres only, or no boxes): nothing rejected to plot")
                .weak(),
        );
        return None;
    }
    let response = Plot::new("rejections-per-frame")
        .height(160.0)
        .width(560.0)
        .legend(Legend::default())
        .x_axis_label("frame")
        .y_axis_label("rejected (% of the frame's matches)")
        .allow_scroll(false)
        .show(ui, |plot| {
            for (name, count, color) in FRAME_SERIES {
                plot.line(Line::new(name, frame_percentages(input.frame_stats, count)).color(color));
            }
            plot.vline(VLine::new("frame", input.frame as f64).color(Color32::WHITE));
            plot.pointer_coordinate()
        });
    let clicked = response.response.clicked();
    response.response.on_hover_text("click to go to that frame");
    clicked.then(|| response.inner.map(|p| p.x.round() as i64)).flatten()
}

fn keypoints_ui(ui: &mut egui::Ui, summary: &Value) {
    ui.strong("Keypoints per frame, by camera");
    let cameras: Vec<(String, Value)> = summary
        .pointer("/matching/keypoints")
        .and_then(Value::as_object)
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default();
    if cameras.iter().all(|(_, v)| number(v, "max").unwrap_or(0.0) == 0.0) {
        ui.label(RichText::new("no keypoints (box centres only: SIFT did not run)").weak());
        return;
    }
    egui::Grid::new("keypoints-table").striped(true).num_columns(6).show(ui, |ui| {
        for h in ["camera", "frames", "mean", "std", "min", "max"] {
            ui.strong(h);
        }
        ui.end_row();
        for (name, k) in &cameras {
            ui.label(name);
            ui.label(fmt(number(k, "count"), 0));
            ui.label(fmt(number(k, "mean"), 1));
            ui.label(fmt(number(k, "std"), 1));
            ui.label(fmt(number(k, "min"), 0));
            ui.label(fmt(number(k, "max"), 0));
            ui.end_row();
        }
    });
}
