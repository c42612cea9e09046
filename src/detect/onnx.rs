//! YOLO detectors exported to ONNX (YOLOv5 `[1, N, 5+C]`, YOLOv8/YOLO11 `[1, 4+C, N]`), run by
//! ONNX Runtime through `ort` with the runtime library loaded at run time: `ORT_DYLIB_PATH` (the
//! full path of `libonnxruntime.so.1.31.1`), else the copy `scripts/setup.sh` puts in
//! `.deps/onnxruntime/` (looked for from the working folder and above the executable).
//!
//! A frame is letterboxed as Ultralytics does (scaled to fit the network input keeping its aspect,
//! centred on grey 114, RGB, 0–1, CHW), the output decoded (score = objectness × class score for
//! YOLOv5, the class score for YOLOv8), filtered by confidence and class, reduced by per-class
//! non-maximum suppression, and mapped back to the frame's pixels. Of several wanted classes a box
//! takes its best-scoring one.

use super::metrics::iou;
use super::run::Detector;
use super::Detection;
use crate::config::{OnnxDetectorConfig, OnnxLayout};
use crate::{Error, Result};
use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use ort::session::Session;
use ort::value::{Tensor, TensorElementType};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The ONNX Runtime version the project sets up (scripts/setup.sh).
pub const RUNTIME_FILE: &str = "libonnxruntime.so.1.31.1";

/// Where the runtime library is looked for, in order.
pub fn runtime_library_candidates() -> Vec<PathBuf> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return vec![PathBuf::from(p)];
    }
    let rel = Path::new(".deps/onnxruntime").join(RUNTIME_FILE);
    let mut out = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        out.push(cwd.join(&rel));
    }
    if let Ok(exe) = std::env::current_exe() {
        out.extend(exe.ancestors().skip(1).take(4).map(|d| d.join(&rel)));
    }
    out
}

static RUNTIME: OnceLock<std::result::Result<ort::environment::Environment, String>> = OnceLock::new();

/// Loads ONNX Runtime once per process and returns its environment.
pub fn runtime() -> Result<ort::environment::Environment> {
    let result = RUNTIME.get_or_init(|| {
        let candidates = runtime_library_candidates();
        let Some(path) = candidates.iter().find(|p| p.is_file()) else {
            let tried: Vec<String> = candidates.iter().map(|p| p.display().to_string()).collect();
            return Err(format!(
                "the ONNX Runtime library was not found (tried {}); run `make setup` (scripts/setup.sh) or set \
                 ORT_DYLIB_PATH to the full path of {RUNTIME_FILE}",
                tried.join(", ")
            ));
        };
        let builder = ort::init_from(path)
            .map_err(|e| format!("cannot load the ONNX Runtime library {}: {e}", path.display()))?;
        builder.with_name("aviary").build().map_err(|e| format!("cannot start ONNX Runtime ({}): {e}", path.display()))
    });
    result.clone().map_err(|m| Error::Usage(m.clone()))
}

/// The output layout a model was found to have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResolvedLayout {
    /// `[1, N, 5+C]`.
    Yolov5 { classes: usize },
    /// `[1, 4+C, N]`.
    Yolov8 { classes: usize },
}

/// Decides the layout of an output of shape `dims` (`-1` = dynamic).
pub fn resolve_layout(dims: &[i64], wanted: OnnxLayout) -> std::result::Result<Option<ResolvedLayout>, String> {
    let unsupported = || {
        format!(
            "output shape {dims:?} is not a supported detection layout (YOLOv5 [1, N, 5+C] or YOLOv8/YOLO11 [1, 4+C, N])"
        )
    };
    if dims.len() != 3 || !(dims[0] >= 1 || dims[0] == -1) {
        return Err(unsupported());
    }
    let (a, b) = (dims[1], dims[2]);
    if a < 0 || b < 0 {
        return Ok(None);
    }
    let layout = match wanted {
        OnnxLayout::Yolov5 => OnnxLayout::Yolov5,
        OnnxLayout::Yolov8 => OnnxLayout::Yolov8,
        OnnxLayout::Auto if a < b => OnnxLayout::Yolov8,
        OnnxLayout::Auto => OnnxLayout::Yolov5,
    };
    match layout {
        OnnxLayout::Yolov5 if b >= 6 && a >= 1 => Ok(Some(ResolvedLayout::Yolov5 { classes: b as usize - 5 })),
        OnnxLayout::Yolov8 if a >= 5 && b >= 1 => Ok(Some(ResolvedLayout::Yolov8 { classes: a as usize - 4 })),
        _ => Err(unsupported()),
    }
}

