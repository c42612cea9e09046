//! The plan of a batch: the project snapshot frozen at planning time (its `project.toml` with
//! the parameters, and a content hash of every input a run reads) and the chunks, each a range of
//! frames with overlap on both sides so that adjacent chunks' tracks can be linked.
//!
//! ```text
//! BATCH_DIR/
//!   manifest.json              this plan (chunks, frame ranges, project hash)
//!   project.toml               the project description and parameters, frozen
//!   chunks/chunk-0003/         one finished chunk: a run folder + chunk.json (written last)
//!   chunks/chunk-0003.failed.json   why the last attempt of chunk 3 failed
//!   chunks/.tmp-chunk-0003-…   a chunk in progress (or killed): never read
//!   stitched/                  the stitched run folder (same files as `aviary run`)
//!   stitch_report.json         missing / failed chunks, links per boundary
//!   slurm/                     chunks.sbatch, stitch.sbatch, submit.sh
//!   logs/                      Slurm job output
//! ```

use crate::io::{parse_json, read_text, write_atomic};
use crate::project::{Project, PROJECT_FILE};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Version of `manifest.json` this build writes and reads.
pub const MANIFEST_VERSION: u32 = 1;

/// The files of a batch folder.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchLayout {
    pub dir: PathBuf,
    pub manifest: PathBuf,
    pub project: PathBuf,
    pub chunks_dir: PathBuf,
    pub stitched: PathBuf,
    pub stitch_report: PathBuf,
    pub slurm_dir: PathBuf,
    pub logs_dir: PathBuf,
}

impl BatchLayout {
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            manifest: dir.join("manifest.json"),
            project: dir.join(PROJECT_FILE),
            chunks_dir: dir.join("chunks"),
            stitched: dir.join("stitched"),
            stitch_report: dir.join("stitch_report.json"),
            slurm_dir: dir.join("slurm"),
            logs_dir: dir.join("logs"),
        }
    }

    /// The finished output folder of chunk `index`.
    pub fn chunk(&self, index: usize) -> PathBuf {
        self.chunks_dir.join(format!("chunk-{index:04}"))
    }

    /// The record of chunk `index`'s last failure.
    pub fn chunk_failure(&self, index: usize) -> PathBuf {
        self.chunks_dir.join(format!("chunk-{index:04}.failed.json"))
    }

    /// Prefix of chunk `index`'s temporary folders (in progress or killed).
    pub fn chunk_temp_prefix(index: usize) -> String {
        format!(".tmp-chunk-{index:04}-")
    }
}

/// One input file of the project and its content hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HashedInput {
    /// Path relative to the project folder (absolute when the project names it so).
    pub path: String,
    /// `None` when the file did not exist at planning time.
    pub bytes: Option<u64>,
    /// SHA-256 of the content; for video files only their size is compared (hashing hours of
    /// footage per check would cost more than the runs), so this is `None`.
    pub sha256: Option<String>,
}

/// The project's inputs and one hash over all of them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProjectHash {
    /// `sha256:` + hex over every input's path, size and hash.
    pub digest: String,
    pub inputs: Vec<HashedInput>,
}

impl ProjectHash {
    /// The inputs that differ from `planned` (changed, added or removed), by path.
    pub fn changed_inputs(&self, planned: &ProjectHash) -> Vec<String> {
        let mut out = Vec::new();
        for p in &planned.inputs {
            match self.inputs.iter().find(|n| n.path == p.path) {
                Some(n) if n == p => {}
                _ => out.push(p.path.clone()),
            }
        }
        for n in &self.inputs {
            if !planned.inputs.iter().any(|p| p.path == n.path) {
                out.push(n.path.clone());
            }
        }
        out
    }
}

fn sha256_file(path: &Path) -> Result<String> {
    let err = |source| Error::Read { path: path.to_path_buf(), source };
    let mut file = std::fs::File::open(path).map_err(err)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf).map_err(err)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hashes what a run of `project` reads: `project.toml`, the calibration, the landmarks, each
