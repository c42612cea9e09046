//! Box annotations for fine-tuning, saved in the project (`annotations/<camera>.json`: annotated
//! frame → its bird boxes; a frame listed with no boxes is an annotated empty frame, which
//! training needs as much as the others), and their export as an Ultralytics/YOLOv5 dataset:
//!
//! ```text
//! OUT/data.yaml                      path, train, val, names {0: bird}
//! OUT/images/{train,val}/<camera>_<frame>.jpg
//! OUT/labels/{train,val}/<camera>_<frame>.txt   0 cx cy w h (normalised, one line per box)
//! ```
//! ready for `yolo train data=OUT/data.yaml` or YOLOv5's `train.py --data OUT/data.yaml`. Frames go
//! to the validation split by a seeded hash of (camera, frame), so a re-export splits alike.

use crate::io::{parse_json, read_text, write_atomic};
use crate::project::Project;
use crate::video::open_camera;
use crate::{Error, Result};
use opencv::core::{MatTraitConst, Vector};
use opencv::imgcodecs;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One camera's annotations: frame → boxes `[xmin, ymin, xmax, ymax]`, pixels.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Annotations {
    pub frames: BTreeMap<usize, Vec<[f64; 4]>>,
}

impl Annotations {
    /// The annotation file of a camera.
    pub fn path(project: &Project, camera: &str) -> PathBuf {
        project.root.join("annotations").join(format!("{camera}.json"))
    }

    /// Reads a camera's annotations (none yet: empty).
    pub fn load(path: &Path) -> Result<Self> {
        if !path.exists() {
            return Ok(Self::default());
        }
        Self::parse(path, &read_text(path)?)
    }

    /// As [`Annotations::load`] on text already read (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let a: Self = parse_json(path, text)?;
        for (f, boxes) in &a.frames {
            for (i, b) in boxes.iter().enumerate() {
                if !b.iter().all(|v| v.is_finite()) || b[2] <= b[0] || b[3] <= b[1] {
                    return Err(Error::invalid(path, format!("frames.{f}[{i}]"), format!("not a box: {b:?}")));
                }
            }
        }
        Ok(a)
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
        write_atomic(path, text.as_bytes())
    }
}

/// Export settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// Fraction of the annotated frames in the validation split, 0–1. Default 0.2.
    pub val_fraction: f64,
    /// Seed of the split.
    pub seed: u64,
    /// JPEG quality of the images, 0–100. Default 95.
    pub jpeg_quality: i32,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self { val_fraction: 0.2, seed: 1, jpeg_quality: 95 }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportSummary {
    pub out_dir: PathBuf,
    pub train_images: usize,
    pub val_images: usize,
    pub boxes: usize,
}

fn split_is_val(seed: u64, camera: &str, frame: usize, fraction: f64) -> bool {
    let mut words: Vec<u64> = camera.bytes().map(u64::from).collect();
    words.push(frame as u64);
    let mut rng = crate::synth::rng::Rng::stream(seed, &words);
    rng.uniform() < fraction
}

