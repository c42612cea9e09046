//! Intrinsics from chessboard views: findChessboardCorners + cornerSubPix + calibrateCamera,
//! with the parameters of OpenCV's own calibration sample.

use crate::config::CalibrationConfig;
use crate::geometry::{Camera, LensModel};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use opencv::core::{Mat, MatTraitConst, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::{calib3d, imgcodecs, imgproc};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A chessboard: inner corners per row and column, and the square size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chessboard {
    /// Inner corners along a row (OpenCV's `patternSize.width`).
    pub cols: usize,
    /// Inner corners along a column.
    pub rows: usize,
    pub square_m: f64,
}

impl Chessboard {
    /// Parses "9x6".
    pub fn parse(pattern: &str, square_m: f64) -> Result<Self> {
        let parts: Vec<_> = pattern.split(['x', 'X', '×']).collect();
        let bad = || Error::Usage(format!("--pattern '{pattern}' must be COLSxROWS of inner corners, such as 9x6"));
        if parts.len() != 2 {
            return Err(bad());
        }
        let cols: usize = parts[0].trim().parse().map_err(|_| bad())?;
        let rows: usize = parts[1].trim().parse().map_err(|_| bad())?;
        if cols < 2 || rows < 2 {
            return Err(bad());
        }
        if !(square_m.is_finite() && square_m > 0.0) {
            return Err(Error::Usage(format!("--square {square_m} must be a positive size in metres")));
        }
        Ok(Self { cols, rows, square_m })
    }

    /// Board coordinates of the inner corners, row by row: (col·s, row·s, 0).
    pub fn object_points(&self) -> Vec<[f64; 3]> {
        let mut out = Vec::with_capacity(self.cols * self.rows);
        for r in 0..self.rows {
            for c in 0..self.cols {
                out.push([c as f64 * self.square_m, r as f64 * self.square_m, 0.0]);
            }
        }
        out
    }
}

/// The corners of one view.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewCorners {
    pub label: String,
    pub object_points: Vec<[f64; 3]>,
    pub image_points: Vec<[f64; 2]>,
}

/// The boards found in a set of images or frames.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectedCorners {
    pub views: Vec<ViewCorners>,
    /// (width, height) of the images, pixels.
    pub image_size: (u32, u32),
    /// Labels of the images or frames without a board.
    pub missing: Vec<String>,
}

/// Result of calibrateCamera.
#[derive(Debug, Clone, Serialize)]
pub struct IntrinsicsResult {
    /// RMS reprojection error over all corners, pixels (as calibrateCamera returns it).
    pub rms_px: f64,
    pub k: [[f64; 3]; 3],
    /// k1, k2, p1, p2, k3.
    pub dist: Vec<f64>,
    pub width: u32,
    pub height: u32,
    pub views_used: Vec<String>,
    pub views_rejected: Vec<String>,
    pub per_view_rms_px: Vec<f64>,
    pub rvecs: Vec<[f64; 3]>,
    pub tvecs: Vec<[f64; 3]>,
}

impl IntrinsicsResult {
    pub fn camera(&self, name: &str) -> Camera {
        let mut cam = Camera::new(name, self.width, self.height, Matrix3::from_fn(|r, c| self.k[r][c]));
        cam.dist = self.dist.clone();
        cam.model = LensModel::Standard;
        cam
    }
}

/// Finds the chessboard in a grey image and refines the corners to sub-pixel accuracy.
pub fn find_corners(gray: &Mat, board: &Chessboard, config: &CalibrationConfig) -> Result<Option<Vec<[f64; 2]>>> {
    let mut corners = Vector::<Point2f>::new();
    let size = Size::new(board.cols as i32, board.rows as i32);
    let flags = calib3d::CALIB_CB_ADAPTIVE_THRESH | calib3d::CALIB_CB_NORMALIZE_IMAGE;
    if !calib3d::find_chessboard_corners(gray, size, &mut corners, flags)? {
        return Ok(None);
    }
    let w = config.subpix_half_window_px;
    let criteria = TermCriteria::new(
        TermCriteria_Type::EPS as i32 + TermCriteria_Type::COUNT as i32,
        config.subpix_max_iterations,
        config.subpix_epsilon_px,
    )?;
    imgproc::corner_sub_pix(gray, &mut corners, Size::new(w, w), Size::new(-1, -1), criteria)?;
    Ok(Some(corners.iter().map(|p| [p.x as f64, p.y as f64]).collect()))
}

