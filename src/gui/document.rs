//! The project as the app edits it: `project.toml`, landmarks, calibration points and clicks, the
//! calibration and the box annotations (`annotations/<camera>.json`), changed only through
//! [`Edit`]s kept in a [`History`] (undo/redo). Saving writes
//! the project's own files atomically; autosave writes a recovery copy to
//! `PROJECT/.aviary-autosave/` (the project's files, the runs' identity corrections and reviewed
//! events) that is
//! offered when the project is reopened after a crash and removed when the project is saved or
//! its changes are discarded.
//!
//! This file does file IO; the app calls those functions on its worker thread only.

use crate::calib::CalibrationSet;
use crate::config::{DetectorConfig, EngineConfig};
use crate::detect::dataset::Annotations;
use crate::geometry::Camera;
use crate::io::{parse_json, read_text, write_atomic};
use crate::project::points::{load_world_points, save_world_points};
use crate::project::{CameraSpec, ImagePoint, ImagePoints, Project, WorldPoint, PROJECT_FILE};
use crate::track::corrections::{
    corrections_path, reviewed_path, save_corrections, save_reviewed, Correction, ReviewedEvent,
};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Name of the recovery folder inside a project folder.
pub const RECOVERY_DIR: &str = ".aviary-autosave";

/// Everything of a project that the app edits.
#[derive(Debug, Clone, PartialEq)]
pub struct Document {
    pub project: Project,
    pub landmarks: ImagePoints,
    pub calibration_clicks: ImagePoints,
    pub world_points: Vec<WorldPoint>,
    pub calibration: CalibrationSet,
    /// Identity corrections per run folder (of the runs opened in this session); saved as each
    /// run's `corrections.json`.
    pub corrections: BTreeMap<PathBuf, Vec<Correction>>,
    /// The ID-switch review events marked reviewed, per run folder; saved as each run's
    /// `reviewed.json`.
    pub reviewed: BTreeMap<PathBuf, BTreeSet<ReviewedEvent>>,
    /// Box annotations for fine-tuning a detector, per camera name; saved as
    /// `annotations/<camera>.json`.
    pub annotations: BTreeMap<String, Annotations>,
}

/// Which clicked-point set an edit concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PointSet {
    Landmarks,
    CalibrationClicks,
}

/// One undoable change. Each variant holds the state before and after, so it can be inverted.
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    /// Place, move, skip (`Some(Skipped)`) or delete (`None`) one camera's point.
    SetPoint {
        set: PointSet,
        camera: String,
        name: String,
        before: Option<ImagePoint>,
        after: Option<ImagePoint>,
    },
    SetLandmarkNames {
        before: Vec<String>,
        after: Vec<String>,
    },
    SetWorldPoints {
        before: Vec<WorldPoint>,
        after: Vec<WorldPoint>,
    },
    /// The camera list (add, remove, frame offsets).
    SetCameras {
        before: Vec<CameraSpec>,
        after: Vec<CameraSpec>,
    },
    /// One camera's calibration (`None`: not calibrated).
    SetCalibration {
        camera: String,
        before: Option<Box<Camera>>,
        after: Option<Box<Camera>>,
    },
    SetParams {
        before: Box<EngineConfig>,
        after: Box<EngineConfig>,
    },
    /// The identity corrections of a run.
    SetCorrections {
        run: PathBuf,
        before: Vec<Correction>,
        after: Vec<Correction>,
    },
    /// The review events of a run marked reviewed.
    SetReviewed {
        run: PathBuf,
        before: BTreeSet<ReviewedEvent>,
        after: BTreeSet<ReviewedEvent>,
    },
    /// One camera frame's annotation boxes `[xmin, ymin, xmax, ymax]` px (`None`: the frame is
    /// not annotated; `Some(empty)`: annotated, no birds).
    SetAnnotation {
        camera: String,
        frame: usize,
        before: Option<Vec<[f64; 4]>>,
        after: Option<Vec<[f64; 4]>>,
    },
    /// The project's detector settings (`[detector]`).
    SetDetector {
        before: Box<DetectorConfig>,
        after: Box<DetectorConfig>,
    },
    /// Several edits that undo as one.
    Batch {
        label: String,
        edits: Vec<Edit>,
    },
}

/// Consecutive edits with the same key merge into one history entry (a drag, a slider) until
/// the history is sealed (the pointer is released).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MergeKey {
    Point { set: PointSet, camera: String, name: String },
    WorldPoints,
    Cameras,
    Params,
    Annotation { camera: String, frame: usize },
}