/// How a frame was fitted into the network input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    pub scale: f64,
    pub pad_left_px: f64,
    pub pad_top_px: f64,
    pub resized_width_px: i32,
    pub resized_height_px: i32,
}

impl Letterbox {
    /// Ultralytics' letterbox of a `width`×`height` frame into `net_w`×`net_h`.
    pub fn new(width: i32, height: i32, net_w: i32, net_h: i32) -> Self {
        let scale = (net_w as f64 / width as f64).min(net_h as f64 / height as f64);
        let rw = ((width as f64 * scale).round() as i32).clamp(1, net_w);
        let rh = ((height as f64 * scale).round() as i32).clamp(1, net_h);
        let dw = (net_w - rw) as f64 / 2.0;
        let dh = (net_h - rh) as f64 / 2.0;
        Self {
            scale,
            pad_left_px: (dw - 0.1).round().max(0.0),
            pad_top_px: (dh - 0.1).round().max(0.0),
            resized_width_px: rw,
            resized_height_px: rh,
        }
    }
}

/// A scored box in network pixels before NMS.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    b: [f64; 4],
    score: f64,
    class: usize,
}

/// Decodes a raw output (`data` in row-major order of `dims`) into boxes in network pixels,
/// filtered by score and class, after per-class NMS, strongest first.
fn decode(data: &[f32], layout: ResolvedLayout, n: usize, config: &OnnxDetectorConfig) -> Vec<Candidate> {
    let (classes, stride_box, stride_field) = match layout {
        ResolvedLayout::Yolov5 { classes } => (classes, 5 + classes, 1),
        ResolvedLayout::Yolov8 { classes } => (classes, 1, n),
    };
    let wanted = |c: usize| config.classes.is_empty() || config.classes.contains(&(c as u32));
    let mut candidates = Vec::new();
    for i in 0..n {
        let at = |field: usize| data[i * stride_box + field * stride_field] as f64;
        let (objectness, first_class) = match layout {
            ResolvedLayout::Yolov5 { .. } => (at(4), 5),
            ResolvedLayout::Yolov8 { .. } => (1.0, 4),
        };
        let best = (0..classes)
            .filter(|&c| wanted(c))
            .map(|c| (c, objectness * at(first_class + c)))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((class, score)) = best else { continue };
        if score.is_nan() || score < config.confidence_threshold {
            continue;
        }
        let (cx, cy, w, h) = (at(0), at(1), at(2), at(3));
        if !(w > 0.0 && h > 0.0) {
            continue;
        }
        candidates.push(Candidate { b: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0], score, class });
    }
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Candidate> = Vec::new();
    for c in candidates {
        if kept.len() >= config.max_detections {
            break;
        }
        if kept.iter().all(|k| k.class != c.class || iou(k.b, c.b) <= config.nms_iou_threshold) {
            kept.push(c);
        }
    }
    kept
}

/// A YOLO model in an ONNX Runtime session.
pub struct OnnxDetector {
    session: Session,
    model: PathBuf,
    config: OnnxDetectorConfig,
    input_name: String,
    net_width_px: i32,
    net_height_px: i32,
    /// Known from the model's declared shape, or found on the first run.
    layout: Option<ResolvedLayout>,
    /// The model's batch dimension is dynamic: several frames run as one batch.
    dynamic_batch: bool,
    fingerprint: String,
}

