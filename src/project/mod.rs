//! A project is a folder: `project.toml` (cameras, landmark names, parameters) plus files for
//! landmarks, calibration, detections and run results. Every write is atomic; a project written
//! by a newer schema is refused, never rewritten.

pub mod layout;
pub mod points;

use crate::config::EngineConfig;
use crate::io::{parse_toml, read_text, write_atomic};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use layout::ProjectLayout;
pub use points::{ImagePoint, ImagePoints, PointState, WorldPoint};

/// The schema version this build writes and the newest it reads.
pub const SCHEMA_VERSION: u32 = 1;

/// File name of the project description inside a project folder.
pub const PROJECT_FILE: &str = "project.toml";

/// One camera of the project.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Unique name (used in file names and results).
    pub name: String,
    /// A video file (MP4/MOV…), a folder of JPG/PNG frames, or a printf-style frame pattern
    /// such as `frames/cam1/%06d.jpg`; relative paths resolve from the project folder.
    pub source: String,
    /// Synchronisation: this camera's frame index = project frame index + `frame_offset`.
    #[serde(default)]
    pub frame_offset: i64,
    /// Frames per second the source is expected to have.
    pub fps: f64,
    /// Expected image width, pixels.
    pub width: u32,
    /// Expected image height, pixels.
    pub height: u32,
    /// Whether runs use this camera (default true). A camera not calibrated yet, or without a
    /// detector's boxes, can stay in the project (its landmarks, its calibration clicks) and out
    /// of runs.
    #[serde(default = "in_runs_default", skip_serializing_if = "is_in_runs_default")]
    pub in_runs: bool,
}

fn in_runs_default() -> bool {
    true
}

fn is_in_runs_default(v: &bool) -> bool {
    *v
}

/// Relative paths of the project's files (defaults are the standard layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProjectFiles {
    pub landmarks: String,
    pub calibration: String,
    pub calibration_points: String,
    pub calibration_clicks: String,
    pub detections_dir: String,
    pub runs_dir: String,
}

impl Default for ProjectFiles {
    fn default() -> Self {
        Self {
            landmarks: "landmarks.csv".into(),
            calibration: "calibration.json".into(),
            calibration_points: "calibration_points.csv".into(),
            calibration_clicks: "calibration_clicks.csv".into(),
            detections_dir: "detections".into(),
            runs_dir: "runs".into(),
        }
    }
}

/// The content of `project.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectSpec {
    pub schema_version: u32,
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub cameras: Vec<CameraSpec>,
    /// The global landmark names, shared by every view (the paper's "left-bottom1" …).
    #[serde(default)]
    pub landmark_names: Vec<String>,
    #[serde(default)]
    pub files: ProjectFiles,
    #[serde(default)]
    pub params: EngineConfig,
    /// The detector that makes the boxes (`aviary detect`).
    #[serde(default)]
    pub detector: crate::config::DetectorConfig,
}

impl ProjectSpec {
    pub fn new(name: &str) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            name: name.to_string(),
            cameras: Vec::new(),
            landmark_names: Vec::new(),
            files: ProjectFiles::default(),
            params: EngineConfig::default(),
            detector: Default::default(),
        }
    }
}

/// An opened project: its folder and its description.
#[derive(Debug, Clone, PartialEq)]
pub struct Project {
    pub root: PathBuf,
    pub spec: ProjectSpec,
}

#[derive(Deserialize)]
struct VersionProbe {
    schema_version: Option<toml::Value>,
}

impl Project {
    /// Creates a new, empty project folder (refuses to overwrite an existing project).
    pub fn create(root: &Path, name: &str) -> Result<Self> {
        let file = root.join(PROJECT_FILE);
        if file.exists() {
            return Err(Error::Usage(format!("a project already exists at {}", file.display())));
        }
        let project = Self { root: root.to_path_buf(), spec: ProjectSpec::new(name) };
        project.save()?;
        Ok(project)
    }

    /// Opens `root/project.toml` (or `root` itself when it names the file).
    pub fn open(root: &Path) -> Result<Self> {
        let (root, file) = if root.is_file() || root.extension().is_some_and(|e| e == "toml") {
            (root.parent().unwrap_or(Path::new(".")).to_path_buf(), root.to_path_buf())
        } else {
            (root.to_path_buf(), root.join(PROJECT_FILE))
        };
        let text = read_text(&file)?;
        let spec = Self::parse(&file, &text)?;
        Ok(Self { root, spec })
    }