fn set_name(set: PointSet) -> &'static str {
    match set {
        PointSet::Landmarks => "landmark",
        PointSet::CalibrationClicks => "calibration point",
    }
}

impl Edit {
    /// Applies the "after" side of the edit.
    pub fn apply(&self, doc: &mut Document) {
        match self {
            Edit::SetPoint { set, camera, name, after, .. } => {
                let points = doc.points_mut(*set);
                match after {
                    Some(p) => points.set(camera, name, *p),
                    None => {
                        points.remove(camera, name);
                        if points.by_camera.get(camera).is_some_and(|m| m.is_empty()) {
                            points.by_camera.remove(camera);
                        }
                    }
                }
            }
            Edit::SetLandmarkNames { after, .. } => doc.project.spec.landmark_names = after.clone(),
            Edit::SetWorldPoints { after, .. } => doc.world_points = after.clone(),
            Edit::SetCameras { after, .. } => doc.project.spec.cameras = after.clone(),
            Edit::SetCalibration { camera, after, .. } => match after {
                Some(c) => doc.calibration.upsert((**c).clone()),
                None => doc.calibration.cameras.retain(|c| &c.name != camera),
            },
            Edit::SetParams { after, .. } => doc.project.spec.params = (**after).clone(),
            Edit::SetCorrections { run, after, .. } => {
                doc.corrections.insert(run.clone(), after.clone());
            }
            Edit::SetReviewed { run, after, .. } => {
                doc.reviewed.insert(run.clone(), after.clone());
            }
            Edit::SetAnnotation { camera, frame, after, .. } => {
                let frames = &mut doc.annotations.entry(camera.clone()).or_default().frames;
                match after {
                    Some(boxes) => {
                        frames.insert(*frame, boxes.clone());
                    }
                    None => {
                        frames.remove(frame);
                    }
                }
                // No annotated frame left is the same as none (as a file without frames reads).
                if frames.is_empty() {
                    doc.annotations.remove(camera);
                }
            }
            Edit::SetDetector { after, .. } => doc.project.spec.detector = (**after).clone(),
            Edit::Batch { edits, .. } => edits.iter().for_each(|e| e.apply(doc)),
        }
    }

    /// The edit that undoes this one.
    pub fn inverse(&self) -> Edit {
        match self.clone() {
            Edit::SetPoint { set, camera, name, before, after } => {
                Edit::SetPoint { set, camera, name, before: after, after: before }
            }
            Edit::SetLandmarkNames { before, after } => Edit::SetLandmarkNames { before: after, after: before },
            Edit::SetWorldPoints { before, after } => Edit::SetWorldPoints { before: after, after: before },
            Edit::SetCameras { before, after } => Edit::SetCameras { before: after, after: before },
            Edit::SetCalibration { camera, before, after } => {
                Edit::SetCalibration { camera, before: after, after: before }
            }
            Edit::SetParams { before, after } => Edit::SetParams { before: after, after: before },
            Edit::SetCorrections { run, before, after } => Edit::SetCorrections { run, before: after, after: before },
            Edit::SetReviewed { run, before, after } => Edit::SetReviewed { run, before: after, after: before },
            Edit::SetAnnotation { camera, frame, before, after } => {
                Edit::SetAnnotation { camera, frame, before: after, after: before }
            }
            Edit::SetDetector { before, after } => Edit::SetDetector { before: after, after: before },
            Edit::Batch { label, edits } => {
                Edit::Batch { label, edits: edits.iter().rev().map(Edit::inverse).collect() }
            }
        }
    }

    /// Whether applying the edit changes nothing.
    pub fn is_noop(&self) -> bool {
        match self {
            Edit::SetPoint { before, after, .. } => before == after,
            Edit::SetLandmarkNames { before, after } => before == after,
            Edit::SetWorldPoints { before, after } => before == after,
            Edit::SetCameras { before, after } => before == after,
            Edit::SetCalibration { before, after, .. } => before == after,
            Edit::SetParams { before, after } => before == after,
            Edit::SetCorrections { before, after, .. } => before == after,
            Edit::SetReviewed { before, after, .. } => before == after,
            Edit::SetAnnotation { before, after, .. } => before == after,
            Edit::SetDetector { before, after } => before == after,
            Edit::Batch { edits, .. } => edits.iter().all(Edit::is_noop),
        }
    }