impl OnnxDetector {
    /// Loads `model` with `config` (its `model` field is ignored; the path is given here).
    pub fn new(model: &Path, config: &OnnxDetectorConfig) -> Result<Self> {
        let bytes = std::fs::read(model).map_err(|source| Error::Read { path: model.to_path_buf(), source })?;
        let env = runtime()?;
        let bad = |m: String| Error::invalid(model, "ONNX model", m);
        let mut builder = Session::builder(&env).map_err(|e| bad(format!("cannot create a session: {e}")))?;
        if config.threads > 0 {
            builder = builder.with_intra_threads(config.threads).map_err(|e| bad(format!("threads: {e}")))?;
        }
        let session = builder
            .commit_from_memory(&bytes)
            .map_err(|e| bad(format!("ONNX Runtime cannot load it (not an ONNX model, or damaged): {e}")))?;
        if session.inputs().len() != 1 || session.outputs().is_empty() {
            return Err(bad(format!(
                "a YOLO model has one image input and a detection output; this one has {} inputs and {} outputs",
                session.inputs().len(),
                session.outputs().len()
            )));
        }
        let input = &session.inputs()[0];
        let in_dims: Vec<i64> = input.dtype().tensor_shape().map(|s| s.to_vec()).unwrap_or_default();
        if input.dtype().tensor_type() != Some(TensorElementType::Float32) {
            return Err(bad(format!("input '{}' must be float32 (export without --half)", input.name())));
        }
        if in_dims.len() != 4 || !(in_dims[0] == 1 || in_dims[0] == -1) || !(in_dims[1] == 3 || in_dims[1] == -1) {
            return Err(bad(format!(
                "input shape {in_dims:?} is not an image batch [1, 3, H, W] or [batch, 3, H, W] (dynamic batch)"
            )));
        }
        let dynamic_batch = in_dims[0] == -1;
        let side = |d: i64| if d > 0 { d as i32 } else { config.input_size_px.max(32) as i32 };
        let (net_h, net_w) = (side(in_dims[2]), side(in_dims[3]));
        let out = &session.outputs()[0];
        let out_dims: Vec<i64> = out.dtype().tensor_shape().map(|s| s.to_vec()).unwrap_or_default();
        let layout =
            resolve_layout(&out_dims, config.layout).map_err(|m| bad(format!("output '{}': {m}", out.name())))?;
        let meta = std::fs::metadata(model).ok();
        let fingerprint = format!(
            "onnx {} ({} bytes, modified {:?}) {}",
            model.display(),
            bytes.len(),
            meta.and_then(|m| m.modified().ok()),
            serde_json::to_string(&OnnxDetectorConfig {
                model: String::new(),
                threads: 0,
                batch_frames: 0,
                ..config.clone()
            })
            .unwrap_or_default()
        );
        Ok(Self {
            input_name: input.name().to_string(),
            session,
            model: model.to_path_buf(),
            config: config.clone(),
            net_width_px: net_w,
            net_height_px: net_h,
            layout,
            dynamic_batch,
            fingerprint,
        })
    }

    /// Whether the model takes several frames in one run (a dynamic batch dimension).
    pub fn batches(&self) -> bool {
        self.dynamic_batch
    }

    /// The network input size, pixels (width, height).
    pub fn input_size_px(&self) -> (i32, i32) {
        (self.net_width_px, self.net_height_px)
    }