    /// Parses and validates the text of a `project.toml` (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<ProjectSpec> {
        // Check the version before anything else so a newer file is refused for the right reason.
        let probe: Option<VersionProbe> = toml::from_str(text).ok();
        match probe.map(|p| p.schema_version) {
            // Not even valid TOML: the full parse below reports where.
            None => {}
            Some(None) => {
                return Err(Error::invalid(path, "schema_version", "missing (this is not an aviary project.toml?)"))
            }
            Some(Some(toml::Value::Integer(v))) if v > SCHEMA_VERSION as i64 => {
                return Err(Error::NewerSchema {
                    path: path.to_path_buf(),
                    found: u32::try_from(v).unwrap_or(u32::MAX),
                    supported: SCHEMA_VERSION,
                })
            }
            Some(Some(toml::Value::Integer(v))) if v < 1 => {
                return Err(Error::invalid(path, "schema_version", format!("{v} is not a valid version")))
            }
            _ => {}
        }
        let spec: ProjectSpec = parse_toml(path, text)?;
        validate_spec(path, &spec)?;
        Ok(spec)
    }

    /// Writes `project.toml` atomically.
    pub fn save(&self) -> Result<()> {
        let file = self.root.join(PROJECT_FILE);
        validate_spec(&file, &self.spec)?;
        let text = toml::to_string_pretty(&self.spec)
            .map_err(|e| Error::Write { path: file.clone(), source: std::io::Error::other(e.to_string()) })?;
        write_atomic(&file, text.as_bytes())
    }

    /// The project's file layout.
    pub fn layout(&self) -> ProjectLayout {
        ProjectLayout::new(&self.root, &self.spec.files)
    }

    /// Resolves a path written in the project (relative to the project folder).
    pub fn resolve(&self, relative: &str) -> PathBuf {
        let p = Path::new(relative);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.root.join(p)
        }
    }

    pub fn camera_index(&self, name: &str) -> Option<usize> {
        self.spec.cameras.iter().position(|c| c.name == name)
    }

    /// The camera with this name, or an error listing the project's cameras.
    /// The project as a run sees it: only the cameras with `in_runs` (an error when none is).
    pub fn for_runs(&self) -> Result<Project> {
        if self.spec.cameras.iter().all(|c| c.in_runs) {
            return Ok(self.clone());
        }
        let mut out = self.clone();
        out.spec.cameras.retain(|c| c.in_runs);
        if out.spec.cameras.is_empty() {
            return Err(Error::Usage(format!(
                "no camera of project '{}' is in runs: set `in_runs = true` for some in {} (or tick them in the Run panel)",
                self.spec.name,
                self.root.join(PROJECT_FILE).display()
            )));
        }
        Ok(out)
    }

    /// Puts exactly these cameras in runs (the others out); an error names an unknown camera.
    pub fn set_run_cameras(&mut self, names: &[String]) -> Result<()> {
        for n in names {
            self.camera(n)?;
        }
        for c in &mut self.spec.cameras {
            c.in_runs = names.contains(&c.name);
        }
        Ok(())
    }

    /// The cameras left out of runs, in project order.
    pub fn cameras_out_of_runs(&self) -> Vec<&str> {
        self.spec.cameras.iter().filter(|c| !c.in_runs).map(|c| c.name.as_str()).collect()
    }

    pub fn camera(&self, name: &str) -> Result<&CameraSpec> {
        self.spec.cameras.iter().find(|c| c.name == name).ok_or_else(|| {
            let names: Vec<_> = self.spec.cameras.iter().map(|c| c.name.as_str()).collect();
            Error::Usage(format!("no camera named '{name}' in the project (cameras: {})", names.join(", ")))
        })
    }
}

fn validate_spec(path: &Path, spec: &ProjectSpec) -> Result<()> {
    let mut seen = std::collections::HashSet::new();
    for (i, cam) in spec.cameras.iter().enumerate() {
        let field = |f: &str| format!("cameras[{i}].{f}");
        if cam.name.trim().is_empty() {
            return Err(Error::invalid(path, field("name"), "is empty"));
        }
        if !seen.insert(cam.name.as_str()) {
            return Err(Error::invalid(path, field("name"), format!("duplicate camera name '{}'", cam.name)));
        }
        if !(cam.fps.is_finite() && cam.fps > 0.0) {
            return Err(Error::invalid(path, field("fps"), format!("must be a positive number, found {}", cam.fps)));
        }
        if cam.width == 0 || cam.height == 0 {
            return Err(Error::invalid(path, field("width/height"), "must be positive"));
        }
        if cam.source.trim().is_empty() {
            return Err(Error::invalid(path, field("source"), "is empty"));
        }
    }
    if let Err((field, message)) = spec.params.check() {
        return Err(Error::invalid(path, format!("params.{field}"), message));
    }
    let mut names = std::collections::HashSet::new();
    for (i, n) in spec.landmark_names.iter().enumerate() {
        if n.trim().is_empty() || !names.insert(n.as_str()) {
            return Err(Error::invalid(path, format!("landmark_names[{i}]"), format!("empty or duplicate name '{n}'")));
        }
    }
    Ok(())
}

/// The project's known 3D points (calibration points).
pub fn load_world_points_for(project: &Project) -> Result<Vec<WorldPoint>> {
    points::load_world_points(&project.layout().calibration_points)
}