    /// What the edit did, for the undo/redo buttons' tooltips.
    pub fn label(&self) -> String {
        match self {
            Edit::SetPoint { set, camera, name, before, after } => {
                let what = match (before, after) {
                    (_, None) => "delete",
                    (_, Some(ImagePoint::Skipped)) => "skip",
                    (None | Some(ImagePoint::Skipped), Some(_)) => "place",
                    (Some(_), Some(_)) => "move",
                };
                format!("{what} {} '{name}' in {camera}", set_name(*set))
            }
            Edit::SetLandmarkNames { .. } => "change landmark names".into(),
            Edit::SetWorldPoints { .. } => "edit calibration points".into(),
            Edit::SetCameras { .. } => "change cameras".into(),
            Edit::SetCalibration { camera, .. } => format!("change calibration of {camera}"),
            Edit::SetParams { .. } => "change parameters".into(),
            Edit::SetCorrections { before, after, .. } => match after.last() {
                Some(c) if after.len() > before.len() => c.label(),
                _ => "change identity corrections".into(),
            },
            Edit::SetReviewed { before, after, .. } => {
                let event = |e: &ReviewedEvent| match e.track_b {
                    Some(b) => format!("frame {} (tracks {} / {b})", e.frame, e.track_a),
                    None => format!("frame {} (track {})", e.frame, e.track_a),
                };
                match (after.difference(before).next(), before.difference(after).next()) {
                    (Some(e), None) => format!("mark the event at {} reviewed", event(e)),
                    (None, Some(e)) => format!("mark the event at {} not reviewed", event(e)),
                    _ => "change reviewed events".into(),
                }
            }
            Edit::SetAnnotation { camera, frame, before, after } => {
                let count = |b: &Option<Vec<[f64; 4]>>| b.as_ref().map(Vec::len);
                let what = match (count(before), count(after)) {
                    (_, None) => "clear the annotation of".to_string(),
                    (_, Some(0)) => "mark as empty (no birds)".to_string(),
                    (Some(b), Some(a)) if a > b => "add a box to".to_string(),
                    (Some(b), Some(a)) if a < b => "delete a box of".to_string(),
                    (None, Some(a)) => format!("annotate {a} box(es) in"),
                    _ => "edit a box of".to_string(),
                };
                format!("{what} {camera} frame {frame}")
            }
            Edit::SetDetector { .. } => "change the detector".into(),
            Edit::Batch { label, .. } => label.clone(),
        }
    }

    fn merge_key(&self) -> Option<MergeKey> {
        match self {
            Edit::SetPoint { set, camera, name, .. } => {
                Some(MergeKey::Point { set: *set, camera: camera.clone(), name: name.clone() })
            }
            Edit::SetWorldPoints { .. } => Some(MergeKey::WorldPoints),
            Edit::SetCameras { .. } => Some(MergeKey::Cameras),
            Edit::SetParams { .. } => Some(MergeKey::Params),
            Edit::SetAnnotation { camera, frame, .. } => {
                Some(MergeKey::Annotation { camera: camera.clone(), frame: *frame })
            }
            _ => None,
        }
    }

    /// `self` followed by `next` (same merge key) as one edit.
    fn merged(self, next: Edit) -> Edit {
        match (self, next) {
            (Edit::SetPoint { set, camera, name, before, .. }, Edit::SetPoint { after, .. }) => {
                Edit::SetPoint { set, camera, name, before, after }
            }
            (Edit::SetWorldPoints { before, .. }, Edit::SetWorldPoints { after, .. }) => {
                Edit::SetWorldPoints { before, after }
            }
            (Edit::SetCameras { before, .. }, Edit::SetCameras { after, .. }) => Edit::SetCameras { before, after },
            (Edit::SetParams { before, .. }, Edit::SetParams { after, .. }) => Edit::SetParams { before, after },
            (Edit::SetAnnotation { camera, frame, before, .. }, Edit::SetAnnotation { after, .. }) => {
                Edit::SetAnnotation { camera, frame, before, after }
            }
            (_, next) => next,
        }
    }

    /// Whether the edit changes the camera list.
    pub fn touches_cameras(&self) -> bool {
        match self {
            Edit::SetCameras { .. } => true,
            Edit::Batch { edits, .. } => edits.iter().any(Edit::touches_cameras),
            _ => false,
        }
    }
}

