//! Detector boxes for the overlay, read from `detections/<camera>.csv`
//! (`frame,xmin,ymin,xmax,ymax,confidence`; `frame` is the camera's own frame index, pixels as
//! OpenCV's image coordinates). Read on the worker thread.

use crate::io::read_csv;
use crate::{Error, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// One box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    pub xmin_px: f64,
    pub ymin_px: f64,
    pub xmax_px: f64,
    pub ymax_px: f64,
    /// 0–1.
    pub confidence: f64,
}

/// A camera's boxes by its own frame index.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detections {
    pub by_frame: BTreeMap<usize, Vec<Detection>>,
}

#[derive(Deserialize)]
struct Row {
    frame: usize,
    xmin: f64,
    ymin: f64,
    xmax: f64,
    ymax: f64,
    confidence: f64,
}

impl Detections {
    /// Reads a detections CSV; a box with xmax < xmin, a non-finite value or a confidence outside
    /// 0–1 is an error naming its line.
    pub fn load(path: &Path) -> Result<Self> {
        let rows: Vec<Row> = read_csv(path)?;
        let mut out = Self::default();
        for (i, r) in rows.into_iter().enumerate() {
            let line = format!("line {}", i + 2);
            if ![r.xmin, r.ymin, r.xmax, r.ymax, r.confidence].iter().all(|v| v.is_finite()) {
                return Err(Error::parse(path, line, "a box coordinate or the confidence is not a finite number"));
            }
            if r.xmax < r.xmin || r.ymax < r.ymin {
                return Err(Error::parse(path, line, "xmax/ymax must not be smaller than xmin/ymin"));
            }
            if !(0.0..=1.0).contains(&r.confidence) {
                return Err(Error::parse(path, line, format!("confidence {} is outside 0–1", r.confidence)));
            }
            out.by_frame.entry(r.frame).or_default().push(Detection {
                xmin_px: r.xmin,
                ymin_px: r.ymin,
                xmax_px: r.xmax,
                ymax_px: r.ymax,
                confidence: r.confidence,
            });
        }
        Ok(out)
    }

    pub fn at(&self, frame: i64) -> &[Detection] {
        if frame < 0 {
            return &[];
        }
        self.by_frame.get(&(frame as usize)).map(Vec::as_slice).unwrap_or(&[])
    }

    pub fn count(&self) -> usize {
        self.by_frame.values().map(Vec::len).sum()
    }
}
