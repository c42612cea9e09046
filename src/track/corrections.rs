//! Hand corrections of a run's identities, as a reviewer makes them on ID-switch candidates:
//! swap two identities from a frame on, merge two tracks, split a track at a frame, delete a
//! segment. They are kept as an ordered list (`RUN/corrections.json`, written atomically) and
//! applied to the engine's trajectories, never editing `trajectories.csv` itself; exporting
//! writes the corrected trajectories to `RUN/trajectories_corrected.csv`. With ground truth,
//! [`evaluate_corrected`] scores the corrected trajectories as the run scored its own.
//!
//! Each correction names track ids as they are after the corrections before it. Which review
//! events the reviewer has looked at ([`ReviewedEvent`]) is kept beside them in
//! `RUN/reviewed.json`.

use super::output::{PointRecord, TrajectoryRow};
use crate::io::{parse_json, read_text, write_atomic, write_csv};
use crate::project::layout::RunLayout;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum Correction {
    /// From `frame` on (inclusive), `track_a`'s points are `track_b`'s and the other way round.
    Swap { frame: i64, track_a: u64, track_b: u64 },
    /// `absorb`'s points become `keep`'s; where both have a point in a frame, `keep`'s stays and
    /// `absorb`'s is dropped.
    Merge { keep: u64, absorb: u64 },
    /// From `frame` on (inclusive), `track`'s points belong to the new track `new_track`.
    Split { track: u64, frame: i64, new_track: u64 },
    /// `track`'s points from `first_frame` to `last_frame` (inclusive) are removed.
    DeleteSegment { track: u64, first_frame: i64, last_frame: i64 },
}

impl Correction {
    /// What it does, for lists and undo labels.
    pub fn label(&self) -> String {
        match self {
            Correction::Swap { frame, track_a, track_b } => {
                format!("swap tracks {track_a} and {track_b} from frame {frame}")
            }
            Correction::Merge { keep, absorb } => format!("merge track {absorb} into {keep}"),
            Correction::Split { track, frame, new_track } => {
                format!("split track {track} at frame {frame} (new track {new_track})")
            }
            Correction::DeleteSegment { track, first_frame, last_frame } => {
                format!("delete track {track} from frame {first_frame} to {last_frame}")
            }
        }
    }
}

/// The corrections file's content.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Corrections {
    /// Schema version of the file.
    pub version: u32,
    pub corrections: Vec<Correction>,
}

/// The schema version this build writes and reads.
pub const CORRECTIONS_VERSION: u32 = 1;

/// `RUN/corrections.json`.
pub fn corrections_path(run: &RunLayout) -> PathBuf {
    run.dir.join("corrections.json")
}

/// `RUN/trajectories_corrected.csv`.
pub fn corrected_trajectories_path(run: &RunLayout) -> PathBuf {
    run.dir.join("trajectories_corrected.csv")
}

/// Reads a run's corrections (none when the file does not exist).
pub fn load_corrections(path: &Path) -> Result<Vec<Correction>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    parse_corrections(path, &read_text(path)?)
}

/// As [`load_corrections`] on text already read (`path` names it in errors).
pub fn parse_corrections(path: &Path, text: &str) -> Result<Vec<Correction>> {
    let file: Corrections = parse_json(path, text)?;
    if file.version > CORRECTIONS_VERSION {
        return Err(Error::NewerSchema {
            path: path.to_path_buf(),
            found: file.version,
            supported: CORRECTIONS_VERSION,
        });
    }
    Ok(file.corrections)
}

/// An ID-switch review event a reviewer has looked at, named by its worst candidate's frame and
/// tracks (the engine's track ids, as `id_switch_candidates.csv` has them); kept per run in
/// `RUN/reviewed.json`, beside the corrections.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ReviewedEvent {
    pub frame: i64,
    pub track_a: u64,
    pub track_b: Option<u64>,
}

/// The reviewed-events file's content.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ReviewedFile {
    /// Schema version of the file.
    pub version: u32,
    pub reviewed: Vec<ReviewedEvent>,
}

/// The schema version of `reviewed.json` this build writes and reads.
pub const REVIEWED_VERSION: u32 = 1;

/// `RUN/reviewed.json`.
pub fn reviewed_path(run: &RunLayout) -> PathBuf {
    run.dir.join("reviewed.json")
}

/// Reads a run's reviewed events (none when the file does not exist).
pub fn load_reviewed(path: &Path) -> Result<std::collections::BTreeSet<ReviewedEvent>> {
    if !path.exists() {
        return Ok(Default::default());
    }
    let file: ReviewedFile = parse_json(path, &read_text(path)?)?;
    if file.version > REVIEWED_VERSION {
        return Err(Error::NewerSchema { path: path.to_path_buf(), found: file.version, supported: REVIEWED_VERSION });
    }
    Ok(file.reviewed.into_iter().collect())
}