/// One entry of the undo stack; `serial` identifies its content (a merge gives a new serial).
#[derive(Debug, Clone)]
struct Entry {
    edit: Edit,
    serial: u64,
}

/// Undo and redo stacks, and which state was saved last.
#[derive(Debug, Clone, Default)]
pub struct History {
    undo: Vec<Entry>,
    redo: Vec<Entry>,
    next_serial: u64,
    /// Serial of the top entry when the project was last saved (`None`: the empty stack).
    saved: Option<Option<u64>>,
    sealed: bool,
}

/// How many edits can be undone.
const HISTORY_LIMIT: usize = 2000;

impl History {
    /// A history whose current (empty) state is the saved one.
    pub fn new() -> Self {
        Self { saved: Some(None), sealed: true, ..Default::default() }
    }

    /// A history whose current state is not on disk (a restored autosave).
    pub fn unsaved() -> Self {
        Self { saved: None, sealed: true, ..Default::default() }
    }

    fn serial(&mut self) -> u64 {
        self.next_serial += 1;
        self.next_serial
    }

    /// Applies `edit` to `doc` and records it; returns false (and records nothing) for a no-op.
    pub fn apply(&mut self, doc: &mut Document, edit: Edit) -> bool {
        if edit.is_noop() {
            return false;
        }
        edit.apply(doc);
        self.redo.clear();
        let key = edit.merge_key();
        let can_merge = !self.sealed && key.is_some() && self.undo.last().is_some_and(|e| e.edit.merge_key() == key);
        if can_merge {
            let top = self.undo.pop().expect("checked above");
            let merged = top.edit.merged(edit);
            if !merged.is_noop() {
                let serial = self.serial();
                self.undo.push(Entry { edit: merged, serial });
            }
        } else {
            let serial = self.serial();
            self.undo.push(Entry { edit, serial });
            if self.undo.len() > HISTORY_LIMIT {
                self.undo.remove(0);
            }
        }
        self.sealed = false;
        true
    }

    /// Ends the current merge run: the next edit starts a new entry.
    pub fn seal(&mut self) {
        self.sealed = true;
    }

    /// Undoes the last edit; returns it.
    pub fn undo(&mut self, doc: &mut Document) -> Option<Edit> {
        let entry = self.undo.pop()?;
        entry.edit.inverse().apply(doc);
        let edit = entry.edit.clone();
        self.redo.push(entry);
        self.sealed = true;
        Some(edit)
    }

    /// Redoes the last undone edit; returns it.
    pub fn redo(&mut self, doc: &mut Document) -> Option<Edit> {
        let entry = self.redo.pop()?;
        entry.edit.apply(doc);
        let edit = entry.edit.clone();
        self.undo.push(entry);
        self.sealed = true;
        Some(edit)
    }

    pub fn undo_label(&self) -> Option<String> {
        self.undo.last().map(|e| e.edit.label())
    }

    pub fn redo_label(&self) -> Option<String> {
        self.redo.last().map(|e| e.edit.label())
    }

    /// Identifies the current state (the top entry's serial).
    pub fn current(&self) -> Option<u64> {
        self.undo.last().map(|e| e.serial)
    }

    /// Records that the state identified by `current` is on disk.
    pub fn mark_saved(&mut self, current: Option<u64>) {
        self.saved = Some(current);
        self.sealed = true;
    }

    /// Whether the document differs from what was last saved.
    pub fn is_dirty(&self) -> bool {
        self.saved != Some(self.current())
    }

    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }
}

impl Document {
    pub fn points(&self, set: PointSet) -> &ImagePoints {
        match set {
            PointSet::Landmarks => &self.landmarks,
            PointSet::CalibrationClicks => &self.calibration_clicks,
        }
    }

    fn points_mut(&mut self, set: PointSet) -> &mut ImagePoints {
        match set {
            PointSet::Landmarks => &mut self.landmarks,
            PointSet::CalibrationClicks => &mut self.calibration_clicks,
        }
    }

    /// The edit that sets one camera's point (`None` deletes it).
    pub fn set_point(&self, set: PointSet, camera: &str, name: &str, after: Option<ImagePoint>) -> Edit {
        Edit::SetPoint {
            set,
            camera: camera.to_string(),
            name: name.to_string(),
            before: self.points(set).get(camera, name),
            after,
        }
    }

