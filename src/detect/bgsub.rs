//! A model-free detector for static cameras: each frame is compared with a temporal-median
//! background (the per-pixel median of frames spread over the whole video), the largest
//! colour-channel difference thresholded, cleaned by morphological opening and closing, and each
//! connected component kept as a box when its size and aspect suit a bird.
//!
//! Limits: a bird that stays in one place for more than about half of the background frames
//! (a perched bird) is part of the background and is not detected; a bird in front of a similar
//! colour is found in pieces or not at all; two birds that touch become one box; moving shadows,
//! swaying plants and lighting changes give false boxes; a moving camera gives noise everywhere.
//! The confidence of a box is the fraction of its area that is foreground (not a probability).

use super::run::Detector;
use super::Detection;
use crate::config::BgSubConfig;
use crate::video::FrameSource;
use crate::{Error, Result};
use opencv::core::{self, Mat, Point, Scalar, Size, Vector, CV_32S, CV_8UC3};
use opencv::imgproc;
use opencv::prelude::*;
use rayon::prelude::*;

impl BgSubConfig {
    /// The same settings for footage `factor` times the size of 1080p (0.5 for 960×540):
    /// lengths scale by `factor`, areas by its square, kernels stay odd (at least 1).
    pub fn scaled(&self, factor: f64) -> Self {
        let kernel = |k: i32| {
            if k <= 0 {
                0
            } else {
                let v = ((k as f64 * factor).round() as i32).max(1);
                if v % 2 == 0 {
                    v + 1
                } else {
                    v
                }
            }
        };
        Self {
            open_px: kernel(self.open_px),
            close_px: kernel(self.close_px),
            min_area_px: ((self.min_area_px as f64 * factor * factor).round() as i32).max(1),
            min_side_px: self.min_side_px * factor,
            max_side_px: self.max_side_px * factor,
            box_padding_px: self.box_padding_px * factor,
            merge_gap_px: self.merge_gap_px * factor,
            ..self.clone()
        }
    }
}

/// Background subtraction against a fixed median background.
pub struct BgSubDetector {
    background: Mat,
    config: BgSubConfig,
    fingerprint: String,
}

/// Per-pixel median of equally sized BGR frames.
pub fn median_background(frames: &[Mat]) -> Result<Mat> {
    let first = frames.first().ok_or_else(|| Error::Usage("a median background needs at least one frame".into()))?;
    let (w, h) = (first.cols(), first.rows());
    let mut bytes: Vec<&[u8]> = Vec::with_capacity(frames.len());
    for f in frames {
        if f.cols() != w || f.rows() != h || f.typ() != CV_8UC3 || !f.is_continuous() {
            return Err(Error::Usage("median background: frames differ in size or type".into()));
        }
        bytes.push(f.data_bytes()?);
    }
    let n = w as usize * h as usize * 3;
    let mut out = vec![0u8; n];
    let k = bytes.len();
    out.par_chunks_mut(4096).enumerate().for_each(|(c, chunk)| {
        let mut v = vec![0u8; k];
        for (j, o) in chunk.iter_mut().enumerate() {
            let i = c * 4096 + j;
            for (s, b) in v.iter_mut().zip(&bytes) {
                *s = b[i];
            }
            let mid = k / 2;
            *o = *v.select_nth_unstable(mid).1;
        }
    });
    let mut mat = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0))?;
    mat.data_bytes_mut()?.copy_from_slice(&out);
    Ok(mat)
}

/// The median background of `frames` frames spread evenly over `source` (the middle one when 1).
pub fn background_of(source: &mut dyn FrameSource, frames: usize) -> Result<Mat> {
    let count = source.info().frame_count;
    let k = frames.clamp(1, count.max(1));
    let indices: Vec<usize> = if k == 1 {
        vec![count / 2]
    } else {
        (0..k).map(|i| ((i as f64) * (count - 1) as f64 / (k - 1) as f64).round() as usize).collect()
    };
    let mut picked = Vec::with_capacity(k);
    for i in indices {
        let f = source.read(i)?;
        picked.push(if f.is_continuous() { f } else { f.try_clone()? });
    }
    median_background(&picked)
}

impl BgSubDetector {
    /// Builds the background from `config.background_frames` frames spread evenly over `source`.
    pub fn from_source(source: &mut dyn FrameSource, config: &BgSubConfig) -> Result<Self> {
        let count = source.info().frame_count;
        let background = background_of(source, config.background_frames)?;
        let fingerprint = format!(
            "bgsub {} ({} frames) {}",
            source.info().path.display(),
            count,
            serde_json::to_string(config).unwrap_or_default()
        );
        Ok(Self { background, config: config.clone(), fingerprint })
    }

    /// Uses a given background image (BGR, the frames' size).
    pub fn with_background(background: Mat, config: &BgSubConfig) -> Self {
        let fingerprint = format!("bgsub (given background) {}", serde_json::to_string(config).unwrap_or_default());
        Self { background, config: config.clone(), fingerprint }
    }

