//! `aviary detect`: runs the project's detector (or the one named) over each camera's frames and
//! writes `detections/<camera>.csv` (atomically, cached per frame), or imports another tool's
//! boxes (`--detector csv --from PATH`). With ground truth beside the project (the synthetic
//! aviary's `gt_2d_<camera>.csv`) it also reports precision and recall at IoU 0.5. `--bench`
//! measures without touching the project's files.

use crate::config::DetectorKind;
use crate::detect::metrics::{load_bird_states, load_truth_boxes, match_frame, match_frame_counting, DetectionCounts};
use crate::detect::run::store_imported;
use crate::detect::run::{detect_project, DetectRequest};
use crate::detect::{CameraDetectionSummary, DetectOptions, DetectionTable, ImportFormat, ImportOptions};
use crate::project::Project;
use crate::Error;
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::path::PathBuf;

/// Detectors on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DetectorArg {
    Onnx,
    Bgsub,
    Csv,
}

/// Import formats on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    Aviary,
    Yolov5Csv,
    YoloTxt,
    Mot,
}

/// Arguments of `aviary detect`.
#[derive(Debug, Args)]
pub struct DetectArgs {
    pub project: PathBuf,
    /// The detector (default: the project's `[detector] kind`).
    #[arg(long)]
    pub detector: Option<DetectorArg>,
    /// Only this camera (default: all).
    #[arg(long)]
    pub camera: Option<String>,
    /// Project frame range `a..b` (end exclusive; each camera's frame offset applies).
    #[arg(long, value_name = "A..B")]
    pub frames: Option<String>,
    /// ONNX model file (default: the project's `[detector.onnx] model`).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// `--detector csv`: the file (or YOLO txt label folder) to import for `--camera`.
    #[arg(long, value_name = "PATH")]
    pub from: Option<PathBuf>,
    /// `--detector csv`: its format (default: guessed from the file).
    #[arg(long)]
    pub format: Option<FormatArg>,
    /// `--detector csv`: keep only these YOLOv5 labels / YOLO txt class ids (comma-separated).
    #[arg(long, value_name = "A,B")]
    pub keep: Option<String>,
    /// `--detector csv`, YOLO txt: the file number of frame 0 (Ultralytics videos: 1).
    #[arg(long, default_value_t = 0)]
    pub first_frame_number: u64,
    /// Detect again frames the cache already holds.
    #[arg(long)]
    pub force: bool,
    /// Benchmark: detect without reading or writing the project's detection files and report
    /// latency (and precision/recall where ground truth exists).
    #[arg(long)]
    pub bench: bool,
    /// Pick N frames spread over each camera's video for annotation (annotations/<camera>.json),
    /// pre-filled with the camera's detections; already annotated frames are kept.
    #[arg(long, value_name = "N")]
    pub sample_annotations: Option<usize>,
    /// Export the project's annotations as an Ultralytics/YOLOv5 dataset (images/, labels/,
    /// data.yaml) in DIR.
    #[arg(long, value_name = "DIR")]
    pub export_dataset: Option<PathBuf>,
    /// `--export-dataset`: fraction of the frames in the validation split.
    #[arg(long, default_value_t = 0.2)]
    pub val_fraction: f64,
    #[arg(long)]
    pub json: bool,
}

/// One camera's result with its accuracy when ground truth exists.
#[derive(Debug, Serialize)]
pub struct CameraReport {
    #[serde(flatten)]
    pub run: CameraDetectionSummary,
    pub accuracy: Option<Accuracy>,
}

/// Precision and recall at IoU 0.5 (truth boxes under half visible are don't-care).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Accuracy {
    #[serde(flatten)]
    pub counts: DetectionCounts,
    pub precision: f64,
    pub recall: f64,
    /// The same with perched birds as don't-care (when `gt_3d.csv` gives the birds' states):
    /// what a detector that needs motion can reach.
    pub moving: Option<MovingAccuracy>,
}

/// Precision and recall counting moving (not perched) birds only.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MovingAccuracy {
    #[serde(flatten)]
    pub counts: DetectionCounts,
    pub precision: f64,
    pub recall: f64,
}

/// IoU a detection needs with a truth box to count.
pub const EVAL_IOU: f64 = 0.5;
/// Truth boxes less visible than this are don't-care.
pub const EVAL_MIN_VISIBLE: f64 = 0.5;

