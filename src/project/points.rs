//! Clicked image points (landmarks and calibration clicks) and known 3D points.
//!
//! Files (CSV with a header; `#` starts a comment):
//! - image points: `camera,name,x_px,y_px,state` — `state` is `placed` or `skipped` (the user
//!   marked the point as not visible in this view; `x_px`/`y_px` are then empty).
//! - world points: `name,x_m,y_m,z_m`.

use crate::io::{read_csv, read_csv_str, read_text, write_csv};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Whether a point was placed or explicitly skipped in a view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PointState {
    Placed,
    Skipped,
}

/// One camera's click for one named point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImagePoint {
    Placed { x_px: f64, y_px: f64 },
    Skipped,
}

#[derive(Debug, Serialize, Deserialize)]
struct ImagePointRow {
    camera: String,
    name: String,
    x_px: Option<f64>,
    y_px: Option<f64>,
    state: PointState,
}

/// Named image points per camera: `camera → name → point`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImagePoints {
    pub by_camera: BTreeMap<String, BTreeMap<String, ImagePoint>>,
}

impl ImagePoints {
    /// Loads a points file; a missing file is an empty set.
    pub fn load(path: &Path) -> Result<Self> {
        if !path.exists() {
            return Ok(Self::default());
        }
        Self::from_rows(path, read_csv(path)?)
    }

    /// Parses the text of a points file (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        Self::from_rows(path, read_csv_str(path, text)?)
    }

    /// Builds the set from a file's rows (`path` names it in errors).
    fn from_rows(path: &Path, rows: Vec<ImagePointRow>) -> Result<Self> {
        let mut out = Self::default();
        for (i, row) in rows.into_iter().enumerate() {
            let line = format!("line {}", i + 2);
            let point = match row.state {
                PointState::Skipped => ImagePoint::Skipped,
                PointState::Placed => match (row.x_px, row.y_px) {
                    (Some(x), Some(y)) if x.is_finite() && y.is_finite() => ImagePoint::Placed { x_px: x, y_px: y },
                    _ => return Err(Error::parse(path, line, "a placed point needs finite x_px and y_px")),
                },
            };
            let cam = out.by_camera.entry(row.camera.clone()).or_default();
            if cam.insert(row.name.clone(), point).is_some() {
                return Err(Error::parse(
                    path,
                    line,
                    format!("'{}' appears twice for camera '{}'", row.name, row.camera),
                ));
            }
        }
        Ok(out)
    }

    /// As [`ImagePoints::load`], also refusing a row whose camera is not one of `cameras` or,
    /// when `names` is not empty, whose name is not one of `names` (with its line).
    pub fn load_for(path: &Path, cameras: &[String], names: &[String]) -> Result<Self> {
        if !path.exists() {
            return Ok(Self::default());
        }
        Self::parse_for(path, &read_text(path)?, cameras, names)
    }

    /// As [`ImagePoints::load_for`] on text already read (`path` names it in errors).
    pub fn parse_for(path: &Path, text: &str, cameras: &[String], names: &[String]) -> Result<Self> {
        let rows: Vec<ImagePointRow> = read_csv_str(path, text)?;
        for (i, row) in rows.iter().enumerate() {
            let line = format!("line {}", i + 2);
            if !cameras.contains(&row.camera) {
                return Err(Error::parse(
                    path,
                    line,
                    format!("camera '{}' is not in the project (cameras: {})", row.camera, cameras.join(", ")),
                ));
            }
            if !names.is_empty() && !names.contains(&row.name) {
                return Err(Error::parse(
                    path,
                    line,
                    format!("'{}' is not one of the project's names; add it to the project's list first", row.name),
                ));
            }
        }
        Self::from_rows(path, rows)
    }

    /// Writes the points atomically, sorted by camera then name.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut rows = Vec::new();
        for (camera, points) in &self.by_camera {
            for (name, p) in points {
                let (x_px, y_px, state) = match p {
                    ImagePoint::Placed { x_px, y_px } => (Some(*x_px), Some(*y_px), PointState::Placed),
                    ImagePoint::Skipped => (None, None, PointState::Skipped),
                };
                rows.push(ImagePointRow { camera: camera.clone(), name: name.clone(), x_px, y_px, state });
            }
        }
        write_csv(path, &rows)
    }

    /// The placed points of one camera as `(name, x, y)`.
    pub fn placed(&self, camera: &str) -> Vec<(String, f64, f64)> {
        self.by_camera
            .get(camera)
            .map(|m| {
                m.iter()
                    .filter_map(|(n, p)| match p {
                        ImagePoint::Placed { x_px, y_px } => Some((n.clone(), *x_px, *y_px)),
                        ImagePoint::Skipped => None,
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    pub fn set(&mut self, camera: &str, name: &str, point: ImagePoint) {
        self.by_camera.entry(camera.to_string()).or_default().insert(name.to_string(), point);
    }

    pub fn remove(&mut self, camera: &str, name: &str) -> Option<ImagePoint> {
        self.by_camera.get_mut(camera).and_then(|m| m.remove(name))
    }

    pub fn get(&self, camera: &str, name: &str) -> Option<ImagePoint> {
        self.by_camera.get(camera).and_then(|m| m.get(name)).copied()
    }
}

/// A named point with a known world position (a calibration point).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldPoint {
    pub name: String,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
}

impl WorldPoint {
    pub fn position(&self) -> nalgebra::Point3<f64> {
        nalgebra::Point3::new(self.x_m, self.y_m, self.z_m)
    }
}

/// Loads known 3D points; a missing file is an empty list.
pub fn load_world_points(path: &Path) -> Result<Vec<WorldPoint>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    parse_world_points(path, &read_text(path)?)
}

/// As [`load_world_points`] on text already read (`path` names it in errors).
pub fn parse_world_points(path: &Path, text: &str) -> Result<Vec<WorldPoint>> {
    let rows: Vec<WorldPoint> = read_csv_str(path, text)?;
    let mut seen = std::collections::HashSet::new();
    for (i, p) in rows.iter().enumerate() {
        let line = format!("line {}", i + 2);
        if ![p.x_m, p.y_m, p.z_m].iter().all(|v| v.is_finite()) {
            return Err(Error::parse(path, line, format!("'{}' has a non-finite coordinate", p.name)));
        }
        if !seen.insert(p.name.as_str()) {
            return Err(Error::parse(path, line, format!("'{}' appears twice", p.name)));
        }
    }
    Ok(rows)
}

pub fn save_world_points(path: &Path, points: &[WorldPoint]) -> Result<()> {
    write_csv(path, points)
}

/// The eight corners of a box enclosure with its origin at a floor corner (x along the width,
/// y along the length, z up): the calibration preset. The study's enclosures are 2.44 m wide,
/// 4.572 m long and 2.44 m high.
pub fn enclosure_corners(width_m: f64, length_m: f64, height_m: f64) -> Vec<WorldPoint> {
    let mut out = Vec::new();
    for (zname, z) in [("floor", 0.0), ("ceiling", height_m)] {
        for (yname, y) in [("front", 0.0), ("back", length_m)] {
            for (xname, x) in [("left", 0.0), ("right", width_m)] {
                out.push(WorldPoint { name: format!("{zname}-{yname}-{xname}"), x_m: x, y_m: y, z_m: z });
            }
        }
    }
    out
}

/// The real enclosures' dimensions, metres (width, length, height).
pub const ENCLOSURE_DIMENSIONS_M: (f64, f64, f64) = (2.44, 4.572, 2.44);