    pub fn background(&self) -> &Mat {
        &self.background
    }

    /// The cleaned foreground mask of a frame (255 = foreground).
    pub fn foreground(&self, image: &Mat) -> Result<Mat> {
        if image.size()? != self.background.size()? || image.typ() != self.background.typ() {
            return Err(Error::Usage(format!(
                "background subtraction: the frame is {}×{} but the background {}×{}",
                image.cols(),
                image.rows(),
                self.background.cols(),
                self.background.rows()
            )));
        }
        let mut diff = Mat::default();
        core::absdiff(image, &self.background, &mut diff)?;
        let mut channels: Vector<Mat> = Vector::new();
        core::split(&diff, &mut channels)?;
        let mut max01 = Mat::default();
        core::max(&channels.get(0)?, &channels.get(1)?, &mut max01)?;
        let mut max012 = Mat::default();
        core::max(&max01, &channels.get(2)?, &mut max012)?;
        let mut mask = Mat::default();
        imgproc::threshold(&max012, &mut mask, self.config.diff_threshold, 255.0, imgproc::THRESH_BINARY)?;
        for (side, op) in [(self.config.open_px, imgproc::MORPH_OPEN), (self.config.close_px, imgproc::MORPH_CLOSE)] {
            if side > 1 {
                let kernel = imgproc::get_structuring_element(
                    imgproc::MORPH_ELLIPSE,
                    Size::new(side, side),
                    Point::new(-1, -1),
                )?;
                let mut out = Mat::default();
                imgproc::morphology_ex(
                    &mask,
                    &mut out,
                    op,
                    &kernel,
                    Point::new(-1, -1),
                    1,
                    core::BORDER_CONSTANT,
                    Scalar::all(0.0),
                )?;
                mask = out;
            }
        }
        Ok(mask)
    }
}

impl Detector for BgSubDetector {
    fn name(&self) -> &str {
        "bgsub"
    }

    fn fingerprint(&self) -> String {
        self.fingerprint.clone()
    }

    fn detect(&mut self, image: &Mat) -> Result<Vec<Detection>> {
        let mask = self.foreground(image)?;
        let (mut labels, mut stats, mut centroids) = (Mat::default(), Mat::default(), Mat::default());
        let n = imgproc::connected_components_with_stats(&mask, &mut labels, &mut stats, &mut centroids, 8, CV_32S)?;
        let c = &self.config;
        let (w, h) = (image.cols() as f64, image.rows() as f64);
        // Components as boxes [left, top, right, bottom] with their foreground area.
        let mut blobs: Vec<([f64; 4], f64)> = Vec::with_capacity(n.max(1) as usize - 1);
        for label in 1..n {
            let stat = |k: i32| -> Result<f64> { Ok(*stats.at_2d::<i32>(label, k)? as f64) };
            let (left, top) = (stat(imgproc::CC_STAT_LEFT)?, stat(imgproc::CC_STAT_TOP)?);
            let (bw, bh) = (stat(imgproc::CC_STAT_WIDTH)?, stat(imgproc::CC_STAT_HEIGHT)?);
            blobs.push(([left, top, left + bw, top + bh], stat(imgproc::CC_STAT_AREA)?));
        }
        let blobs = merge_close(blobs, c.merge_gap_px);
        let mut out = Vec::new();
        for ([left, top, right, bottom], area) in blobs {
            let (bw, bh) = (right - left, bottom - top);
            let long = bw.max(bh);
            if area < c.min_area_px as f64 || long < c.min_side_px || long > c.max_side_px {
                continue;
            }
            if long > c.max_aspect * bw.min(bh) {
                continue;
            }
            let p = c.box_padding_px;
            out.push(Detection {
                xmin: (left - p).max(0.0),
                ymin: (top - p).max(0.0),
                xmax: (left + bw + p).min(w),
                ymax: (top + bh + p).min(h),
                confidence: (area / (bw * bh)).clamp(0.0, 1.0),
            });
        }
        out.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
        Ok(out)
    }
}

/// Joins boxes closer than `gap` (on both axes) until none are, summing their areas.
fn merge_close(mut blobs: Vec<([f64; 4], f64)>, gap: f64) -> Vec<([f64; 4], f64)> {
    let near =
        |a: &[f64; 4], b: &[f64; 4]| a[0] - gap < b[2] && b[0] - gap < a[2] && a[1] - gap < b[3] && b[1] - gap < a[3];
    loop {
        let mut merged_any = false;
        let mut out: Vec<([f64; 4], f64)> = Vec::with_capacity(blobs.len());
        for (b, area) in blobs {
            match out.iter_mut().find(|(o, _)| near(o, &b)) {
                Some((o, oa)) => {
                    *o = [o[0].min(b[0]), o[1].min(b[1]), o[2].max(b[2]), o[3].max(b[3])];
                    *oa += area;
                    merged_any = true;
                }
                None => out.push((b, area)),
            }
        }
        blobs = out;
        if !merged_any {
            return blobs;
        }
    }
}