/// Precision/recall of `table` over `frames` against `gt_2d_<camera>.csv` in the project folder.
pub fn accuracy(
    project: &Project,
    camera: &str,
    table: &DetectionTable,
    frames: [usize; 2],
) -> crate::Result<Option<Accuracy>> {
    let path = project.root.join(format!("gt_2d_{camera}.csv"));
    if !path.exists() {
        return Ok(None);
    }
    let truth = load_truth_boxes(&path)?;
    let states_path = project.root.join("gt_3d.csv");
    let states = if states_path.exists() { Some(load_bird_states(&states_path)?) } else { None };
    let mut counts = DetectionCounts::default();
    let mut moving = DetectionCounts::default();
    for f in frames[0]..frames[1] {
        let t = truth.get(&f).map(|v| v.as_slice()).unwrap_or(&[]);
        counts.add(match_frame(table.frame(f), t, EVAL_IOU, EVAL_MIN_VISIBLE));
        if let Some(states) = &states {
            let counted = |b: &crate::detect::metrics::TruthBox| {
                b.visible_fraction >= EVAL_MIN_VISIBLE && states.get(&(f, b.bird_id)).is_some_and(|s| s != "perched")
            };
            moving.add(match_frame_counting(table.frame(f), t, EVAL_IOU, &counted));
        }
    }
    let moving = states.is_some().then(|| MovingAccuracy {
        counts: moving,
        precision: moving.precision(),
        recall: moving.recall(),
    });
    Ok(Some(Accuracy { counts, precision: counts.precision(), recall: counts.recall(), moving }))
}

pub fn run(args: DetectArgs) -> anyhow::Result<()> {
    let project = Project::open(&args.project)?;
    if let Some(n) = args.sample_annotations {
        let added = crate::detect::dataset::sample_annotations(&project, n)?;
        for (camera, k) in &added {
            println!("{camera}: {k} frames added to annotations/{camera}.json");
        }
        return Ok(());
    }
    if let Some(out) = &args.export_dataset {
        let options = crate::detect::dataset::ExportOptions { val_fraction: args.val_fraction, ..Default::default() };
        let summary = crate::detect::dataset::export_dataset(&project, out, &options)?;
        if args.json {
            return super::print_json(&summary);
        }
        println!(
            "wrote {} train and {} val images ({} boxes) to {}; train with `yolo train data={}`",
            summary.train_images,
            summary.val_images,
            summary.boxes,
            out.display(),
            out.join("data.yaml").display()
        );
        return Ok(());
    }
    let kind = match args.detector {
        Some(DetectorArg::Onnx) => DetectorKind::Onnx,
        Some(DetectorArg::Bgsub) => DetectorKind::Bgsub,
        Some(DetectorArg::Csv) => DetectorKind::Csv,
        None => project.spec.detector.kind,
    };
    let cameras: Vec<_> = match &args.camera {
        Some(name) => vec![project.camera(name)?.clone()],
        None => project.spec.cameras.clone(),
    };
    if cameras.is_empty() {
        return Err(Error::Usage("the project has no cameras".into()).into());
    }
    if kind == DetectorKind::Csv {
        return import_cmd(&project, &args, &cameras);
    }
    let range = args.frames.as_deref().map(super::calibrate::parse_range).transpose()?;
    let request = DetectRequest {
        kind,
        cameras: cameras.iter().map(|c| c.name.clone()).collect(),
        frames: range,
        model: args.model.clone(),
        options: DetectOptions { force: args.force, dry_run: args.bench },
    };
    // One bar per camera, started when its first frame is done (after a background model).
    let mut bars = super::CameraBars::new(args.json);
    let mut progress = |camera: &str, done: usize, total: usize| {
        bars.update(camera, done, total);
        true
    };
    let detected = detect_project(&project, &request, &mut progress)?;
    bars.finish();
    let mut reports = Vec::new();
    for crate::detect::CameraDetection { summary, table } in detected {
        let acc = accuracy(&project, &summary.camera, &table, summary.frames)?;
        reports.push(CameraReport { run: summary, accuracy: acc });
    }
    if args.json {
        return super::print_json(&reports);
    }
    print_reports(&reports, args.bench);
    Ok(())
}