fn to_gray(image: &Mat) -> Result<Mat> {
    if image.channels() == 1 {
        return Ok(image.clone());
    }
    let mut gray = Mat::default();
    imgproc::cvt_color_def(image, &mut gray, imgproc::COLOR_BGR2GRAY)?;
    Ok(gray)
}

/// Detects the board in every image of a folder (sorted by name). Returns the corners found, the
/// image size, and the names of images without a board.
pub fn corners_from_images(dir: &Path, board: &Chessboard, config: &CalibrationConfig) -> Result<DetectedCorners> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| Error::Read { path: dir.to_path_buf(), source })?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                ["jpg", "jpeg", "png", "bmp", "tif", "tiff"].contains(&e.to_ascii_lowercase().as_str())
            })
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::Calibration(format!("no JPG/PNG images in {}", dir.display())));
    }
    let mut views = Vec::new();
    let mut missing = Vec::new();
    let mut size: Option<(u32, u32)> = None;
    for file in &files {
        let image = imgcodecs::imread(file, imgcodecs::IMREAD_GRAYSCALE)?;
        let label = file.file_name().unwrap_or_default().to_string_lossy().to_string();
        if image.empty() {
            return Err(Error::video(file, "cannot be decoded as an image"));
        }
        let this_size = (image.cols() as u32, image.rows() as u32);
        match size {
            None => size = Some(this_size),
            Some(s) if s != this_size => {
                return Err(Error::Calibration(format!(
                    "{} is {}×{} but the first image is {}×{}; calibrate one camera at a time",
                    file.display(),
                    this_size.0,
                    this_size.1,
                    s.0,
                    s.1
                )))
            }
            _ => {}
        }
        match find_corners(&image, board, config)? {
            Some(c) => views.push(ViewCorners { label, object_points: board.object_points(), image_points: c }),
            None => missing.push(label),
        }
    }
    Ok(DetectedCorners { views, image_size: size.unwrap_or((0, 0)), missing })
}

/// Detects the board in up to `config.video_max_frames` frames spread over `frames` of a video.
pub fn corners_from_video(
    path: &Path,
    frames: Option<std::ops::Range<usize>>,
    board: &Chessboard,
    config: &CalibrationConfig,
    progress: &dyn Fn(usize, usize),
) -> Result<DetectedCorners> {
    let mut source = crate::video::open_source(path)?;
    let info = source.info().clone();
    let range = frames.unwrap_or(0..info.frame_count);
    let range = range.start.min(info.frame_count)..range.end.min(info.frame_count);
    if range.is_empty() {
        return Err(Error::Calibration(format!("no frames to use in {}", path.display())));
    }
    let n = config.video_max_frames.max(1).min(range.len());
    let picks: Vec<usize> = (0..n).map(|i| range.start + i * range.len() / n).collect();
    let mut views = Vec::new();
    let mut missing = Vec::new();
    for (i, &f) in picks.iter().enumerate() {
        progress(i, picks.len());
        let frame = source.read(f)?;
        let gray = to_gray(&frame)?;
        match find_corners(&gray, board, config)? {
            Some(c) => views.push(ViewCorners {
                label: format!("frame {f}"),
                object_points: board.object_points(),
                image_points: c,
            }),
            None => missing.push(format!("frame {f}")),
        }
    }
    Ok(DetectedCorners { views, image_size: (info.width, info.height), missing })
}

fn mat_to_vec3(m: &Mat) -> Result<[f64; 3]> {
    Ok([*m.at::<f64>(0)?, *m.at::<f64>(1)?, *m.at::<f64>(2)?])
}

