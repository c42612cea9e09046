//! Importers of detections written by other tools, each into a [`DetectionTable`] (0-based frames,
//! pixel boxes): YOLOv5 `detect.py --save-csv` CSVs, YOLO txt label folders (one file per frame,
//! normalised `class cx cy w h [conf]`), MOTChallenge `det.txt` files and the project's own CSV.
//! Every malformed row is an error naming the file and its line; nothing is silently dropped
//! except what an option asks to filter (labels, classes).

use super::{Detection, DetectionTable};
use crate::io::{read_csv_str, read_text};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The formats [`import`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ImportFormat {
    /// The project's own `frame,xmin,ymin,xmax,ymax,confidence` CSV (0-based frames).
    Aviary,
    /// YOLOv5 `detect.py --save-csv`: `Frame,Path,Extra,Label,Confidence,xmin,ymin,xmax,ymax`, frames from 1.
    Yolov5Csv,
    /// A folder of YOLO txt label files, one per frame (needs the image size).
    YoloTxt,
    /// MOTChallenge `det.txt`: `frame,id,bb_left,bb_top,bb_width,bb_height,conf,…`, 1-based.
    Mot,
}

impl ImportFormat {
    /// Guesses the format of `path`: a folder is YOLO txt; a CSV whose header starts with
    /// `Frame,Path` is YOLOv5; one whose header names `frame` is ours; numbers only is MOT.
    pub fn guess(path: &Path) -> Result<Self> {
        if path.is_dir() {
            return Ok(Self::YoloTxt);
        }
        Self::guess_text(path, &read_text(path)?)
    }

    /// As [`ImportFormat::guess`] for a file's text (`path` names it in errors).
    pub fn guess_text(path: &Path, text: &str) -> Result<Self> {
        let first = text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#')).unwrap_or("");
        let lower = first.to_ascii_lowercase();
        if lower.starts_with("frame,path") {
            Ok(Self::Yolov5Csv)
        } else if lower.starts_with("frame,") {
            Ok(Self::Aviary)
        } else if first.split([',', ' ', '\t']).filter(|s| !s.is_empty()).all(|s| s.parse::<f64>().is_ok()) {
            Ok(Self::Mot)
        } else {
            Err(Error::parse(path, "line 1", "cannot tell the detection format from this line; name it with --format"))
        }
    }
}

/// What an import needs besides the file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImportOptions {
    /// YOLOv5 CSV: keep only these labels (empty: keep all — the base COCO model labels small
    /// birds with many wrong classes).
    pub labels: Vec<String>,
    /// YOLO txt: keep only these class ids (empty: keep all).
    pub classes: Vec<u32>,
    /// YOLO txt: the frames' size, pixels (normalised coordinates are fractions of it).
    pub image_size_px: Option<(u32, u32)>,
    /// YOLO txt: the number in the file name of frame 0 (Ultralytics numbers a video's frames
    /// from 1, an exported image folder usually from 0).
    pub first_frame_number: u64,
}

/// Imports `path` in `format`.
pub fn import(path: &Path, format: ImportFormat, options: &ImportOptions) -> Result<DetectionTable> {
    match format {
        ImportFormat::Aviary => DetectionTable::load(path),
        ImportFormat::Yolov5Csv => import_yolov5_csv(path, &options.labels),
        ImportFormat::YoloTxt => {
            let (w, h) = options.image_size_px.ok_or_else(|| {
                Error::Usage(format!(
                    "YOLO txt labels are normalised: the image size is needed to import {}",
                    path.display()
                ))
            })?;
            import_yolo_txt_dir(path, w, h, options.first_frame_number, &options.classes)
        }
        ImportFormat::Mot => import_mot_det(path),
    }
}

fn check_box(path: &Path, line: &str, d: &Detection) -> Result<()> {
    if ![d.xmin, d.ymin, d.xmax, d.ymax, d.confidence].iter().all(|v| v.is_finite()) {
        return Err(Error::parse(path, line, "non-finite coordinate or confidence"));
    }
    if d.xmax <= d.xmin || d.ymax <= d.ymin {
        return Err(Error::parse(
            path,
            line,
            format!("empty box: xmax {} ≤ xmin {} or ymax {} ≤ ymin {}", d.xmax, d.xmin, d.ymax, d.ymin),
        ));
    }
    Ok(())
}