    /// Adds a landmark name (refuses empty and duplicate names).
    pub fn add_landmark_name(&self, name: &str) -> std::result::Result<Edit, String> {
        let name = name.trim();
        if name.is_empty() {
            return Err("a landmark name cannot be empty".into());
        }
        if self.project.spec.landmark_names.iter().any(|n| n == name) {
            return Err(format!("there already is a landmark named '{name}'"));
        }
        let before = self.project.spec.landmark_names.clone();
        let mut after = before.clone();
        after.push(name.to_string());
        Ok(Edit::SetLandmarkNames { before, after })
    }

    /// Renames a landmark everywhere (its name and its points in every view).
    pub fn rename_landmark(&self, old: &str, new: &str) -> std::result::Result<Edit, String> {
        let new = new.trim();
        if new.is_empty() {
            return Err("a landmark name cannot be empty".into());
        }
        if new != old && self.project.spec.landmark_names.iter().any(|n| n == new) {
            return Err(format!("there already is a landmark named '{new}'"));
        }
        let before = self.project.spec.landmark_names.clone();
        let after: Vec<String> = before.iter().map(|n| if n == old { new.to_string() } else { n.clone() }).collect();
        let mut edits = vec![Edit::SetLandmarkNames { before, after }];
        edits.extend(self.rename_points(PointSet::Landmarks, old, new));
        Ok(Edit::Batch { label: format!("rename landmark '{old}' to '{new}'"), edits })
    }

    /// Deletes a landmark name and its points in every view.
    pub fn delete_landmark(&self, name: &str) -> Edit {
        let before = self.project.spec.landmark_names.clone();
        let after: Vec<String> = before.iter().filter(|n| *n != name).cloned().collect();
        let mut edits = vec![Edit::SetLandmarkNames { before, after }];
        edits.extend(self.delete_points(PointSet::Landmarks, name));
        Edit::Batch { label: format!("delete landmark '{name}'"), edits }
    }

    fn rename_points(&self, set: PointSet, old: &str, new: &str) -> Vec<Edit> {
        let mut edits = Vec::new();
        if old == new {
            return edits;
        }
        for (camera, points) in &self.points(set).by_camera {
            if let Some(p) = points.get(old) {
                edits.push(self.set_point(set, camera, old, None));
                edits.push(self.set_point(set, camera, new, Some(*p)));
            }
        }
        edits
    }

    fn delete_points(&self, set: PointSet, name: &str) -> Vec<Edit> {
        self.points(set)
            .by_camera
            .iter()
            .filter(|(_, points)| points.contains_key(name))
            .map(|(camera, _)| self.set_point(set, camera, name, None))
            .collect()
    }

    /// Replaces the table of known 3D points, renaming or deleting the clicks of points whose
    /// name changed or that were removed (matched by row position when the count is unchanged).
    pub fn set_world_points(&self, after: Vec<WorldPoint>) -> std::result::Result<Edit, String> {
        let mut seen = std::collections::HashSet::new();
        for p in &after {
            if p.name.trim().is_empty() {
                return Err("a calibration point needs a name".into());
            }
            if !seen.insert(p.name.as_str()) {
                return Err(format!("two calibration points are named '{}'", p.name));
            }
            if ![p.x_m, p.y_m, p.z_m].iter().all(|v| v.is_finite()) {
                return Err(format!("calibration point '{}' has a non-finite coordinate", p.name));
            }
        }
        let before = self.world_points.clone();
        let mut edits = vec![Edit::SetWorldPoints { before: before.clone(), after: after.clone() }];
        if before.len() == after.len() {
            for (b, a) in before.iter().zip(&after) {
                edits.extend(self.rename_points(PointSet::CalibrationClicks, &b.name, &a.name));
            }
        } else {
            for b in &before {
                if !after.iter().any(|a| a.name == b.name) {
                    edits.extend(self.delete_points(PointSet::CalibrationClicks, &b.name));
                }
            }
        }
        if edits.len() == 1 {
            return Ok(edits.pop().expect("one edit"));
        }
        Ok(Edit::Batch { label: "edit calibration points".into(), edits })
    }

    /// The edit that stores one camera's calibration.
    pub fn set_calibration(&self, camera: Camera) -> Edit {
        Edit::SetCalibration {
            camera: camera.name.clone(),
            before: self.calibration.camera(&camera.name).cloned().map(Box::new),
            after: Some(Box::new(camera)),
        }
    }