fn print_reports(reports: &[CameraReport], bench: bool) {
    let mut total = DetectionCounts::default();
    let mut moving_total = DetectionCounts::default();
    let mut any_truth = false;
    for r in reports {
        let s = &r.run;
        let what = if bench { "measured (nothing written)".to_string() } else { format!("wrote {}", s.csv.display()) };
        println!(
            "{:<10} {}: frames {}..{}: {} detected, {} cached; {} boxes; decode {:.1} ms, detect {:.1} ms per frame; {what}{}",
            s.camera,
            s.detector,
            s.frames[0],
            s.frames[1],
            s.frames_detected,
            s.frames_cached,
            s.boxes,
            s.decode_ms_per_frame,
            s.detect_ms_per_frame,
            if s.replaced_previous { " (replaced the previous boxes)" } else { "" }
        );
        if let Some(a) = &r.accuracy {
            any_truth = true;
            total.add(a.counts);
            println!(
                "{:<10} precision {:.3}  recall {:.3}  at IoU {EVAL_IOU} ({} true, {} false positives, {} missed)",
                "", a.precision, a.recall, a.counts.true_positives, a.counts.false_positives, a.counts.misses
            );
            if let Some(m) = &a.moving {
                moving_total.add(m.counts);
                println!(
                    "{:<10} moving birds only (perched ones don't-care): precision {:.3}  recall {:.3}",
                    "", m.precision, m.recall
                );
            }
        }
    }
    if any_truth && reports.len() > 1 {
        println!(
            "all cameras: precision {:.3}  recall {:.3}; moving birds: precision {:.3}  recall {:.3}",
            total.precision(),
            total.recall(),
            moving_total.precision(),
            moving_total.recall()
        );
    }
}

fn import_cmd(project: &Project, args: &DetectArgs, cameras: &[crate::project::CameraSpec]) -> anyhow::Result<()> {
    let from = args
        .from
        .as_deref()
        .ok_or_else(|| Error::Usage("--detector csv imports a file: give --from PATH (and --camera NAME)".into()))?;
    if cameras.len() != 1 {
        return Err(Error::Usage("--detector csv imports one camera's file: name it with --camera".into()).into());
    }
    let cam = &cameras[0];
    let format = match args.format {
        Some(FormatArg::Aviary) => ImportFormat::Aviary,
        Some(FormatArg::Yolov5Csv) => ImportFormat::Yolov5Csv,
        Some(FormatArg::YoloTxt) => ImportFormat::YoloTxt,
        Some(FormatArg::Mot) => ImportFormat::Mot,
        None => ImportFormat::guess(from)?,
    };
    let keep: Vec<String> = args
        .keep
        .as_deref()
        .map(|k| k.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect())
        .unwrap_or_default();
    let classes = keep
        .iter()
        .map(|k| k.parse::<u32>().map_err(|_| Error::Usage(format!("--keep: class id '{k}' is not a whole number"))))
        .collect::<Result<Vec<_>, _>>();
    let options = ImportOptions {
        labels: if format == ImportFormat::Yolov5Csv { keep.clone() } else { Vec::new() },
        classes: if format == ImportFormat::YoloTxt { classes? } else { Vec::new() },
        image_size_px: Some((cam.width, cam.height)),
        first_frame_number: args.first_frame_number,
    };
    let table = crate::detect::import(from, format, &options)?;
    let csv = project.layout().detections(&cam.name);
    let boxes = table.frames.values().map(Vec::len).sum::<usize>();
    if !args.bench {
        store_imported(&csv, &table)?;
    }
    let frames =
        [table.frames.keys().next().copied().unwrap_or(0), table.frames.keys().next_back().map(|f| f + 1).unwrap_or(0)];
    let acc = accuracy(project, &cam.name, &table, frames)?;
    if args.json {
        return super::print_json(&ImportReport {
            camera: cam.name.clone(),
            from: from.to_path_buf(),
            format,
            frames: table.frames.len(),
            boxes,
            csv,
            accuracy: acc,
        });
    }
    println!(
        "{}: imported {boxes} boxes on {} frames ({format:?}) from {} into {}",
        cam.name,
        table.frames.len(),
        from.display(),
        csv.display()
    );
    if let Some(a) = acc {
        println!("  precision {:.3}  recall {:.3} at IoU {EVAL_IOU}", a.precision, a.recall);
    }
    Ok(())
}

#[derive(Serialize)]
struct ImportReport {
    camera: String,
    from: PathBuf,
    format: ImportFormat,
    frames: usize,
    boxes: usize,
    csv: PathBuf,
    accuracy: Option<Accuracy>,
}