/// Writes every annotated frame of every camera as an Ultralytics dataset in `out_dir`.
pub fn export_dataset(project: &Project, out_dir: &Path, options: &ExportOptions) -> Result<ExportSummary> {
    if !(0.0..=1.0).contains(&options.val_fraction) {
        return Err(Error::Usage(format!("the validation fraction must be 0–1, got {}", options.val_fraction)));
    }
    let mut summary = ExportSummary { out_dir: out_dir.to_path_buf(), train_images: 0, val_images: 0, boxes: 0 };
    let mut params = Vector::<i32>::new();
    params.push(imgcodecs::IMWRITE_JPEG_QUALITY);
    params.push(options.jpeg_quality.clamp(0, 100));
    for cam in &project.spec.cameras {
        let annotations = Annotations::load(&Annotations::path(project, &cam.name))?;
        if annotations.frames.is_empty() {
            continue;
        }
        let mut source = open_camera(project, cam)?;
        for (&frame, boxes) in &annotations.frames {
            let image = source.read(frame)?;
            let (w, h) = (image.cols() as f64, image.rows() as f64);
            let split =
                if split_is_val(options.seed, &cam.name, frame, options.val_fraction) { "val" } else { "train" };
            let stem = format!("{}_{frame:06}", cam.name);
            let image_path = out_dir.join("images").join(split).join(format!("{stem}.jpg"));
            std::fs::create_dir_all(image_path.parent().unwrap_or(out_dir))
                .map_err(|source| Error::Write { path: image_path.clone(), source })?;
            // imwrite cannot write atomically; write beside and rename.
            let tmp = image_path.with_extension("tmp.jpg");
            if !imgcodecs::imwrite(&tmp, &image, &params)? {
                return Err(Error::Write {
                    path: tmp,
                    source: std::io::Error::other("OpenCV could not encode the JPEG"),
                });
            }
            std::fs::rename(&tmp, &image_path).map_err(|source| Error::Write { path: image_path.clone(), source })?;
            let mut label = String::new();
            for b in boxes {
                let (x0, y0) = (b[0].clamp(0.0, w), b[1].clamp(0.0, h));
                let (x1, y1) = (b[2].clamp(0.0, w), b[3].clamp(0.0, h));
                if x1 <= x0 || y1 <= y0 {
                    continue;
                }
                label.push_str(&format!(
                    "0 {:.6} {:.6} {:.6} {:.6}\n",
                    (x0 + x1) / 2.0 / w,
                    (y0 + y1) / 2.0 / h,
                    (x1 - x0) / w,
                    (y1 - y0) / h
                ));
                summary.boxes += 1;
            }
            write_atomic(&out_dir.join("labels").join(split).join(format!("{stem}.txt")), label.as_bytes())?;
            if split == "val" {
                summary.val_images += 1;
            } else {
                summary.train_images += 1;
            }
        }
    }
    if summary.train_images + summary.val_images == 0 {
        return Err(Error::Usage("no annotated frames: nothing to export (annotations/<camera>.json)".into()));
    }
    let yaml = format!(
        "# Written by aviary: {} train and {} val images of {}.\npath: {}\ntrain: images/train\nval: images/val\nnames:\n  0: bird\n",
        summary.train_images,
        summary.val_images,
        project.spec.name,
        out_dir.canonicalize().unwrap_or_else(|_| out_dir.to_path_buf()).display()
    );
    write_atomic(&out_dir.join("data.yaml"), yaml.as_bytes())?;
    Ok(summary)
}

/// `n` frames spread evenly over `frame_count` (each the middle of its share), for picking
/// frames to annotate.
pub fn sample_frames(frame_count: usize, n: usize) -> Vec<usize> {
    let n = n.min(frame_count);
    (0..n).map(|i| ((i as f64 + 0.5) * frame_count as f64 / n as f64) as usize).collect()
}

/// Adds `n` frames spread over each camera's video to its annotations, pre-filled with the
/// boxes of its detection CSV (to correct rather than draw from scratch); frames already
/// annotated are kept as they are. Returns the frames added per camera.
pub fn sample_annotations(project: &Project, n: usize) -> Result<Vec<(String, usize)>> {
    let mut out = Vec::new();
    for cam in &project.spec.cameras {
        let count = open_camera(project, cam)?.info().frame_count;
        let csv = project.layout().detections(&cam.name);
        let detections = if csv.exists() { super::DetectionTable::load(&csv)? } else { Default::default() };
        let path = Annotations::path(project, &cam.name);
        let mut annotations = Annotations::load(&path)?;
        let mut added = 0;
        for f in sample_frames(count, n) {
            annotations.frames.entry(f).or_insert_with(|| {
                added += 1;
                detections.frame(f).iter().map(|d| [d.xmin, d.ymin, d.xmax, d.ymax]).collect()
            });
        }
        annotations.save(&path)?;
        out.push((cam.name.clone(), added));
    }
    Ok(out)
}