/// Writes a run's reviewed events atomically.
pub fn save_reviewed(path: &Path, reviewed: &std::collections::BTreeSet<ReviewedEvent>) -> Result<()> {
    let file = ReviewedFile { version: REVIEWED_VERSION, reviewed: reviewed.iter().copied().collect() };
    let json = serde_json::to_vec_pretty(&file)
        .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
    write_atomic(path, &json)
}

/// Writes a run's corrections atomically.
pub fn save_corrections(path: &Path, corrections: &[Correction]) -> Result<()> {
    let file = Corrections { version: CORRECTIONS_VERSION, corrections: corrections.to_vec() };
    let json = serde_json::to_vec_pretty(&file)
        .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
    write_atomic(path, &json)
}

/// The trajectories with the corrections applied in order, sorted by frame then track.
pub fn apply_corrections(rows: &[TrajectoryRow], corrections: &[Correction]) -> Vec<TrajectoryRow> {
    let mut rows = rows.to_vec();
    for c in corrections {
        match *c {
            Correction::Swap { frame, track_a, track_b } => {
                for r in rows.iter_mut().filter(|r| r.frame >= frame) {
                    if r.track_id == track_a {
                        r.track_id = track_b;
                    } else if r.track_id == track_b {
                        r.track_id = track_a;
                    }
                }
            }
            Correction::Merge { keep, absorb } => {
                let kept: std::collections::BTreeSet<i64> =
                    rows.iter().filter(|r| r.track_id == keep).map(|r| r.frame).collect();
                rows.retain(|r| r.track_id != absorb || !kept.contains(&r.frame));
                for r in rows.iter_mut().filter(|r| r.track_id == absorb) {
                    r.track_id = keep;
                }
            }
            Correction::Split { track, frame, new_track } => {
                for r in rows.iter_mut().filter(|r| r.track_id == track && r.frame >= frame) {
                    r.track_id = new_track;
                }
            }
            Correction::DeleteSegment { track, first_frame, last_frame } => {
                rows.retain(|r| r.track_id != track || r.frame < first_frame || r.frame > last_frame);
            }
        }
    }
    rows.sort_by_key(|r| (r.frame, r.track_id));
    rows
}

/// An id no track of `rows` has, nor any track the corrections create.
pub fn unused_track_id(rows: &[TrajectoryRow], corrections: &[Correction]) -> u64 {
    let created = corrections.iter().filter_map(|c| match c {
        Correction::Split { new_track, .. } => Some(*new_track),
        _ => None,
    });
    let used: std::collections::BTreeSet<u64> = rows.iter().map(|r| r.track_id).chain(created).collect();
    match used.last() {
        None => 1,
        // Above the largest, unless that is u64::MAX (a file may name any id): then the
        // smallest free one (there is always one: fewer ids are used than exist).
        Some(&max) => max.checked_add(1).unwrap_or_else(|| (1..).find(|id| !used.contains(id)).unwrap_or(0)),
    }
}

/// Writes the corrected trajectories (same columns as `trajectories.csv`) atomically; returns
/// the file written.
pub fn export_corrected(run: &RunLayout, rows: &[TrajectoryRow], corrections: &[Correction]) -> Result<PathBuf> {
    let path = corrected_trajectories_path(run);
    let corrected = apply_corrections(rows, corrections);
    if corrected.is_empty() {
        write_atomic(&path, b"frame,track_id,x,y,z,vx,vy,vz,n_views,reproj_px\n")?;
    } else {
        write_csv(&path, &corrected)?;
    }
    Ok(path)
}

/// Trajectory rows as the evaluation reads them (what `read_trajectories` gives for the same
/// rows written to a file; `line` counts from the header's line 1).
pub fn point_records(rows: &[TrajectoryRow]) -> Vec<PointRecord> {
    rows.iter()
        .enumerate()
        .map(|(i, r)| PointRecord {
            frame: r.frame,
            id: r.track_id,
            position_m: nalgebra::Point3::new(r.x, r.y, r.z),
            velocity_m_per_s: Some(nalgebra::Vector3::new(r.vx, r.vy, r.vz)),
            n_views: Some(r.n_views),
            reproj_px: r.reproj_px,
            state: None,
            line: i as u64 + 2,
        })
        .collect()
}

/// The tracking metrics (MOTA, IDF1, HOTA, ...) of the trajectories after the corrections,
/// against ground truth `gt` (limited to the run's frames), with the matching distance
/// `threshold_m` and frame rate the run's own evaluation used; with no corrections this is the
/// run's evaluation.
pub fn evaluate_corrected(
    gt: &[PointRecord],
    rows: &[TrajectoryRow],
    corrections: &[Correction],
    threshold_m: f64,
    fps: f64,
) -> crate::eval::EvalReport {
    let corrected = point_records(&apply_corrections(rows, corrections));
    crate::eval::evaluate_points(gt, &corrected, threshold_m, fps)
}