/// Imports YOLOv5 `detect.py --save-csv` output (`Frame,Path,Extra,Label,Confidence,xmin,ymin,xmax,ymax`,
/// frames counted from 1). `labels` keeps only those labels (empty: keep all — the base COCO model
/// labels small birds with many wrong classes).
pub fn import_yolov5_csv(path: &Path, labels: &[String]) -> Result<DetectionTable> {
    parse_yolov5_csv(path, &read_text(path)?, labels)
}

/// As [`import_yolov5_csv`] on text already read (`path` names it in errors).
pub fn parse_yolov5_csv(path: &Path, text: &str, labels: &[String]) -> Result<DetectionTable> {
    #[derive(Deserialize)]
    #[serde(rename_all = "PascalCase")]
    struct YoloRow {
        frame: usize,
        #[allow(dead_code)]
        path: String,
        #[allow(dead_code)]
        extra: String,
        label: String,
        confidence: f64,
        #[serde(rename = "xmin")]
        xmin: f64,
        #[serde(rename = "ymin")]
        ymin: f64,
        #[serde(rename = "xmax")]
        xmax: f64,
        #[serde(rename = "ymax")]
        ymax: f64,
    }
    let rows: Vec<YoloRow> = read_csv_str(path, text)?;
    let mut frames: BTreeMap<usize, Vec<Detection>> = BTreeMap::new();
    for (i, r) in rows.into_iter().enumerate() {
        let line = format!("line {}", i + 2);
        if r.frame == 0 {
            return Err(Error::parse(path, line, "YOLOv5 frames count from 1; found frame 0"));
        }
        if !labels.is_empty() && !labels.contains(&r.label) {
            continue;
        }
        let d = Detection { xmin: r.xmin, ymin: r.ymin, xmax: r.xmax, ymax: r.ymax, confidence: r.confidence };
        check_box(path, &line, &d)?;
        frames.entry(r.frame - 1).or_default().push(d);
    }
    Ok(DetectionTable { frames })
}

/// Trailing digits of a file stem (`video_12` → 12).
fn trailing_number(stem: &str) -> Option<u64> {
    let start = stem.char_indices().rev().take_while(|(_, c)| c.is_ascii_digit()).last()?.0;
    stem[start..].parse().ok()
}

/// Imports a folder of YOLO txt label files: one `*.txt` per frame whose name ends in the frame
/// number (`000012.txt`, `video_12.txt`), lines `class cx cy w h [conf]` normalised to the image
/// size (`width_px` × `height_px`); a frame without a file has no boxes; a missing confidence
/// is one. Frame = file number − `first_frame_number`. Files without a number (`classes.txt`)
/// are skipped. `classes` keeps only those class ids (empty: all).
pub fn import_yolo_txt_dir(
    dir: &Path,
    width_px: u32,
    height_px: u32,
    first_frame_number: u64,
    classes: &[u32],
) -> Result<DetectionTable> {
    if width_px == 0 || height_px == 0 {
        return Err(Error::Usage(format!("the image size for {} must be positive", dir.display())));
    }
    let entries = std::fs::read_dir(dir).map_err(|source| Error::Read { path: dir.to_path_buf(), source })?;
    let mut files: BTreeMap<u64, PathBuf> = BTreeMap::new();
    for entry in entries {
        let path = entry.map_err(|source| Error::Read { path: dir.to_path_buf(), source })?.path();
        if path.extension().is_none_or(|e| !e.eq_ignore_ascii_case("txt")) {
            continue;
        }
        let Some(n) = path.file_stem().and_then(|s| s.to_str()).and_then(trailing_number) else { continue };
        if let Some(other) = files.insert(n, path.clone()) {
            return Err(Error::invalid(
                dir,
                "file names",
                format!("two label files for frame number {n}: {} and {}", other.display(), path.display()),
            ));
        }
    }
    if files.is_empty() {
        return Err(Error::invalid(dir, "label files", "no numbered *.txt label file in the folder"));
    }
    let mut table = DetectionTable::default();
    for (n, path) in files {
        let frame = n.checked_sub(first_frame_number).ok_or_else(|| {
            Error::invalid(
                &path,
                "file name",
                format!("frame number {n} is before the first frame number {first_frame_number}"),
            )
        })? as usize;
        let text = read_text(&path)?;
        let mut boxes = parse_yolo_txt(&path, &text, width_px as f64, height_px as f64, classes)?;
        if !boxes.is_empty() {
            table.frames.entry(frame).or_default().append(&mut boxes);
        }
    }
    Ok(table)
}

