//! Per-camera features of one frame: the paper's masks (Canny edges inside each detection box,
//! filled laterally row by row) and SIFT keypoints restricted to them, each keypoint tagged with
//! the box it belongs to. SIFT runs on a padded crop around each box, not the whole frame.

pub mod mask;

use crate::config::{FeatureConfig, SiftInput};
use crate::detect::Detection;
use crate::Result;
use opencv::core::{KeyPoint, Mat, MatTraitConst, Ptr, Rect, Vector, CV_32F, CV_8UC1};
use opencv::features2d::SIFT;
use opencv::prelude::*;
use opencv::{core, imgproc};

/// A keypoint in full-frame pixel coordinates and the detection box it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    pub x_px: f64,
    pub y_px: f64,
    pub size_px: f64,
    pub angle_deg: f64,
    pub response: f64,
    pub box_index: usize,
}

/// All keypoints of one camera's frame with their descriptors (row i ↔ keypoint i, 128 × f32).
pub struct FrameFeatures {
    pub keypoints: Vec<Keypoint>,
    pub descriptors: Mat,
    /// Boxes whose keypoints came from an earlier frame's unchanged crop (no SIFT run).
    pub reused_crops: usize,
    /// Boxes SIFT ran on in this frame.
    pub computed_crops: usize,
}

impl FrameFeatures {
    pub fn empty() -> Self {
        Self { keypoints: Vec::new(), descriptors: Mat::default(), reused_crops: 0, computed_crops: 0 }
    }
}

/// One crop's SIFT results kept for the following frames of the same camera (see
/// `FeatureConfig::sift_reuse_max_mean_abs_diff`).
struct CachedCrop {
    /// The crop SIFT ran on, frame pixels.
    crop_rect: Rect,
    /// Where its keypoints were kept (the box grown by the reuse margin), frame pixels.
    described: Rect,
    /// The crop's grey pixels then.
    grey: Mat,
    /// Every keypoint found in `described`, crop coordinates, in SIFT's order.
    keypoints: Vec<KeyPoint>,
    descriptors: Mat,
    /// Used or made in the current frame (kept for the next one).
    live: bool,
}

fn contains(outer: Rect, inner: Rect) -> bool {
    inner.x >= outer.x
        && inner.y >= outer.y
        && inner.x + inner.width <= outer.x + outer.width
        && inner.y + inner.height <= outer.y + outer.height
}

/// The keypoints (and their descriptor rows) whose pixel lies inside `mask`, as OpenCV's
/// `KeyPointsFilter::runByPixelsMask` decides it (the pixel at the rounded position), after moving
/// them by `shift` (from the crop they were found in to the crop `mask` covers).
fn keep_in_mask(kps: &[KeyPoint], desc: &Mat, shift: (f32, f32), mask: &Mat) -> Result<(Vec<KeyPoint>, Mat)> {
    let mut kept = Vec::new();
    let mut rows = Vector::<Mat>::new();
    for (i, kp) in kps.iter().enumerate() {
        let mut kp = kp.clone();
        let pt = kp.pt();
        let moved = core::Point2f::new(pt.x + shift.0, pt.y + shift.1);
        let (col, row) = ((moved.x + 0.5) as i32, (moved.y + 0.5) as i32);
        if moved.x + 0.5 < 0.0 || moved.y + 0.5 < 0.0 || col >= mask.cols() || row >= mask.rows() {
            continue;
        }
        if *mask.at_2d::<u8>(row, col)? == 0 {
            continue;
        }
        kp.set_pt(moved);
        kept.push(kp);
        rows.push(desc.row(i as i32)?.try_clone()?);
    }
    let mut out = Mat::default();
    if !rows.is_empty() {
        core::vconcat(&rows, &mut out)?;
    }
    Ok((kept, out))
}

/// A grey copy of `rect` of a grey or BGR image.
fn grey_crop(image: &Mat, rect: Rect) -> Result<Mat> {
    let roi = Mat::roi(image, rect)?;
    if image.channels() == 1 {
        return Ok(roi.try_clone()?);
    }
    let mut grey = Mat::default();
    imgproc::cvt_color_def(&roi, &mut grey, imgproc::COLOR_BGR2GRAY)?;
    Ok(grey)
}