    /// Opens a project folder with all its files. A file that exists but cannot be read is an
    /// error (opening it half-read and saving later would overwrite the user's data).
    pub fn load(path: &Path) -> Result<Document> {
        let project = Project::open(path)?;
        let layout = project.layout();
        let calibration =
            if layout.calibration.exists() { CalibrationSet::load(&layout.calibration)? } else { Default::default() };
        let annotations = load_annotations(&project, &project.root.join(ANNOTATIONS_DIR))?;
        Ok(Document {
            landmarks: ImagePoints::load(&layout.landmarks)?,
            calibration_clicks: ImagePoints::load(&layout.calibration_clicks)?,
            world_points: load_world_points(&layout.calibration_points)?,
            calibration,
            project,
            corrections: BTreeMap::new(),
            reviewed: BTreeMap::new(),
            annotations,
        })
    }

    /// Writes every file of the project atomically. Files for empty sets are only written when
    /// they already exist (so an untouched project gains no empty files).
    pub fn save(&self) -> Result<()> {
        self.project.save()?;
        let layout = self.project.layout();
        self.write_files(
            &layout.landmarks,
            &layout.calibration_clicks,
            &layout.calibration_points,
            &layout.calibration,
            false,
        )?;
        for (run, list) in &self.corrections {
            let path = corrections_path(&crate::project::layout::RunLayout::new(run));
            if !list.is_empty() || path.exists() {
                save_corrections(&path, list)?;
            }
        }
        for (run, set) in &self.reviewed {
            let path = reviewed_path(&crate::project::layout::RunLayout::new(run));
            if !set.is_empty() || path.exists() {
                save_reviewed(&path, set)?;
            }
        }
        self.write_annotations(&self.project.root.join(ANNOTATIONS_DIR), false)
    }

    /// Writes each camera's annotations as `dir/<camera>.json` (a camera without any only when
    /// its file exists, so clearing them all empties it, or `always`).
    fn write_annotations(&self, dir: &Path, always: bool) -> Result<()> {
        for cam in &self.project.spec.cameras {
            let path = dir.join(format!("{}.json", cam.name));
            let annotations = self.annotations.get(&cam.name);
            if always || annotations.is_some() || path.exists() {
                annotations.cloned().unwrap_or_default().save(&path)?;
            }
        }
        Ok(())
    }

    fn write_files(
        &self,
        landmarks: &Path,
        clicks: &Path,
        world: &Path,
        calibration: &Path,
        always: bool,
    ) -> Result<()> {
        let wanted = |empty: bool, path: &Path| always || !empty || path.exists();
        if wanted(self.landmarks.by_camera.is_empty(), landmarks) {
            self.landmarks.save(landmarks)?;
        }
        if wanted(self.calibration_clicks.by_camera.is_empty(), clicks) {
            self.calibration_clicks.save(clicks)?;
        }
        if wanted(self.world_points.is_empty(), world) {
            save_world_points(world, &self.world_points)?;
        }
        if wanted(self.calibration.cameras.is_empty(), calibration) {
            self.calibration.save(calibration)?;
        }
        Ok(())
    }

    /// Writes the recovery copy into `PROJECT/.aviary-autosave/` (atomically, file by file; the
    /// metadata file is written last, so a recovery without it is ignored).
    pub fn save_recovery(&self) -> Result<()> {
        let dir = recovery_dir(&self.project.root);
        let meta = dir.join("autosave.json");
        // Invalidate first: a crash halfway leaves no half-new recovery behind.
        if meta.exists() {
            std::fs::remove_file(&meta).map_err(|source| Error::Write { path: meta.clone(), source })?;
        }
        Project { root: dir.clone(), spec: self.project.spec.clone() }.save()?;
        self.write_files(
            &dir.join("landmarks.csv"),
            &dir.join("calibration_clicks.csv"),
            &dir.join("calibration_points.csv"),
            &dir.join("calibration.json"),
            true,
        )?;
        let annotations = dir.join(ANNOTATIONS_DIR);
        // Files of cameras no longer in the project must not come back from an older copy.
        if annotations.exists() {
            std::fs::remove_dir_all(&annotations)
                .map_err(|source| Error::Write { path: annotations.clone(), source })?;
        }
        self.write_annotations(&annotations, true)?;
        write_recovered(&dir.join(RECOVERY_CORRECTIONS), &self.project.root, &self.corrections)?;
        write_recovered(&dir.join(RECOVERY_REVIEWED), &self.project.root, &self.reviewed)?;
        let info = RecoveryInfo {
            saved_at_unix_secs: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
        };
        let text = serde_json::to_string_pretty(&info).expect("plain struct serialises");
        write_atomic(&meta, text.as_bytes())
    }
}

