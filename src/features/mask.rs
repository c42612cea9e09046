//! The paper's mask: Canny edges inside a detection box, then per image row every pixel between
//! the first and the last edge pixel of that row is switched on ("lateral fill").

use crate::detect::Detection;
use crate::Result;
use opencv::core::{Mat, MatTraitConst, MatTraitConstManual, MatTraitManual, Rect, Scalar, CV_8UC1};
use opencv::imgproc;

/// The integer pixel rectangle of a box clipped to the image; `None` when nothing is left.
pub fn box_rect(det: &Detection, width: i32, height: i32) -> Option<Rect> {
    let x0 = det.xmin.floor().max(0.0) as i32;
    let y0 = det.ymin.floor().max(0.0) as i32;
    let x1 = (det.xmax.ceil() as i32).min(width);
    let y1 = (det.ymax.ceil() as i32).min(height);
    (x1 - x0 >= 2 && y1 - y0 >= 2).then(|| Rect::new(x0, y0, x1 - x0, y1 - y0))
}

/// Canny + lateral fill of a grey box image; returns a 0/255 mask of the same size.
pub fn lateral_fill(box_grey: &Mat, canny_low: f64, canny_high: f64) -> Result<Mat> {
    let mut edges = Mat::default();
    imgproc::canny_def(box_grey, &mut edges, canny_low, canny_high)?;
    let (rows, cols) = (edges.rows(), edges.cols());
    let mut out = Mat::new_rows_cols_with_default(rows, cols, CV_8UC1, Scalar::all(0.0))?;
    let edge_bytes = edges.data_bytes()?;
    let out_bytes = out.data_bytes_mut()?;
    let cols = cols as usize;
    for r in 0..rows as usize {
        let row = &edge_bytes[r * cols..(r + 1) * cols];
        if let (Some(first), Some(last)) = (row.iter().position(|v| *v != 0), row.iter().rposition(|v| *v != 0)) {
            out_bytes[r * cols + first..=r * cols + last].fill(255);
        }
    }
    Ok(out)
}

/// The mask of one box of a grey frame: its clipped rectangle and the 0/255 lateral fill of
/// that rectangle; `None` for a box with nothing left inside the frame.
pub fn box_mask(grey: &Mat, det: &Detection, canny_low: f64, canny_high: f64) -> Result<Option<(Rect, Mat)>> {
    let Some(r) = box_rect(det, grey.cols(), grey.rows()) else { return Ok(None) };
    let crop = Mat::roi(grey, r)?.try_clone()?;
    Ok(Some((r, lateral_fill(&crop, canny_low, canny_high)?)))
}

/// The full-frame binary mask of all boxes of a frame (for display and for the paper's
/// whole-frame variant).
pub fn frame_mask(grey: &Mat, boxes: &[Detection], canny_low: f64, canny_high: f64) -> Result<Mat> {
    let (w, h) = (grey.cols(), grey.rows());
    let mut mask = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0))?;
    for det in boxes {
        let Some((r, fill)) = box_mask(grey, det, canny_low, canny_high)? else { continue };
        let mut dst = Mat::roi_mut(&mut mask, r)?;
        let mut merged = Mat::default();
        opencv::core::bitwise_or_def(&dst.try_clone()?, &fill, &mut merged)?;
        merged.copy_to(&mut dst)?;
    }
    Ok(mask)
}