/// Thread-CPU seconds of one camera-frame's feature steps (see [`FeatureExtractor::extract_timed`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FeatureTimes {
    /// Grey conversion, crops, Canny and the lateral fill.
    pub masking_secs: f64,
    /// SIFT detection and description on the crops.
    pub sift_secs: f64,
    /// Boxes SIFT ran on, and boxes that reused an earlier frame's keypoints.
    pub computed_crops: usize,
    pub reused_crops: usize,
}

/// Owns a SIFT detector and, when reuse is on, the last frames' crops of one camera (create one
/// per camera, reuse across frames).
pub struct FeatureExtractor {
    sift: Ptr<SIFT>,
    config: FeatureConfig,
    cache: Vec<CachedCrop>,
}

impl FeatureExtractor {
    pub fn new(config: &FeatureConfig) -> Result<Self> {
        let sift = SIFT::create(
            0,
            config.sift_octave_layers,
            config.sift_contrast_threshold,
            config.sift_edge_threshold,
            config.sift_sigma,
        )?;
        Ok(Self { sift, config: config.clone(), cache: Vec::new() })
    }

    /// Whether unchanged crops reuse an earlier frame's keypoints (see the config field).
    fn reuse_on(&self) -> bool {
        self.config.sift_reuse_max_mean_abs_diff > 0.0 && self.config.sift_input == SiftInput::GreyUnderMask
    }

    /// A cached crop whose described area holds the box `bx` and whose pixels, where it overlaps
    /// this frame's crop, differ from `crop`'s by at most the configured mean absolute difference.
    fn find_unchanged(&self, crop_rect: Rect, bx: Rect, crop: &Mat) -> Result<Option<usize>> {
        for (i, c) in self.cache.iter().enumerate() {
            if !contains(c.described, bx) {
                continue;
            }
            let common = c.crop_rect & crop_rect;
            let before = Mat::roi(
                &c.grey,
                Rect::new(common.x - c.crop_rect.x, common.y - c.crop_rect.y, common.width, common.height),
            )?;
            let now =
                Mat::roi(crop, Rect::new(common.x - crop_rect.x, common.y - crop_rect.y, common.width, common.height))?;
            let mut diff = Mat::default();
            core::absdiff(&before, &now, &mut diff)?;
            let mean = core::mean_def(&diff)?;
            if mean[0] <= self.config.sift_reuse_max_mean_abs_diff {
                return Ok(Some(i));
            }
        }
        Ok(None)
    }

    /// Converts a BGR frame to grey (SIFT and Canny work on grey).
    pub fn grey(frame: &Mat) -> Result<Mat> {
        if frame.channels() == 1 {
            return Ok(frame.clone());
        }
        let mut grey = Mat::default();
        imgproc::cvt_color_def(frame, &mut grey, imgproc::COLOR_BGR2GRAY)?;
        Ok(grey)
    }

    /// Keypoints and descriptors of every box of one frame: a grey image, or a BGR one that is
    /// converted crop by crop (the same pixels as converting the whole frame, at a fraction of
    /// the cost when the boxes cover little of it).
    pub fn extract(&mut self, image: &Mat, boxes: &[Detection]) -> Result<FrameFeatures> {
        self.extract_timed(image, boxes, None)
    }

    /// As [`Self::extract`] (grey or BGR image), adding the thread-CPU time of masking and of SIFT to `times` when
    /// given (the benchmark's hook; `None` reads no clock).
    pub fn extract_timed(
        &mut self,
        image: &Mat,
        boxes: &[Detection],
        times: Option<&mut FeatureTimes>,
    ) -> Result<FrameFeatures> {
        self.extract_some_timed(image, boxes, &|_| false, times)
    }