/// When a recovery copy was written.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecoveryInfo {
    pub saved_at_unix_secs: u64,
}

/// An autosaved state found when opening a project.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovery {
    pub doc: Document,
    pub info: RecoveryInfo,
}

/// Folder of the box annotations, in a project folder (and in its recovery copy).
pub const ANNOTATIONS_DIR: &str = "annotations";

/// Reads `dir/<camera>.json` of every camera of the project that has one.
fn load_annotations(project: &Project, dir: &Path) -> Result<BTreeMap<String, Annotations>> {
    let mut out = BTreeMap::new();
    for cam in &project.spec.cameras {
        let path = dir.join(format!("{}.json", cam.name));
        if path.exists() {
            let a = Annotations::load(&path)?;
            if !a.frames.is_empty() {
                out.insert(cam.name.clone(), a);
            }
        }
    }
    Ok(out)
}

pub fn recovery_dir(root: &Path) -> PathBuf {
    root.join(RECOVERY_DIR)
}

/// Reads the recovery copy of the project at `root`, if a complete one exists.
pub fn load_recovery(root: &Path) -> Result<Option<Recovery>> {
    let dir = recovery_dir(root);
    let meta = dir.join("autosave.json");
    if !meta.exists() {
        return Ok(None);
    }
    let info: RecoveryInfo = parse_json(&meta, &read_text(&meta)?)?;
    let file = dir.join(PROJECT_FILE);
    let spec = Project::parse(&file, &read_text(&file)?)?;
    let calibration_file = dir.join("calibration.json");
    let doc = Document {
        project: Project { root: root.to_path_buf(), spec },
        landmarks: ImagePoints::load(&dir.join("landmarks.csv"))?,
        calibration_clicks: ImagePoints::load(&dir.join("calibration_clicks.csv"))?,
        world_points: load_world_points(&dir.join("calibration_points.csv"))?,
        calibration: if calibration_file.exists() {
            CalibrationSet::load(&calibration_file)?
        } else {
            Default::default()
        },
        corrections: read_recovered(&dir.join(RECOVERY_CORRECTIONS), root)?,
        reviewed: read_recovered(&dir.join(RECOVERY_REVIEWED), root)?,
        annotations: BTreeMap::new(),
    };
    let annotations = load_annotations(&doc.project, &dir.join(ANNOTATIONS_DIR))?;
    let doc = Document { annotations, ..doc };
    Ok(Some(Recovery { doc, info }))
}

/// The recovery copy's file of identity corrections, and of reviewed events.
const RECOVERY_CORRECTIONS: &str = "corrections.json";
const RECOVERY_REVIEWED: &str = "reviewed.json";

/// Per-run state of a recovery copy (identity corrections, reviewed events): per run folder
/// (relative to the project when inside it), as the run's own file holds it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
struct Recovered<T> {
    runs: BTreeMap<PathBuf, T>,
}

fn write_recovered<T: Serialize + Clone>(path: &Path, root: &Path, per_run: &BTreeMap<PathBuf, T>) -> Result<()> {
    let runs = per_run
        .iter()
        .map(|(run, v)| (run.strip_prefix(root).map(Path::to_path_buf).unwrap_or_else(|_| run.clone()), v.clone()))
        .collect();
    let text = serde_json::to_string_pretty(&Recovered { runs })
        .map_err(|e| Error::Write { path: path.to_path_buf(), source: std::io::Error::other(e.to_string()) })?;
    write_atomic(path, text.as_bytes())
}

fn read_recovered<T: serde::de::DeserializeOwned>(path: &Path, root: &Path) -> Result<BTreeMap<PathBuf, T>> {
    if !path.exists() {
        return Ok(BTreeMap::new());
    }
    let file: Recovered<T> = parse_json(path, &read_text(path)?)?;
    Ok(file.runs.into_iter().map(|(run, v)| (root.join(run), v)).collect())
}

/// Deletes the recovery copy (after a save, or when the user discards it).
pub fn discard_recovery(root: &Path) -> Result<()> {
    let dir = recovery_dir(root);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|source| Error::Write { path: dir.clone(), source })?;
    }
    Ok(())
}