/// Parses one YOLO txt label file (see [`import_yolo_txt_dir`]).
pub fn parse_yolo_txt(
    path: &Path,
    text: &str,
    width_px: f64,
    height_px: f64,
    classes: &[u32],
) -> Result<Vec<Detection>> {
    // Ultralytics writes 6-decimal fractions; allow their rounding past the image edge.
    const EDGE_TOLERANCE: f64 = 1e-3;
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = format!("line {}", i + 1);
        let fields: Vec<&str> = raw.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() != 5 && fields.len() != 6 {
            return Err(Error::parse(
                path,
                line,
                format!("expected 5 or 6 values (class cx cy w h [conf]), found {}", fields.len()),
            ));
        }
        let class: u32 = fields[0]
            .parse()
            .map_err(|_| Error::parse(path, &line, format!("class '{}' is not a whole number ≥ 0", fields[0])))?;
        let mut v = [0.0f64; 5];
        let names = ["cx", "cy", "w", "h", "conf"];
        for (k, field) in fields[1..].iter().enumerate() {
            v[k] =
                field.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                    Error::parse(path, &line, format!("{} '{field}' is not a finite number", names[k]))
                })?;
        }
        let [cx, cy, w, h, _] = v;
        let confidence = if fields.len() == 6 { v[4] } else { 1.0 };
        let in_unit = |x: f64| (-EDGE_TOLERANCE..=1.0 + EDGE_TOLERANCE).contains(&x);
        if !(in_unit(cx) && in_unit(cy) && w > 0.0 && h > 0.0 && in_unit(w) && in_unit(h)) {
            return Err(Error::parse(
                path,
                line,
                format!("coordinates must be fractions of the image (0–1, w and h > 0): {cx} {cy} {w} {h}"),
            ));
        }
        if !(0.0..=1.0).contains(&confidence) {
            return Err(Error::parse(path, line, format!("confidence {confidence} is outside 0–1")));
        }
        if !classes.is_empty() && !classes.contains(&class) {
            continue;
        }
        out.push(Detection {
            xmin: (cx - w / 2.0) * width_px,
            ymin: (cy - h / 2.0) * height_px,
            xmax: (cx + w / 2.0) * width_px,
            ymax: (cy + h / 2.0) * height_px,
            confidence,
        });
    }
    Ok(out)
}

/// Imports a MOTChallenge detection file: `frame,id,bb_left,bb_top,bb_width,bb_height,conf[,x,y,z]`
/// (commas or whitespace, no header; `id` is −1 in `det.txt` and ignored). Frames and pixel
/// coordinates are 1-based there: frame 1 becomes 0 and (1, 1), the top-left pixel, becomes
/// (0, 0). `conf` is kept as written (detectors' scores are not always in 0–1).
pub fn import_mot_det(path: &Path) -> Result<DetectionTable> {
    let text = read_text(path)?;
    parse_mot_det(path, &text)
}

/// As [`import_mot_det`] on text already read.
pub fn parse_mot_det(path: &Path, text: &str) -> Result<DetectionTable> {
    let mut table = DetectionTable::default();
    for (i, raw) in text.lines().enumerate() {
        let line = format!("line {}", i + 1);
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> =
            trimmed.split(|c: char| c == ',' || c.is_whitespace()).filter(|s| !s.is_empty()).collect();
        if fields.len() < 7 {
            return Err(Error::parse(
                path,
                line,
                format!("expected at least 7 values (frame,id,left,top,width,height,conf), found {}", fields.len()),
            ));
        }
        let names = ["frame", "id", "bb_left", "bb_top", "bb_width", "bb_height", "conf"];
        let mut v = [0.0f64; 7];
        for k in 0..7 {
            v[k] = fields[k].parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                Error::parse(
                    path,
                    format!("{line}, column {}", k + 1),
                    format!("{} '{}' is not a number", names[k], fields[k]),
                )
            })?;
        }
        let [frame, _id, left, top, width, height, conf] = v;
        if frame < 1.0 || frame.fract() != 0.0 {
            return Err(Error::parse(
                path,
                line,
                format!("frame {frame} must be a whole number ≥ 1 (MOT counts from 1)"),
            ));
        }
        let d = Detection {
            xmin: left - 1.0,
            ymin: top - 1.0,
            xmax: left - 1.0 + width,
            ymax: top - 1.0 + height,
            confidence: conf,
        };
        check_box(path, &line, &d)?;
        table.frames.entry(frame as usize - 1).or_default().push(d);
    }
    Ok(table)
}
