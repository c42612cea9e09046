//! The tracker's files in a run folder ([`RunLayout`]): `trajectories.csv`
//! (`frame,track_id,x,y,z,vx,vy,vz,n_views,reproj_px`, metres and m/s in the world frame, sorted
//! by frame then track; `n_views` 0 and an empty `reproj_px` mark coasted or bridged frames),
//! `id_switch_candidates.csv` (`frame,track_a,track_b,kind,score,event`, worst event first) and
//! `summary.json`; and a strict reader for 3D point tables (our trajectories and ground truth)
//! whose errors name the file, line and column.

use super::tracker::TrackingResult;
use super::{IdSwitchCandidate, TrackPoint, Trajectory};
use crate::io::{read_text, write_atomic, write_csv};
use crate::project::layout::RunLayout;
use crate::{Error, Result};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// Rows of `trajectories.csv` for `trajectories`, sorted by frame then track.
pub fn trajectory_rows(trajectories: &[Trajectory]) -> Vec<TrajectoryRow> {
    points_by_frame(trajectories).map(|(id, p)| TrajectoryRow::new(id, p)).collect()
}

const TRAJECTORIES_HEADER: &str = "frame,track_id,x,y,z,vx,vy,vz,n_views,reproj_px";

/// Writes `trajectories.csv` for `trajectories` (atomically, row by row: no copy of the table
/// or its text is held in memory); just the header when there are none.
pub fn write_trajectories(path: &Path, trajectories: &[Trajectory]) -> Result<()> {
    crate::io::write_csv_streamed(path, TRAJECTORIES_HEADER, || {
        points_by_frame(trajectories).map(|(id, p)| TrajectoryRow::new(id, p))
    })
}

/// Every point of `trajectories` with its track id, by frame, then track (then the order of
/// `trajectories` and of each one's points: a stable sort's order). Merges the trajectories
/// when each one's frames increase, as the tracker's do; sorts a list of references otherwise.
pub fn points_by_frame(trajectories: &[Trajectory]) -> Box<dyn Iterator<Item = (u64, &TrackPoint)> + '_> {
    use std::cmp::Reverse;
    if !trajectories.iter().all(|t| t.points.windows(2).all(|w| w[0].frame < w[1].frame)) {
        let mut all: Vec<(u64, &TrackPoint)> =
            trajectories.iter().flat_map(|t| t.points.iter().map(move |p| (t.track_id, p))).collect();
        all.sort_by_key(|(id, p)| (p.frame, *id));
        return Box::new(all.into_iter());
    }
    let mut heap: std::collections::BinaryHeap<Reverse<(i64, u64, usize, usize)>> = trajectories
        .iter()
        .enumerate()
        .filter_map(|(i, t)| t.points.first().map(|p| Reverse((p.frame, t.track_id, i, 0))))
        .collect();
    Box::new(std::iter::from_fn(move || {
        let Reverse((_, id, i, k)) = heap.pop()?;
        let points = &trajectories[i].points;
        if let Some(next) = points.get(k + 1) {
            heap.push(Reverse((next.frame, id, i, k + 1)));
        }
        Some((id, &points[k]))
    }))
}

#[derive(Serialize)]
struct Tracks2dRow {
    frame: i64,
    track_id: u64,
    x_px: f64,
    y_px: f64,
}

/// Writes `tracks_2d/<camera>.csv` (`frame,track_id,x_px,y_px`) for each camera: the 3D track
/// points projected into it, those inside the image (row by row, as [`write_trajectories`]).
pub fn write_tracks_2d<'a>(
    run: &RunLayout,
    trajectories: &[Trajectory],
    cameras: impl IntoIterator<Item = &'a crate::geometry::Camera>,
) -> Result<()> {
    for cam in cameras {
        crate::io::write_csv_streamed(&run.tracks_2d(&cam.name), "frame,track_id,x_px,y_px", || {
            points_by_frame(trajectories).filter_map(|(track_id, p)| {
                let q = cam.project(&p.position_m).filter(|q| cam.contains(q))?;
                Some(Tracks2dRow { frame: p.frame, track_id, x_px: q.x, y_px: q.y })
            })
        })?;
    }
    Ok(())
}

