//! Inputs of `aviary eval`: MOTChallenge text files for 2D boxes
//! (`frame,id,bb_left,bb_top,bb_width,bb_height,conf[,…]`, commas or whitespace, no header; see
//! TrackEval's MOTChallenge format notes), and 3D point CSVs (our `trajectories.csv`, ground truth
//! `frame,bird_id,x,y,z[,state]`) read by [`crate::track::output::read_point_table`].

use crate::io::read_text;
use crate::{Error, Result};
use std::collections::HashMap;
use std::path::Path;

/// One MOTChallenge line.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxRecord {
    pub frame: i64,
    pub id: u64,
    /// (left, top, width, height), pixels.
    pub bbox: [f64; 4],
    /// Detection confidence; in ground truth a flag (0 = ignore).
    pub conf: f64,
}

/// Reads a MOTChallenge file. `ground_truth`: rows whose flag (`conf`, as an integer) is 0 are
/// dropped, as TrackEval does for MOT15. Errors name the file and line: fewer than 7 values, a
/// value that is not a number, a duplicate (frame, id), an empty file.
pub fn read_mot_boxes(path: &Path, ground_truth: bool) -> Result<Vec<BoxRecord>> {
    let text = read_text(path)?;
    parse_mot_boxes(path, &text, ground_truth)
}

/// As [`read_mot_boxes`] on text already read.
pub fn parse_mot_boxes(path: &Path, text: &str, ground_truth: bool) -> Result<Vec<BoxRecord>> {
    let mut out = Vec::new();
    let mut seen: HashMap<(i64, u64), usize> = HashMap::new();
    let mut any_line = false;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        any_line = true;
        let fields: Vec<&str> =
            trimmed.split(|c: char| c == ',' || c.is_whitespace()).filter(|s| !s.is_empty()).collect();
        if fields.len() < 7 {
            return Err(Error::parse(
                path,
                format!("line {line_no}"),
                format!("expected at least 7 values (frame,id,left,top,width,height,conf), found {}", fields.len()),
            ));
        }
        let num = |k: usize, name: &str| -> Result<f64> {
            let v: f64 = fields[k].parse().map_err(|_| {
                Error::parse(
                    path,
                    format!("line {line_no}, column {}", k + 1),
                    format!("{name} '{}' is not a number", fields[k]),
                )
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(Error::parse(path, format!("line {line_no}, column {}", k + 1), format!("{name} is not finite")))
            }
        };
        let frame = num(0, "frame")?;
        let id = num(1, "id")?;
        if frame.fract() != 0.0 || id.fract() != 0.0 || id < 0.0 {
            return Err(Error::parse(path, format!("line {line_no}"), "frame and id must be whole numbers (id ≥ 0)"));
        }
        let rec = BoxRecord {
            frame: frame as i64,
            id: id as u64,
            bbox: [num(2, "bb_left")?, num(3, "bb_top")?, num(4, "bb_width")?, num(5, "bb_height")?],
            conf: num(6, "conf")?,
        };
        if rec.bbox[2] < 0.0 || rec.bbox[3] < 0.0 {
            return Err(Error::parse(
                path,
                format!("line {line_no}"),
                format!("a box with negative size ({} × {}); width and height must be ≥ 0", rec.bbox[2], rec.bbox[3]),
            ));
        }
        if let Some(first) = seen.insert((rec.frame, rec.id), line_no) {
            return Err(Error::parse(
                path,
                format!("line {line_no}"),
                format!("a second box for frame {}, id {} (the first is on line {first})", rec.frame, rec.id),
            ));
        }
        if ground_truth && rec.conf.trunc() == 0.0 {
            continue;
        }
        out.push(rec);
    }
    if !any_line {
        return Err(Error::parse(path, "line 1", "the file is empty"));
    }
    Ok(out)
}

/// Guesses whether a file is MOTChallenge boxes (first data line: numbers only) or a point CSV
/// (a header naming `frame`).
pub fn looks_like_boxes(text: &str) -> bool {
    let first = text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#')).unwrap_or("");
    first.split(|c: char| c == ',' || c.is_whitespace()).filter(|s| !s.is_empty()).all(|s| s.parse::<f64>().is_ok())
}
