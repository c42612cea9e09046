//! Reading leg-band colours inside detection boxes (`aviary bands`): for each box of each
//! frame, the pixels that differ from the camera's temporal-median background (the bird, not
//! the perch or floor behind it) and lie close in hue, and high enough in saturation and value,
//! to one of the band colours of `[detector.bands]` are counted; each colour with at least
//! `min_pixels` of them is read. The readings (`detections/<camera>_bands.csv`:
//! `frame,det_index,colour`) are what a run names its tracks by (`track::bands`).
//!
//! Limits: a band is a few pixels at aviary distances and often hidden (under the body seen from
//! above, behind a perch, tucked in flight), so most boxes show none; colours as pale as the
//! plumage (white) cannot be told from a wing bar and are left out by default; a box holding two
//! birds shows both birds' bands (the run only uses boxes one track falls in); the reference
//! colours are how bands look on the footage, so footage under other light needs its own.

use crate::config::BandReaderConfig;
use crate::detect::{Detection, DetectionTable};
use crate::project::Project;
use crate::track::bands::{BandReadings, Roster};
use crate::video::FrameSource;
use crate::{Error, Result};
use opencv::core::{self, Mat, Rect, Vector};
use opencv::imgproc;
use opencv::prelude::*;
use std::path::PathBuf;

/// A band colour in OpenCV's HSV units (hue 0–180, saturation and value 0–255).
#[derive(Debug, Clone, PartialEq)]
struct Reference {
    name: String,
    hue: f64,
    saturation: f64,
    value: f64,
}

/// Reads band colours inside boxes against a background image.
pub struct BandReader {
    references: Vec<Reference>,
    background: Mat,
    config: BandReaderConfig,
}

/// OpenCV's HSV of an RGB colour (components 0–1): hue 0–180, saturation and value 0–255.
fn hsv_of(rgb: [f64; 3]) -> (f64, f64, f64) {
    let [r, g, b] = rgb.map(|c| c.clamp(0.0, 1.0));
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    let hue_deg = if delta <= 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / delta + 2.0)
    } else {
        60.0 * ((r - g) / delta + 4.0)
    };
    let saturation = if max > 0.0 { delta / max } else { 0.0 };
    (hue_deg / 2.0, saturation * 255.0, max * 255.0)
}

impl BandReader {
    /// A reader for the colours of `config.colours` that `wanted` names (all of them when
    /// `wanted` is empty), leaving out `config.unreadable`; a wanted colour the config does not
    /// describe is an error naming it.
    pub fn new(background: Mat, wanted: &[String], config: &BandReaderConfig) -> Result<Self> {
        let unreadable = crate::track::bands::colour_list(&config.unreadable);
        for w in wanted {
            if !unreadable.contains(w) && !config.colours.iter().any(|c| c.name.eq_ignore_ascii_case(w)) {
                return Err(Error::Usage(format!(
                    "band colour '{w}' (birds.csv) has no reference colour in [detector.bands] colours: add \
                     {{ name = \"{w}\", rgb = [r, g, b] }} as it looks on the footage, or list it in \
                     [detector.bands] unreadable"
                )));
            }
        }
        let references = config
            .colours
            .iter()
            .filter(|c| !unreadable.contains(&c.name.to_lowercase()))
            .filter(|c| wanted.is_empty() || wanted.iter().any(|w| w.eq_ignore_ascii_case(&c.name)))
            .map(|c| {
                let (hue, saturation, value) = hsv_of(c.rgb);
                Reference { name: c.name.to_lowercase(), hue, saturation, value }
            })
            .collect();
        Ok(Self { references, background, config: config.clone() })
    }

    /// The colours read inside `b` on `frame` (BGR, the background's size).
    pub fn read_box(&self, frame: &Mat, b: &Detection) -> Result<Vec<String>> {
        let (w, h) = (frame.cols(), frame.rows());
        let x0 = (b.xmin.floor() as i32).clamp(0, w);
        let y0 = (b.ymin.floor() as i32).clamp(0, h);
        let x1 = (b.xmax.ceil() as i32 + 1).clamp(0, w);
        let y1 = (b.ymax.ceil() as i32 + 1).clamp(0, h);
        if x1 <= x0 || y1 <= y0 || self.references.is_empty() {
            return Ok(Vec::new());
        }
        let rect = Rect::new(x0, y0, x1 - x0, y1 - y0);
        let crop = Mat::roi(frame, rect)?.try_clone()?;
        let back = Mat::roi(&self.background, rect)?.try_clone()?;
        let mut hsv = Mat::default();
        imgproc::cvt_color_def(&crop, &mut hsv, imgproc::COLOR_BGR2HSV)?;
        let mut diff = Mat::default();
        core::absdiff(&crop, &back, &mut diff)?;
        let mut channels: Vector<Mat> = Vector::new();
        core::split(&diff, &mut channels)?;
        let (d0, d1, d2) = (channels.get(0)?, channels.get(1)?, channels.get(2)?);
        let (d0, d1, d2) = (d0.data_bytes()?, d1.data_bytes()?, d2.data_bytes()?);
        let px = hsv.data_bytes()?;
        let tol = self.config.hue_tolerance_deg / 2.0;
        let mut counts = vec![0usize; self.references.len()];
        for i in 0..d0.len() {
            let diff = d0[i] as f64 + d1[i] as f64 + d2[i] as f64;
            if diff <= self.config.foreground_min_diff {
                continue;
            }
            let (hue, sat, val) = (px[3 * i] as f64, px[3 * i + 1] as f64, px[3 * i + 2] as f64);
            for (k, r) in self.references.iter().enumerate() {
                let dh = (hue - r.hue).abs();
                let dh = dh.min(180.0 - dh);
                if dh <= tol
                    && sat >= self.config.min_saturation_share * r.saturation
                    && val >= self.config.min_value_share * r.value
                {
                    counts[k] += 1;
                }
            }
        }
        Ok(self
            .references
            .iter()
            .zip(&counts)
            .filter(|(_, &n)| n >= self.config.min_pixels)
            .map(|(r, _)| r.name.clone())
            .collect())
    }
}