/// One row of `trajectories.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRow {
    pub frame: i64,
    pub track_id: u64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
    pub n_views: u32,
    pub reproj_px: Option<f64>,
}

impl TrajectoryRow {
    fn new(track_id: u64, p: &TrackPoint) -> Self {
        TrajectoryRow {
            frame: p.frame,
            track_id,
            x: p.position_m.x,
            y: p.position_m.y,
            z: p.position_m.z,
            vx: p.velocity_m_per_s.x,
            vy: p.velocity_m_per_s.y,
            vz: p.velocity_m_per_s.z,
            n_views: p.n_views,
            reproj_px: p.reproj_px,
        }
    }
}

impl TrackingResult {
    /// Rows of `trajectories.csv`, sorted by frame then track.
    pub fn rows(&self) -> Vec<TrajectoryRow> {
        trajectory_rows(&self.trajectories)
    }

    /// Writes trajectories, ID-switch candidates and the summary into a run folder (atomically);
    /// a run without tracks (too few frames) still gets the trajectories' header.
    pub fn write(&self, run: &RunLayout) -> Result<()> {
        write_trajectories(&run.trajectories, &self.trajectories)?;
        write_switch_candidates(&run.id_switch_candidates, &self.id_switch_candidates)?;
        let json = serde_json::to_vec_pretty(&self.summary)
            .map_err(|e| Error::Write { path: run.summary.clone(), source: std::io::Error::other(e.to_string()) })?;
        write_atomic(&run.summary, &json)
    }
}

/// Writes `id_switch_candidates.csv` (with its header even when empty).
pub fn write_switch_candidates(path: &Path, candidates: &[IdSwitchCandidate]) -> Result<()> {
    if candidates.is_empty() {
        return write_atomic(path, b"frame,track_a,track_b,kind,score,event\n");
    }
    write_csv(path, candidates)
}

/// Reads `id_switch_candidates.csv`.
pub fn read_switch_candidates(path: &Path) -> Result<Vec<IdSwitchCandidate>> {
    crate::io::read_csv(path)
}

/// One row of a 3D point table: our trajectories (`track_id`) or ground truth (`bird_id`).
#[derive(Debug, Clone, PartialEq)]
pub struct PointRecord {
    pub frame: i64,
    pub id: u64,
    pub position_m: Point3<f64>,
    pub velocity_m_per_s: Option<Vector3<f64>>,
    pub n_views: Option<u32>,
    pub reproj_px: Option<f64>,
    /// Ground truth's optional `state` column (e.g. `flying`, `perched`).
    pub state: Option<String>,
    /// 1-based line in the file.
    pub line: u64,
}

/// Reads `trajectories.csv` (see [`read_point_table`]).
pub fn read_trajectories(path: &Path) -> Result<Vec<PointRecord>> {
    read_point_table(path, "track_id")
}

/// Reads a 3D point table with columns `frame,<id_column>,x,y,z` (more are allowed; `vx,vy,vz`,
/// `n_views`, `reproj_px` and `state` are read when present). Refused, naming file and line: an
/// empty file, a missing column, a cell that is not a (finite) number, rows whose frames
/// decrease, and two rows for the same (frame, id).
pub fn read_point_table(path: &Path, id_column: &str) -> Result<Vec<PointRecord>> {
    let text = read_text(path)?;
    parse_point_table(path, &text, id_column)
}