    /// As [`Self::extract_timed`], leaving out the boxes for which `skip(box_index)` holds: they
    /// get no keypoints (the others keep their box indices).
    pub fn extract_some_timed(
        &mut self,
        image: &Mat,
        boxes: &[Detection],
        skip: &dyn Fn(usize) -> bool,
        mut times: Option<&mut FeatureTimes>,
    ) -> Result<FrameFeatures> {
        let mut lap = crate::bench::Lap::start(times.is_some());
        let (w, h) = (image.cols(), image.rows());
        let mut keypoints = Vec::new();
        let mut rows = Vector::<Mat>::new();
        let (mut reused_crops, mut computed_crops) = (0, 0);
        for (box_index, det) in boxes.iter().enumerate().filter(|(i, _)| !skip(*i)) {
            let Some(bx) = mask::box_rect(det, w, h) else { continue };
            let pad = self.config.crop_padding_px.max(0);
            let crop_rect = Rect::new((bx.x - pad).max(0), (bx.y - pad).max(0), 0, 0);
            let x1 = (bx.x + bx.width + pad).min(w);
            let y1 = (bx.y + bx.height + pad).min(h);
            let crop_rect = Rect::new(crop_rect.x, crop_rect.y, x1 - crop_rect.x, y1 - crop_rect.y);
            let crop = grey_crop(image, crop_rect)?;
            // The box's lateral-fill mask, placed in crop coordinates.
            let box_in_crop = Rect::new(bx.x - crop_rect.x, bx.y - crop_rect.y, bx.width, bx.height);
            let box_grey = Mat::roi(&crop, box_in_crop)?.try_clone()?;
            let fill = mask::lateral_fill(&box_grey, self.config.canny_low, self.config.canny_high)?;
            let mut crop_mask =
                Mat::new_rows_cols_with_default(crop.rows(), crop.cols(), CV_8UC1, core::Scalar::all(0.0))?;
            {
                let mut dst = Mat::roi_mut(&mut crop_mask, box_in_crop)?;
                fill.copy_to(&mut dst)?;
            }
            let nonzero = core::count_non_zero(&crop_mask)?;
            if let Some(t) = times.as_deref_mut() {
                t.masking_secs += lap.take();
            }
            if nonzero == 0 {
                continue;
            }
            let image = match self.config.sift_input {
                SiftInput::GreyUnderMask => crop,
                SiftInput::MaskImage => crop_mask.clone(),
            };
            // OpenCV's SIFT doubles its input first; a large crop is given at half resolution,
            // so that SIFT's first octave is the crop's own resolution (see the config field).
            let limit = self.config.sift_full_resolution_max_px;
            let halve = limit > 0 && image.rows().min(image.cols()) > limit;
            let reuse = self.reuse_on() && !halve;
            let unchanged = if reuse { self.find_unchanged(crop_rect, bx, &image)? } else { None };
            let (kps, desc, scale) = if let Some(i) = unchanged {
                let cached = &mut self.cache[i];
                cached.live = true;
                reused_crops += 1;
                let shift = ((cached.crop_rect.x - crop_rect.x) as f32, (cached.crop_rect.y - crop_rect.y) as f32);
                let (kps, desc) = keep_in_mask(&cached.keypoints, &cached.descriptors, shift, &crop_mask)?;
                (kps, desc, (1.0, 1.0))
            } else if reuse {
                // SIFT over the box grown by the margin, kept for later frames, then the keypoints
                // in this frame's mask: the same keypoints as SIFT under the mask (OpenCV applies
                // a mask after detection, and describes each keypoint on its own).
                computed_crops += 1;
                let m = self.config.sift_reuse_box_margin_px.max(0);
                let grown = Rect::new(bx.x - m, bx.y - m, bx.width + 2 * m, bx.height + 2 * m);
                let described = grown & crop_rect;
                let mut rect_mask =
                    Mat::new_rows_cols_with_default(image.rows(), image.cols(), CV_8UC1, core::Scalar::all(0.0))?;
                let in_crop =
                    Rect::new(described.x - crop_rect.x, described.y - crop_rect.y, described.width, described.height);
                Mat::roi_mut(&mut rect_mask, in_crop)?.set_to_def(&core::Scalar::all(255.0))?;
                let mut found = Vector::<KeyPoint>::new();
                let mut desc = Mat::default();
                self.sift.detect_and_compute(&image, &rect_mask, &mut found, &mut desc, false)?;
                let found = found.to_vec();
                let (kps, kept_desc) = keep_in_mask(&found, &desc, (0.0, 0.0), &crop_mask)?;
                let cached =
                    CachedCrop { crop_rect, described, grey: image, keypoints: found, descriptors: desc, live: true };
                self.cache.push(cached);
                (kps, kept_desc, (1.0, 1.0))
            } else {
                computed_crops += 1;
                let (image, sift_mask, sx, sy) = if halve {
                    let size = core::Size::new(image.cols() / 2, image.rows() / 2);
                    let mut small = Mat::default();
                    imgproc::resize(&image, &mut small, size, 0.0, 0.0, imgproc::INTER_AREA)?;
                    let mut small_mask = Mat::default();
                    imgproc::resize(&crop_mask, &mut small_mask, size, 0.0, 0.0, imgproc::INTER_AREA)?;
                    let mut bin = Mat::default();
                    imgproc::threshold(&small_mask, &mut bin, 127.0, 255.0, imgproc::THRESH_BINARY)?;
                    let sx = crop_mask.cols() as f64 / size.width as f64;
                    let sy = crop_mask.rows() as f64 / size.height as f64;
                    (small, bin, sx, sy)
                } else {
                    (image, crop_mask, 1.0, 1.0)
                };
                let mut kps = Vector::<KeyPoint>::new();
                let mut desc = Mat::default();
                self.sift.detect_and_compute(&image, &sift_mask, &mut kps, &mut desc, false)?;
                (kps.to_vec(), desc, (sx, sy))
            };
            let out = (&mut keypoints, &mut rows);
            push_box_keypoints(&self.config, &kps, &desc, scale, crop_rect, box_index, out)?;
            if let Some(t) = times.as_deref_mut() {
                t.sift_secs += lap.take();
            }
        }
        // Crops neither used nor made in this frame are dropped: the cache holds at most the
        // crops of the last frame that had them.
        self.cache.retain(|c| c.live);
        for c in &mut self.cache {
            c.live = false;
        }
        let mut descriptors = Mat::default();
        if !rows.is_empty() {
            core::vconcat(&rows, &mut descriptors)?;
        } else {
            descriptors = Mat::new_rows_cols_with_default(0, 128, CV_32F, core::Scalar::all(0.0))?;
        }
        if let Some(t) = times {
            t.sift_secs += lap.take();
            t.computed_crops += computed_crops;
            t.reused_crops += reused_crops;
        }
        Ok(FrameFeatures { keypoints, descriptors, reused_crops, computed_crops })
    }
}

