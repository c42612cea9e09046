//! The report of a run, from its `summary.json` and trajectories: matching and rejection per
//! camera pair (the paper's tables, with a bar chart of the rejection fractions), tracking
//! statistics, the metrics against ground truth when the project has it (MOTA, IDF1, HOTA), and
//! a histogram of the trajectories' reprojection errors.

use crate::track::output::TrajectoryRow;
use egui::RichText;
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

pub fn report_ui(ui: &mut egui::Ui, summary: &Value, rows: &[TrajectoryRow]) {
    use egui_plot::{Bar, BarChart, Legend, Plot};
    egui::ScrollArea::vertical().id_salt("report").auto_shrink([false, false]).show(ui, |ui| {
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                ui.strong("Matching and rejection per camera pair");
                let pairs: Vec<(String, Value)> = summary
                    .pointer("/matching/pairs")
                    .and_then(Value::as_object)
                    .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
                    .unwrap_or_default();
                let all = summary.pointer("/matching/all_pairs").cloned().unwrap_or(Value::Null);
                egui::Grid::new("pairs-table").striped(true).num_columns(8).show(ui, |ui| {
                    for h in ["pair", "matches", "kept", "landmark", "epipolar", "cluster", "precision", "recall"] {
                        ui.strong(h);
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
                if !pairs.is_empty() {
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
                                    Bar::new(i as f64 + (k as f64 - 1.0) * 0.25, 100.0 * number(p, key).unwrap_or(0.0))
                                        .width(0.22)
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
            });
            ui.separator();
            ui.vertical(|ui| {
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
                if summary.get("evaluation").is_some() {
                    ui.add_space(6.0);
                    ui.strong("Against ground truth");
                    egui::Grid::new("eval-table").striped(true).num_columns(2).show(ui, |ui| {
                        let rows_e = [
                            ("MOTA", "evaluation/motmetrics/mota", 3),
                            ("IDF1", "evaluation/identity/idf1", 3),
                            ("HOTA", "evaluation/hota/HOTA", 3),
                            ("ID switches", "evaluation/motmetrics/num_switches", 0),
                            ("3D RMSE (m)", "evaluation/rmse_m", 3),
                        ];
                        for (label, path, digits) in rows_e {
                            ui.label(label);
                            ui.label(fmt(number(summary, path), digits));
                            ui.end_row();
                        }
                    });
                } else {
                    ui.label(RichText::new("no ground truth in this project (gt_3d.csv)").weak());
                }
            });
            ui.separator();
            ui.vertical(|ui| {
                ui.strong("Reprojection error of the trajectories");
                let bins = reprojection_histogram(rows, HISTOGRAM_BIN_PX);
                if bins.is_empty() {
                    ui.label(RichText::new("no reprojection errors recorded").weak());
                } else {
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
            });
        });
    });
}