/// As [`read_point_table`] on text already read (`path` names it in errors).
pub fn parse_point_table(path: &Path, text: &str, id_column: &str) -> Result<Vec<PointRecord>> {
    if text.trim().is_empty() {
        return Err(Error::parse(
            path,
            "line 1",
            format!("the file is empty; expected a header frame,{id_column},x,y,z"),
        ));
    }
    let mut reader =
        csv::ReaderBuilder::new().trim(csv::Trim::All).comment(Some(b'#')).flexible(false).from_reader(text.as_bytes());
    let headers = reader.headers().map_err(|e| crate::io::csv_error(path, &e))?.clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let mut required = HashMap::new();
    for name in ["frame", id_column, "x", "y", "z"] {
        match col(name) {
            Some(i) => {
                required.insert(name.to_string(), i);
            }
            None => {
                return Err(Error::parse(
                    path,
                    "line 1",
                    format!(
                        "missing column '{name}' (the header has: {})",
                        headers.iter().collect::<Vec<_>>().join(",")
                    ),
                ))
            }
        }
    }
    let optional = |name: &str| col(name);
    let (vx, vy, vz) = (optional("vx"), optional("vy"), optional("vz"));
    let (n_views_col, reproj_col, state_col) = (optional("n_views"), optional("reproj_px"), optional("state"));
    let mut out: Vec<PointRecord> = Vec::new();
    let mut seen: HashMap<(i64, u64), u64> = HashMap::new();
    for record in reader.records() {
        let record = record.map_err(|e| crate::io::csv_error(path, &e))?;
        let line = record.position().map(|p| p.line()).unwrap_or(0);
        let cell = |i: usize| record.get(i).unwrap_or("");
        let at = |name: &str| format!("line {line}, column '{name}'");
        let float = |i: usize, name: &str| -> Result<f64> {
            let s = cell(i);
            let v: f64 = s.parse().map_err(|_| Error::parse(path, at(name), format!("'{s}' is not a number")))?;
            if !v.is_finite() {
                return Err(Error::parse(path, at(name), format!("'{s}' is not a finite number")));
            }
            Ok(v)
        };
        let int = |i: usize, name: &str| -> Result<i64> {
            let s = cell(i);
            s.parse::<i64>().map_err(|_| Error::parse(path, at(name), format!("'{s}' is not an integer")))
        };
        let frame = int(required["frame"], "frame")?;
        let id_raw = int(required[id_column], id_column)?;
        let id = u64::try_from(id_raw)
            .map_err(|_| Error::parse(path, at(id_column), format!("'{id_raw}' is negative; ids are ≥ 0")))?;
        let position_m =
            Point3::new(float(required["x"], "x")?, float(required["y"], "y")?, float(required["z"], "z")?);
        let velocity_m_per_s = match (vx, vy, vz) {
            (Some(a), Some(b), Some(c)) => Some(Vector3::new(float(a, "vx")?, float(b, "vy")?, float(c, "vz")?)),
            _ => None,
        };
        let n_views = match n_views_col {
            Some(i) => Some(
                cell(i)
                    .parse::<u32>()
                    .map_err(|_| Error::parse(path, at("n_views"), format!("'{}' is not a view count", cell(i))))?,
            ),
            None => None,
        };
        let reproj_px = match reproj_col {
            Some(i) if !cell(i).is_empty() => Some(float(i, "reproj_px")?),
            _ => None,
        };
        let state = state_col.map(|i| cell(i).to_string()).filter(|s| !s.is_empty());
        if let Some(prev) = out.last() {
            if frame < prev.frame {
                return Err(Error::parse(
                    path,
                    format!("line {line}"),
                    format!(
                        "frame {frame} comes after frame {} (line {}); rows must be sorted by frame",
                        prev.frame, prev.line
                    ),
                ));
            }
        }
        if let Some(first) = seen.insert((frame, id), line) {
            return Err(Error::parse(
                path,
                format!("line {line}"),
                format!("a second row for frame {frame}, {id_column} {id} (the first is on line {first})"),
            ));
        }
        out.push(PointRecord { frame, id, position_m, velocity_m_per_s, n_views, reproj_px, state, line });
    }
    if out.is_empty() {
        return Err(Error::parse(path, "line 2", "no rows after the header"));
    }
    Ok(out)
}