/// Adds one box's keypoints (crop coordinates, at `scale` crop pixels per SIFT pixel) and their
/// descriptor rows to the frame's lists, strongest first when the per-box limit applies.
fn push_box_keypoints(
    config: &FeatureConfig,
    kps: &[KeyPoint],
    desc: &Mat,
    scale: (f64, f64),
    crop_rect: Rect,
    box_index: usize,
    (keypoints, rows): (&mut Vec<Keypoint>, &mut Vector<Mat>),
) -> Result<()> {
    let (sx, sy) = scale;
    let mut order: Vec<usize> = (0..kps.len()).collect();
    if config.max_keypoints_per_box > 0 && order.len() > config.max_keypoints_per_box {
        order.sort_by(|a, b| kps[*b].response().total_cmp(&kps[*a].response()));
        order.truncate(config.max_keypoints_per_box);
    }
    for i in order {
        let kp = &kps[i];
        // Pixel centres: half-resolution pixel i covers crop pixels sx·i … sx·(i+1).
        keypoints.push(Keypoint {
            x_px: (kp.pt().x as f64 + 0.5) * sx - 0.5 + crop_rect.x as f64,
            y_px: (kp.pt().y as f64 + 0.5) * sy - 0.5 + crop_rect.y as f64,
            size_px: kp.size() as f64 * 0.5 * (sx + sy),
            angle_deg: kp.angle() as f64,
            response: kp.response() as f64,
            box_index,
        });
        rows.push(desc.row(i as i32)?.try_clone()?);
    }
    Ok(())
}