/// Reads every box of `detections` on `source`'s frames (camera frame numbers), the background
/// built from `config.background_frames` frames spread over the whole source. `progress` hears
/// (frames done, frames with boxes) and answers whether to go on; stopped, it returns the error
/// [`is_band_reading_cancelled`] recognises.
pub fn read_camera(
    source: &mut dyn FrameSource,
    detections: &DetectionTable,
    wanted: &[String],
    config: &BandReaderConfig,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<BandReadings> {
    let count = source.info().frame_count;
    let background = crate::detect::bgsub::background_of(source, config.background_frames)?;
    let reader = BandReader::new(background, wanted, config)?;
    let mut out = BandReadings::default();
    let total = detections.frames.len();
    let mut frame = Mat::default();
    for (done, (&f, boxes)) in detections.frames.iter().enumerate() {
        if f >= count {
            break;
        }
        source.read_into(f, &mut frame)?;
        for (k, b) in boxes.iter().enumerate() {
            let seen = reader.read_box(&frame, b)?;
            if !seen.is_empty() {
                out.boxes.insert((f, k), seen);
            }
        }
        if !progress(done + 1, total) {
            return Err(Error::Usage(BAND_READING_CANCELLED.into()));
        }
    }
    Ok(out)
}

/// The message of the error a cancelled band reading returns.
pub const BAND_READING_CANCELLED: &str = "reading leg bands was cancelled (cameras finished before are kept)";

/// Whether an error is the one a cancelled band reading returns.
pub fn is_band_reading_cancelled(error: &Error) -> bool {
    matches!(error, Error::Usage(m) if m == BAND_READING_CANCELLED)
}

/// What reading one camera's boxes gave (and wrote).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraBands {
    pub camera: String,
    /// `detections/<camera>_bands.csv`, written.
    pub path: PathBuf,
    pub readings: BandReadings,
    /// Boxes in the camera's detections.
    pub boxes: usize,
}

impl CameraBands {
    /// "cam1: 412 readings in 380 of 5200 boxes".
    pub fn describe(&self) -> String {
        let n: usize = self.readings.boxes.values().map(|v| v.len()).sum();
        format!("{}: {n} readings in {} of {} boxes", self.camera, self.readings.boxes.len(), self.boxes)
    }
}

/// Reads the leg bands in every box of each of `cameras` (all when empty) on the project's
/// video and writes `detections/<camera>_bands.csv` (atomically) after each camera. Needs the
/// roster (`birds.csv`: the colours to look for) and each camera's detections. `progress` hears
/// (camera, frames done, frames with boxes) and answers whether to go on.
pub fn read_project_bands(
    project: &Project,
    cameras: &[String],
    progress: &mut dyn FnMut(&str, usize, usize) -> bool,
) -> Result<Vec<CameraBands>> {
    let roster_path = project.root.join("birds.csv");
    if !roster_path.exists() {
        return Err(Error::Usage(format!(
            "{}: no roster — list the birds as bird_id,band_left,band_right (one row per bird) before reading bands",
            roster_path.display()
        )));
    }
    let roster = Roster::load(&roster_path)?;
    let mut wanted: Vec<String> = roster.birds.iter().flat_map(|b| b.bands.iter().cloned()).collect();
    wanted.sort();
    wanted.dedup();
    let layout = project.layout();
    let mut done = Vec::new();
    for name in cameras {
        if project.spec.cameras.iter().all(|c| &c.name != name) {
            return Err(Error::Usage(format!("no camera named '{name}' in {}", project.root.display())));
        }
    }
    for cam in project.spec.cameras.iter().filter(|c| cameras.is_empty() || cameras.contains(&c.name)) {
        let det_path = layout.detections(&cam.name);
        if !det_path.exists() {
            return Err(Error::Usage(format!(
                "camera '{}' has no detections yet ({}): detect boxes first",
                cam.name,
                det_path.display()
            )));
        }
        let detections = DetectionTable::load(&det_path)?;
        let mut source = crate::video::open_camera(project, cam)?;
        let readings =
            read_camera(source.as_mut(), &detections, &wanted, &project.spec.detector.bands, &mut |d, t| {
                progress(&cam.name, d, t)
            })?;
        let path = layout.detections_dir.join(format!("{}_bands.csv", cam.name));
        readings.save(&path)?;
        let boxes = detections.frames.values().map(|v| v.len()).sum();
        done.push(CameraBands { camera: cam.name.clone(), path, readings, boxes });
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsv_follows_opencv_units() {
        assert_eq!(hsv_of([1.0, 0.0, 0.0]), (0.0, 255.0, 255.0));
        let (h, s, v) = hsv_of([0.0, 0.0, 1.0]);
        assert!((h - 120.0).abs() < 1e-9 && (s - 255.0).abs() < 1e-9 && (v - 255.0).abs() < 1e-9);
        let (h, s, _) = hsv_of([0.5, 0.5, 0.5]);
        assert_eq!((h, s), (0.0, 0.0));
    }
}