/// Runs calibrateCamera (flags 0: full K, k1 k2 p1 p2 k3) on the views' corners.
pub fn calibrate(views: &[ViewCorners], size: (u32, u32), rejected: Vec<String>) -> Result<IntrinsicsResult> {
    if views.is_empty() {
        return Err(Error::Calibration(format!(
            "the chessboard was not found in any image ({} tried); check --pattern (inner corners, e.g. 9x6) and the lighting",
            rejected.len()
        )));
    }
    if views.len() < 3 {
        return Err(Error::Calibration(format!(
            "the chessboard was found in only {} view(s); at least 3 views at different angles are needed",
            views.len()
        )));
    }
    let mut object_points = Vector::<Vector<Point3f>>::new();
    let mut image_points = Vector::<Vector<Point2f>>::new();
    for v in views {
        object_points
            .push(v.object_points.iter().map(|p| Point3f::new(p[0] as f32, p[1] as f32, p[2] as f32)).collect());
        image_points.push(v.image_points.iter().map(|p| Point2f::new(p[0] as f32, p[1] as f32)).collect());
    }
    let mut k = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let criteria =
        TermCriteria::new(TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32, 30, f64::EPSILON)?;
    let rms = calib3d::calibrate_camera(
        &object_points,
        &image_points,
        Size::new(size.0 as i32, size.1 as i32),
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        0,
        criteria,
    )?;
    let mut km = [[0.0; 3]; 3];
    for (r, row) in km.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = *k.at_2d::<f64>(r as i32, c as i32)?;
        }
    }
    let dist_v: Vec<f64> =
        (0..dist.total() as i32).map(|i| dist.at::<f64>(i).copied()).collect::<opencv::Result<_>>()?;
    let rv: Vec<[f64; 3]> = rvecs.iter().map(|m| mat_to_vec3(&m)).collect::<Result<_>>()?;
    let tv: Vec<[f64; 3]> = tvecs.iter().map(|m| mat_to_vec3(&m)).collect::<Result<_>>()?;
    let mut result = IntrinsicsResult {
        rms_px: rms,
        k: km,
        dist: dist_v,
        width: size.0,
        height: size.1,
        views_used: views.iter().map(|v| v.label.clone()).collect(),
        views_rejected: rejected,
        per_view_rms_px: Vec::new(),
        rvecs: rv,
        tvecs: tv,
    };
    let camera = result.camera("calibration");
    result.per_view_rms_px = views
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut cam = camera.clone();
            cam.rvec = Vector3::from(result.rvecs[i]);
            cam.tvec = Vector3::from(result.tvecs[i]);
            let sum: f64 = v
                .object_points
                .iter()
                .zip(&v.image_points)
                .map(|(o, p)| {
                    let q =
                        cam.project(&nalgebra::Point3::from(*o)).unwrap_or(nalgebra::Point2::new(f64::INFINITY, 0.0));
                    (q.x - p[0]).powi(2) + (q.y - p[1]).powi(2)
                })
                .sum();
            (sum / v.object_points.len() as f64).sqrt()
        })
        .collect();
    Ok(result)
}

/// Reads a corner CSV (`idx,obj_x_m,obj_y_m,obj_z_m,u_px,v_px`), as written by `aviary calibrate
/// intrinsics --save-corners`.
pub fn read_corner_csv(path: &Path) -> Result<ViewCorners> {
    #[derive(serde::Deserialize)]
    struct Row {
        #[allow(dead_code)]
        idx: usize,
        obj_x_m: f64,
        obj_y_m: f64,
        obj_z_m: f64,
        u_px: f64,
        v_px: f64,
    }
    let rows: Vec<Row> = crate::io::read_csv(path)?;
    if rows.is_empty() {
        return Err(Error::parse(path, "line 2", "no corners"));
    }
    Ok(ViewCorners {
        label: path.file_stem().unwrap_or_default().to_string_lossy().to_string(),
        object_points: rows.iter().map(|r| [r.obj_x_m, r.obj_y_m, r.obj_z_m]).collect(),
        image_points: rows.iter().map(|r| [r.u_px, r.v_px]).collect(),
    })
}