/// camera's detections (content), and each camera's video file (size only; frame folders and
/// patterns are not hashed).
pub fn project_hash(project: &Project) -> Result<ProjectHash> {
    let layout = project.layout();
    let rel = |p: &Path| p.strip_prefix(&project.root).unwrap_or(p).to_string_lossy().into_owned();
    let mut files: Vec<(PathBuf, bool)> = vec![
        (project.root.join(PROJECT_FILE), true),
        (layout.calibration.clone(), true),
        (layout.landmarks.clone(), true),
    ];
    for cam in &project.spec.cameras {
        files.push((layout.detections(&cam.name), true));
        let source = project.resolve(&cam.source);
        if source.is_file() {
            files.push((source, false));
        }
    }
    let mut inputs = Vec::new();
    for (path, content) in files {
        let meta = std::fs::metadata(&path).ok().filter(|m| m.is_file());
        let sha256 = match (&meta, content) {
            (Some(_), true) => Some(sha256_file(&path)?),
            _ => None,
        };
        inputs.push(HashedInput { path: rel(&path), bytes: meta.map(|m| m.len()), sha256 });
    }
    inputs.sort_by(|a, b| a.path.cmp(&b.path));
    inputs.dedup_by(|a, b| a.path == b.path);
    let mut hasher = Sha256::new();
    for i in &inputs {
        let line = format!(
            "{}\t{}\t{}\n",
            i.path,
            i.bytes.map(|b| b.to_string()).unwrap_or_else(|| "absent".into()),
            i.sha256.as_deref().unwrap_or("-")
        );
        hasher.update(line.as_bytes());
    }
    Ok(ProjectHash { digest: format!("sha256:{}", hex(&hasher.finalize())), inputs })
}

/// One chunk of the plan. Ranges are `[start, end)` project frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChunkSpec {
    pub index: usize,
    /// The frames this chunk owns in the stitched result (the chunks' cores tile the project).
    pub core: [usize; 2],
    /// The frames it runs: its core plus the overlap shared with each neighbour.
    pub run: [usize; 2],
}

impl ChunkSpec {
    /// The run range as `aviary run --frames` takes it.
    pub fn frames_arg(&self) -> String {
        format!("{}..{}", self.run[0], self.run[1])
    }
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub manifest_version: u32,
    /// The aviary that planned the batch.
    pub aviary_version: String,
    /// The project folder (absolute).
    pub project_root: PathBuf,
    pub project_name: String,
    pub project_hash: ProjectHash,
    pub fps: f64,
    /// All frames of the batch, `[start, end)`.
    pub frames: [usize; 2],
    pub chunk_frames: usize,
    pub overlap_frames: usize,
    /// Whether the chunks use the box-centre fast path (no SIFT, no decoding).
    pub fast: bool,
    pub chunks: Vec<ChunkSpec>,
}

impl Manifest {
    /// Parses and checks the text of a `manifest.json` (`path` names it in errors): a version
    /// this build reads, chunks numbered in order with consistent frame ranges.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let manifest: Manifest = parse_json(path, text)?;
        if manifest.manifest_version > MANIFEST_VERSION {
            return Err(Error::invalid(
                path,
                "manifest_version",
                format!("{} is newer than this aviary reads ({MANIFEST_VERSION})", manifest.manifest_version),
            ));
        }
        for (i, c) in manifest.chunks.iter().enumerate() {
            if c.index != i || c.run[0] > c.core[0] || c.core[1] > c.run[1] || c.core[0] >= c.core[1] {
                return Err(Error::invalid(path, format!("chunks[{i}]"), "inconsistent frame ranges"));
            }
        }
        Ok(manifest)
    }
}

/// What `aviary batch plan` is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOptions {
    pub chunk_secs: f64,
    pub overlap_secs: f64,
    /// Use the box-centre fast path in every chunk.
    pub fast: bool,
}

/// Splits `frames` into chunks of `chunk_frames` (the last one may be shorter) whose run ranges
/// reach `overlap_frames / 2` frames before and the rest after each core.
pub fn split_frames(frames: std::ops::Range<usize>, chunk_frames: usize, overlap_frames: usize) -> Vec<ChunkSpec> {
    let before = overlap_frames / 2;
    let after = overlap_frames - before;
    let mut out = Vec::new();
    let mut start = frames.start;
    while start < frames.end && chunk_frames > 0 {
        let end = (start + chunk_frames).min(frames.end);
        out.push(ChunkSpec {
            index: out.len(),
            core: [start, end],
            run: [start.saturating_sub(before).max(frames.start), (end + after).min(frames.end)],
        });
        start = end;
    }
    out
}

/// The number of synchronized frames a run of `project` can read (what `aviary run` clips to).
pub fn available_frames(project: &Project) -> Result<usize> {
    let project = &project.for_runs()?;
    let pipeline = crate::pipeline::Pipeline::new(project, None)?;
    if pipeline.needs_images() {
        Ok(crate::pipeline::FrameReader::open(project)?.frame_count())
    } else {
        Ok(pipeline.detections.iter().filter_map(|d| d.frames.keys().next_back().map(|f| f + 1)).max().unwrap_or(0))
    }
}