    /// The letterboxed frame as a `[1, 3, H, W]` RGB 0–1 tensor's data.
    fn preprocess(&self, image: &Mat, lb: &Letterbox) -> Result<Vec<f32>> {
        let (nw, nh) = (self.net_width_px as usize, self.net_height_px as usize);
        let mut data = vec![114.0f32 / 255.0; 3 * nw * nh];
        let resized;
        let src = if image.cols() == lb.resized_width_px && image.rows() == lb.resized_height_px {
            image
        } else {
            let mut out = Mat::default();
            imgproc::resize(
                image,
                &mut out,
                Size::new(lb.resized_width_px, lb.resized_height_px),
                0.0,
                0.0,
                imgproc::INTER_LINEAR,
            )?;
            resized = out;
            &resized
        };
        let owned;
        let src = if src.is_continuous() {
            src
        } else {
            owned = src.try_clone()?;
            &owned
        };
        let bytes = src.data_bytes()?;
        let (rw, rh) = (lb.resized_width_px as usize, lb.resized_height_px as usize);
        let (left, top) = (lb.pad_left_px as usize, lb.pad_top_px as usize);
        let plane = nw * nh;
        for y in 0..rh {
            let row = &bytes[y * rw * 3..(y + 1) * rw * 3];
            let base = (y + top) * nw + left;
            for x in 0..rw {
                // BGR → RGB planes.
                data[base + x] = row[3 * x + 2] as f32 / 255.0;
                data[plane + base + x] = row[3 * x + 1] as f32 / 255.0;
                data[2 * plane + base + x] = row[3 * x] as f32 / 255.0;
            }
        }
        Ok(data)
    }
    /// Runs `images` (8-bit BGR) as one batch; the boxes of each, in its own pixels.
    fn run_batch(&mut self, images: &[Mat]) -> Result<Vec<Vec<Detection>>> {
        if images.is_empty() {
            return Ok(Vec::new());
        }
        let mut boxes = Vec::with_capacity(images.len());
        let mut data = Vec::new();
        for image in images {
            if image.typ() != opencv::core::CV_8UC3 || image.cols() < 1 || image.rows() < 1 {
                return Err(Error::Usage("the ONNX detector needs a non-empty 8-bit BGR frame".into()));
            }
            let lb = Letterbox::new(image.cols(), image.rows(), self.net_width_px, self.net_height_px);
            data.extend(self.preprocess(image, &lb)?);
            boxes.push((lb, image.cols(), image.rows()));
        }
        let batch = images.len();
        let bad = |m: String| Error::invalid(&self.model, "ONNX model", m);
        let tensor = Tensor::from_array(([batch, 3, self.net_height_px as usize, self.net_width_px as usize], data))
            .map_err(|e| bad(format!("cannot build the input tensor: {e}")))?;
        let name = self.input_name.clone();
        let outputs =
            self.session.run(ort::inputs![name => tensor]).map_err(|e| bad(format!("inference failed: {e}")))?;
        let (shape, raw) =
            outputs[0].try_extract_tensor::<f32>().map_err(|e| bad(format!("output is not a float32 tensor: {e}")))?;
        let dims: Vec<i64> = shape.to_vec();
        let layout = match resolve_layout(&dims, self.config.layout).map_err(bad)? {
            Some(l) => l,
            None => return Err(bad(format!("output shape {dims:?} has a dynamic size after running"))),
        };
        if dims[0] != batch as i64 {
            return Err(bad(format!("output shape {dims:?} does not hold a batch of {batch}")));
        }
        if let Some(expected) = self.layout {
            if expected != layout {
                return Err(bad(format!("output shape {dims:?} differs from the declared layout {expected:?}")));
            }
        }
        let n = match layout {
            ResolvedLayout::Yolov5 { .. } => dims[1] as usize,
            ResolvedLayout::Yolov8 { .. } => dims[2] as usize,
        };
        let per_image = (dims[1] * dims[2]) as usize;
        Ok(boxes
            .into_iter()
            .enumerate()
            .map(|(i, (lb, w, h))| {
                let kept = decode(&raw[i * per_image..(i + 1) * per_image], layout, n, &self.config);
                let (fw, fh) = (w as f64, h as f64);
                let unmap_x = |x: f64| ((x - lb.pad_left_px) / lb.scale).clamp(0.0, fw);
                let unmap_y = |y: f64| ((y - lb.pad_top_px) / lb.scale).clamp(0.0, fh);
                kept.into_iter()
                    .map(|c| Detection {
                        xmin: unmap_x(c.b[0]),
                        ymin: unmap_y(c.b[1]),
                        xmax: unmap_x(c.b[2]),
                        ymax: unmap_y(c.b[3]),
                        confidence: c.score,
                    })
                    .filter(|d| d.xmax > d.xmin && d.ymax > d.ymin)
                    .collect()
            })
            .collect())
    }
}

impl Detector for OnnxDetector {
    fn name(&self) -> &str {
        "onnx"
    }

    fn fingerprint(&self) -> String {
        self.fingerprint.clone()
    }

    fn detect(&mut self, image: &Mat) -> Result<Vec<Detection>> {
        Ok(self.run_batch(std::slice::from_ref(image))?.pop().unwrap_or_default())
    }

    fn batch_size(&self) -> usize {
        if self.dynamic_batch {
            self.config.batch_frames.max(1)
        } else {
            1
        }
    }

    /// With a dynamic batch dimension the frames run as one batch `[B, 3, H, W]`; otherwise
    /// one by one.
    fn detect_batch(&mut self, images: &[Mat]) -> Result<Vec<Vec<Detection>>> {
        if self.dynamic_batch {
            self.run_batch(images)
        } else {
            images.iter().map(|image| self.run_batch(std::slice::from_ref(image)).map(|mut v| v.remove(0))).collect()
        }
    }
}
