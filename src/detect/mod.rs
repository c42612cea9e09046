//! Detections: bird boxes per camera and frame, in the project's own CSV format
//! `frame,xmin,ymin,xmax,ymax,confidence` (pixels, frame = the camera's own frame index), the
//! importers of other tools' formats, and the detectors that make boxes from frames.

pub mod bands;
pub mod bgsub;
pub mod dataset;
pub mod import;
pub mod metrics;
pub mod onnx;
pub mod run;

pub use bgsub::BgSubDetector;
pub use import::{import, import_yolov5_csv, ImportFormat, ImportOptions};
pub use onnx::OnnxDetector;
pub use run::{detect_camera, CameraDetection, CameraDetectionSummary, DetectOptions, DetectionCache, Detector};

use crate::io::{read_csv_str, read_text, write_csv};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// One detected box, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub xmin: f64,
    pub ymin: f64,
    pub xmax: f64,
    pub ymax: f64,
    pub confidence: f64,
}

impl Detection {
    pub fn centre_px(&self) -> [f64; 2] {
        [(self.xmin + self.xmax) / 2.0, (self.ymin + self.ymax) / 2.0]
    }
    pub fn width_px(&self) -> f64 {
        self.xmax - self.xmin
    }
    pub fn height_px(&self) -> f64 {
        self.ymax - self.ymin
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct Row {
    frame: usize,
    xmin: f64,
    ymin: f64,
    xmax: f64,
    ymax: f64,
    confidence: f64,
}

/// A camera's detections: frame → boxes (in file order; the index is the box's id in that frame).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DetectionTable {
    pub frames: BTreeMap<usize, Vec<Detection>>,
}

impl DetectionTable {
    /// Reads the project's detection CSV; a missing file is an error naming it.
    pub fn load(path: &Path) -> Result<Self> {
        Self::parse(path, &read_text(path)?)
    }

    /// As [`DetectionTable::load`] on text already read (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let rows: Vec<Row> = read_csv_str(path, text)?;
        let mut frames: BTreeMap<usize, Vec<Detection>> = BTreeMap::new();
        for (i, r) in rows.into_iter().enumerate() {
            let line = format!("line {}", i + 2);
            if ![r.xmin, r.ymin, r.xmax, r.ymax, r.confidence].iter().all(|v| v.is_finite()) {
                return Err(Error::parse(path, line, "non-finite coordinate or confidence"));
            }
            if r.xmax <= r.xmin || r.ymax <= r.ymin {
                return Err(Error::parse(
                    path,
                    line,
                    format!("empty box: xmax {} ≤ xmin {} or ymax {} ≤ ymin {}", r.xmax, r.xmin, r.ymax, r.ymin),
                ));
            }
            frames.entry(r.frame).or_default().push(Detection {
                xmin: r.xmin,
                ymin: r.ymin,
                xmax: r.xmax,
                ymax: r.ymax,
                confidence: r.confidence,
            });
        }
        Ok(Self { frames })
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let rows: Vec<Row> = self
            .frames
            .iter()
            .flat_map(|(f, dets)| {
                dets.iter().map(move |d| Row {
                    frame: *f,
                    xmin: d.xmin,
                    ymin: d.ymin,
                    xmax: d.xmax,
                    ymax: d.ymax,
                    confidence: d.confidence,
                })
            })
            .collect();
        write_csv(path, &rows)
    }

    /// The boxes of one frame (empty when none).
    pub fn frame(&self, frame: usize) -> &[Detection] {
        self.frames.get(&frame).map(|v| v.as_slice()).unwrap_or(&[])
    }
}

/// Ground-truth identities of detection boxes (written by `aviary synth`):
/// `frame,det_index,bird_id` with `bird_id` empty for a false positive; a box that merges several
/// birds is listed once per bird.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DetectionTruth {
    pub frames: BTreeMap<usize, Vec<Vec<u32>>>,
}

#[derive(Debug, Deserialize)]
struct TruthRow {
    frame: usize,
    det_index: usize,
    bird_id: Option<u32>,
}

impl DetectionTruth {
    pub fn load(path: &Path) -> Result<Self> {
        Self::parse(path, &read_text(path)?)
    }

    /// As [`DetectionTruth::load`] on text already read (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let rows: Vec<TruthRow> = read_csv_str(path, text)?;
        // Every detection of a frame has at least one row (a false positive one with no bird),
        // so a frame's detection indices are below its number of rows; a larger index is a
        // damaged file (and would otherwise size the frame's table by it).
        let mut rows_per_frame: BTreeMap<usize, usize> = BTreeMap::new();
        for r in &rows {
            *rows_per_frame.entry(r.frame).or_default() += 1;
        }
        let mut frames: BTreeMap<usize, Vec<Vec<u32>>> = BTreeMap::new();
        for (i, r) in rows.into_iter().enumerate() {
            let listed = rows_per_frame[&r.frame];
            if r.det_index >= listed {
                return Err(Error::parse(
                    path,
                    format!("line {}", i + 2),
                    format!(
                        "detection {} of frame {}, but the file lists {listed} row(s) for that frame \
                         (every detection has a row: det_index counts from 0)",
                        r.det_index, r.frame
                    ),
                ));
            }
            let ids = frames.entry(r.frame).or_default();
            if ids.len() <= r.det_index {
                ids.resize(r.det_index + 1, Vec::new());
            }
            if let Some(b) = r.bird_id {
                if ids[r.det_index].contains(&b) {
                    return Err(Error::parse(
                        path,
                        format!("line {}", i + 2),
                        format!("bird {b} listed twice for detection {} of frame {}", r.det_index, r.frame),
                    ));
                }
                ids[r.det_index].push(b);
            }
        }
        Ok(Self { frames })
    }

    /// The birds inside box `index` of `frame` (empty for a false positive).
    pub fn birds(&self, frame: usize, index: usize) -> &[u32] {
        self.frames.get(&frame).and_then(|v| v.get(index)).map(|v| v.as_slice()).unwrap_or(&[])
    }
}