/// Plans a batch of `project_path` into the new folder `out` (refused if it already holds a
/// plan): writes `manifest.json` and the frozen `project.toml`.
pub fn plan(project_path: &Path, options: &PlanOptions, out: &Path) -> Result<Manifest> {
    let mut project = Project::open(project_path)?;
    project.root =
        std::path::absolute(&project.root).map_err(|source| Error::Read { path: project.root.clone(), source })?;
    if !(options.chunk_secs.is_finite() && options.chunk_secs > 0.0) {
        return Err(Error::Usage(format!("--chunk-seconds must be a positive number, not {}", options.chunk_secs)));
    }
    if !(options.overlap_secs.is_finite() && options.overlap_secs >= 0.0) {
        return Err(Error::Usage(format!("--overlap-seconds must be a number ≥ 0, not {}", options.overlap_secs)));
    }
    let layout = BatchLayout::new(out);
    if layout.manifest.exists() {
        return Err(Error::Usage(format!(
            "a batch is already planned in {} — plan into a new folder",
            layout.dir.display()
        )));
    }
    if options.fast {
        project.spec.params.matching.box_centre_association = true;
    }
    let fps = project.spec.cameras.first().map(|c| c.fps).unwrap_or(30.0);
    let chunk_frames = (options.chunk_secs * fps).round() as usize;
    let overlap_frames = (options.overlap_secs * fps).round() as usize;
    if chunk_frames == 0 {
        return Err(Error::Usage(format!(
            "--chunk-seconds {} is less than one frame at {fps} fps",
            options.chunk_secs
        )));
    }
    if overlap_frames >= chunk_frames {
        return Err(Error::Usage(format!(
            "--overlap-seconds {} must be shorter than --chunk-seconds {}",
            options.overlap_secs, options.chunk_secs
        )));
    }
    let total = available_frames(&project)?;
    if total == 0 {
        return Err(Error::Usage(format!("the project at {} has no frames to run", project.root.display())));
    }
    let chunks = split_frames(0..total, chunk_frames, overlap_frames);
    let manifest = Manifest {
        manifest_version: MANIFEST_VERSION,
        aviary_version: env!("CARGO_PKG_VERSION").to_string(),
        project_root: project.root.clone(),
        project_name: project.spec.name.clone(),
        project_hash: project_hash(&project)?,
        fps,
        frames: [0, total],
        chunk_frames,
        overlap_frames,
        fast: options.fast,
        chunks,
    };
    let spec_text = toml::to_string_pretty(&project.spec)
        .map_err(|e| Error::Write { path: layout.project.clone(), source: std::io::Error::other(e.to_string()) })?;
    write_atomic(
        &layout.project,
        format!("# frozen by `aviary batch plan` from {}\n{spec_text}", project.root.join(PROJECT_FILE).display())
            .as_bytes(),
    )?;
    let json = serde_json::to_vec_pretty(&manifest)
        .map_err(|e| Error::Write { path: layout.manifest.clone(), source: std::io::Error::other(e.to_string()) })?;
    // The manifest last: a folder with a manifest is a complete plan.
    write_atomic(&layout.manifest, &json)?;
    Ok(manifest)
}

/// A planned batch, opened.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    pub layout: BatchLayout,
    pub manifest: Manifest,
}

impl Batch {
    /// Opens the batch planned in `dir`.
    pub fn open(dir: &Path) -> Result<Self> {
        let dir = std::path::absolute(dir).map_err(|source| Error::Read { path: dir.to_path_buf(), source })?;
        let layout = BatchLayout::new(&dir);
        if !layout.manifest.exists() {
            return Err(Error::Usage(format!(
                "no batch planned in {} (manifest.json missing) — run `aviary batch plan PROJECT --out DIR` first",
                dir.display()
            )));
        }
        let manifest = Manifest::parse(&layout.manifest, &read_text(&layout.manifest)?)?;
        Ok(Self { layout, manifest })
    }

    /// The project as frozen at planning time: its folder (for calibration, detections, videos)
    /// with the frozen `project.toml`.
    pub fn frozen_project(&self) -> Result<Project> {
        let spec = Project::parse(&self.layout.project, &read_text(&self.layout.project)?)?;
        Ok(Project { root: self.manifest.project_root.clone(), spec })
    }

    /// The project's current hash against the planned one: the changed inputs (empty if none).
    pub fn changed_inputs(&self) -> Result<Vec<String>> {
        let current = Project::open(&self.manifest.project_root)?;
        let now = project_hash(&current)?;
        Ok(if now.digest == self.manifest.project_hash.digest {
            Vec::new()
        } else {
            let mut changed = now.changed_inputs(&self.manifest.project_hash);
            if changed.is_empty() {
                changed.push("(the set of inputs)".into());
            }
            changed
        })
    }

    /// The chunk with this index, or a usage error.
    pub fn chunk(&self, index: usize) -> Result<ChunkSpec> {
        self.manifest.chunks.get(index).copied().ok_or_else(|| {
            Error::Usage(format!(
                "chunk {index} does not exist: the batch has {} chunks (0..{})",
                self.manifest.chunks.len(),
                self.manifest.chunks.len()
            ))
        })
    }
}
