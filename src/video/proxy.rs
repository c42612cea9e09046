//! Seeking proxies: a copy of a camera's video re-encoded for random access, which the app shows
//! while the user scrubs, steps and clicks. The pipeline (`aviary run`, `aviary bench`, the match
//! view) always reads the original.
//!
//! A GoPro-style H.264 stream puts a keyframe every 30 frames or so and predicts the rest from
//! it, so a seek to the end of a group decodes the keyframe and up to eight P frames before the
//! frame asked for (≈ 13 ms each on this kind of machine: 140–170 ms at worst for a 1080p clip,
//! see the README's benchmarks). The proxy is H.264 with a keyframe every [`ProxySettings::gop_frames`]
//! frames, no B frames and x264's `fastdecode` tuning (no CABAC, no deblocking), at a constant
//! quality that keeps it visually identical (crf 18: ≈ 45 dB PSNR on encl4, under one grey level
//! on average): a seek decodes at most eight cheap frames.
//!
//! Frame n of a proxy is frame n of its source: every decoded frame is encoded in order
//! (`-fps_mode passthrough`), and [`make_proxy`] checks the frame count and size before it keeps
//! the file. A proxy lives in `PROJECT/proxies/<camera>.mp4` beside `<camera>.json`, which names
//! the source, its size and modification time and the settings; a proxy whose source changed is
//! stale and not used. The video is written under a temporary name and renamed, then its
//! description is written atomically, so an interrupted run leaves no proxy that looks finished.
//! Encoding uses the `ffmpeg` program (installed with the project's system packages).

use super::{FfmpegVideo, FrameSource};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};

/// The folder of a project that holds its proxies.
pub const PROXY_DIR: &str = "proxies";

/// Version of a proxy's description file (`<camera>.json`).
const DESCRIPTION_VERSION: u32 = 1;

/// How proxies are encoded. Part of each proxy's description: a proxy made with other settings is
/// remade.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProxySettings {
    /// A keyframe every this many frames (a seek decodes at most this many frames).
    pub gop_frames: u32,
    /// x264's constant rate factor (lower: better and bigger; 18 is visually lossless).
    pub crf: u32,
    /// x264's speed preset (encoding speed against size).
    pub preset: String,
}

impl Default for ProxySettings {
    fn default() -> Self {
        Self { gop_frames: 8, crf: 18, preset: "veryfast".into() }
    }
}

/// What a proxy's description file says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Description {
    version: u32,
    /// The source the proxy was made from, as the project resolved it.
    source: String,
    source_bytes: u64,
    /// The source's modification time, nanoseconds since the Unix epoch.
    source_modified_ns: u64,
    frame_count: usize,
    width: u32,
    height: u32,
    settings: ProxySettings,
}

/// A camera's proxy files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProxyPaths {
    pub video: PathBuf,
    pub description: PathBuf,
}

/// Where camera `camera`'s proxy of a project at `root` lives.
pub fn proxy_paths(root: &Path, camera: &str) -> ProxyPaths {
    let dir = root.join(PROXY_DIR);
    ProxyPaths { video: dir.join(format!("{camera}.mp4")), description: dir.join(format!("{camera}.json")) }
}

/// Whether a camera has a usable proxy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ProxyState {
    /// Made from the source as it is now, with the current settings.
    Ready(PathBuf),
    /// None made yet (or an interrupted one).
    Missing,
    /// One exists but must be remade; the reason.
    Stale(String),
}

/// Whether camera `camera` (source `source`) of the project at `root` has a usable proxy.
pub fn proxy_state(root: &Path, camera: &str, source: &Path) -> ProxyState {
    let paths = proxy_paths(root, camera);
    if !paths.description.exists() || !paths.video.exists() {
        return ProxyState::Missing;
    }
    let description: Description =
        match crate::io::read_text(&paths.description).and_then(|t| crate::io::parse_json(&paths.description, &t)) {
            Ok(d) => d,
            Err(e) => return ProxyState::Stale(format!("{e:#}")),
        };
    if description.version != DESCRIPTION_VERSION {
        return ProxyState::Stale(format!(
            "{}: version {} (this aviary writes {DESCRIPTION_VERSION})",
            paths.description.display(),
            description.version
        ));
    }
    if description.settings != ProxySettings::default() {
        return ProxyState::Stale("made with other proxy settings".into());
    }
    let key = source_key(root, source);
    if description.source != key {
        return ProxyState::Stale(format!("made from {}, the camera now reads {key}", description.source));
    }
    match source_stamp(source) {
        Ok((bytes, modified)) if bytes == description.source_bytes && modified == description.source_modified_ns => {
            ProxyState::Ready(paths.video)
        }
        Ok(_) => ProxyState::Stale(format!("{} changed since its proxy was made", source.display())),
        Err(e) => ProxyState::Stale(format!("{e:#}")),
    }
}

/// How a description names its source: relative to the project's folder when inside it (so a
/// project folder can move with its proxies), else the absolute path.
fn source_key(root: &Path, source: &Path) -> String {
    let canonical = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let source = canonical(source);
    match source.strip_prefix(canonical(root)) {
        Ok(inside) => inside.to_string_lossy().into_owned(),
        Err(_) => source.to_string_lossy().into_owned(),
    }
}

/// A source's size and modification time (ns since the epoch).
fn source_stamp(source: &Path) -> Result<(u64, u64)> {
    let meta = std::fs::metadata(source).map_err(|e| Error::Read { path: source.to_path_buf(), source: e })?;
    let modified = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    Ok((meta.len(), modified))
}

/// What [`make_proxy`] made.
#[derive(Debug, Clone, PartialEq)]
pub struct ProxyReport {
    pub video: PathBuf,
    pub frames: usize,
    pub bytes: u64,
    pub source_bytes: u64,
}

/// Makes (or remakes) camera `camera`'s proxy of `source` for the project at `root`, calling
/// `progress(frames done, frames in all)` as ffmpeg reports. `Ok(None)` when `cancel` was set
/// (nothing is left behind). Frame folders and files the FFmpeg reader cannot open are refused
/// with the reason: they need no proxy, or could not be served by one.
pub fn make_proxy(
    root: &Path,
    camera: &str,
    source: &Path,
    progress: &mut dyn FnMut(usize, usize),
    cancel: &AtomicBool,
) -> Result<Option<ProxyReport>> {
    if super::is_frame_folder(source) {
        return Err(Error::video(source, "a frame folder needs no proxy: each frame is read on its own"));
    }
    let original = FfmpegVideo::open(source, 1)?;
    let info = original.info().clone();
    drop(original);
    let (source_bytes, source_modified_ns) = source_stamp(source)?;
    let paths = proxy_paths(root, camera);
    let dir = root.join(PROXY_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| Error::Write { path: dir.clone(), source: e })?;
    // The old description goes first: from here until the new one is written the camera has no
    // proxy that looks usable.
    if paths.description.exists() {
        std::fs::remove_file(&paths.description)
            .map_err(|e| Error::Write { path: paths.description.clone(), source: e })?;
    }
    // What an interrupted earlier run left (its ffmpeg dies with it: its progress pipe breaks).
    let prefix = format!(".{camera}.partial-");
    for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
    let partial = dir.join(format!("{prefix}{}.mp4", std::process::id()));
    let encoded = encode(source, &partial, info.frame_count, progress, cancel);
    let outcome = encoded.and_then(|finished| {
        if !finished {
            return Ok(None);
        }
        let made = FfmpegVideo::open(&partial, 1)?;
        let got = made.info();
        if got.frame_count != info.frame_count || got.width != info.width || got.height != info.height {
            return Err(Error::video(
                source,
                format!(
                    "its proxy came out with {} frames of {}×{} instead of {} of {}×{}; not kept",
                    got.frame_count, got.width, got.height, info.frame_count, info.width, info.height
                ),
            ));
        }
        Ok(Some(()))
    });
    match outcome {
        Ok(Some(())) => {}
        other => {
            let _ = std::fs::remove_file(&partial);
            return other.map(|_| None);
        }
    }
    std::fs::rename(&partial, &paths.video).map_err(|e| Error::Write { path: paths.video.clone(), source: e })?;
    let description = Description {
        version: DESCRIPTION_VERSION,
        source: source_key(root, source),
        source_bytes,
        source_modified_ns,
        frame_count: info.frame_count,
        width: info.width,
        height: info.height,
        settings: ProxySettings::default(),
    };
    let json = serde_json::to_vec_pretty(&description).map_err(|e| Error::Usage(format!("proxy description: {e}")))?;
    crate::io::write_atomic(&paths.description, &json)?;
    let bytes = std::fs::metadata(&paths.video).map(|m| m.len()).unwrap_or(0);
    Ok(Some(ProxyReport { video: paths.video, frames: info.frame_count, bytes, source_bytes }))
}

/// Runs ffmpeg from `source` to `out`; false when cancelled (the child is killed).
fn encode(
    source: &Path,
    out: &Path,
    frames: usize,
    progress: &mut dyn FnMut(usize, usize),
    cancel: &AtomicBool,
) -> Result<bool> {
    let s = ProxySettings::default();
    let gop = s.gop_frames.to_string();
    let crf = s.crf.to_string();
    let flags = |list: &[&str]| list.iter().map(std::ffi::OsString::from).collect::<Vec<_>>();
    let mut args = flags(&["-nostdin", "-hide_banner", "-v", "error", "-nostats", "-progress", "pipe:1", "-y", "-i"]);
    args.push(source.into());
    args.extend(flags(&["-map", "0:v:0", "-an", "-sn", "-dn", "-c:v", "libx264", "-preset", &s.preset]));
    args.extend(flags(&["-tune", "fastdecode", "-g", &gop, "-keyint_min", &gop, "-sc_threshold", "0", "-bf", "0"]));
    args.extend(flags(&["-crf", &crf, "-fps_mode", "passthrough", "-f", "mp4"]));
    args.push(out.into());
    // At a lower priority (`nice`, which execs ffmpeg in its place), so that the app's views and
    // other work stay responsive while a long video encodes; plain ffmpeg where there is no nice.
    let spawn = |program: &str, lead: &[&str]| {
        Command::new(program)
            .args(lead)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
    };
    let cannot_start = |e: String| {
        Error::video(source, format!("cannot start ffmpeg to make its proxy ({e}); install ffmpeg (`make setup` does)"))
    };
    let mut child = match spawn("nice", &["-n", "10", "ffmpeg"]) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => spawn("ffmpeg", &[]),
        other => other,
    }
    .map_err(|e| cannot_start(e.to_string()))?;
    // stderr is read on its own thread so that a chatty ffmpeg cannot block on a full pipe.
    let mut stderr = child.stderr.take();
    let errors = std::thread::spawn(move || {
        let mut text = String::new();
        if let Some(e) = stderr.as_mut() {
            let _ = e.read_to_string(&mut text);
        }
        text
    });
    let mut cancelled = false;
    if let Some(stdout) = child.stdout.take() {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if let Some(done) = line.strip_prefix("frame=").and_then(|n| n.trim().parse::<usize>().ok()) {
                progress(done.min(frames), frames);
            }
            if cancel.load(Ordering::Relaxed) {
                cancelled = true;
                let _ = child.kill();
                break;
            }
        }
    }
    let status = child.wait().map_err(|e| Error::video(source, format!("ffmpeg: {e}")))?;
    let errors = errors.join().unwrap_or_default();
    if cancelled || cancel.load(Ordering::Relaxed) {
        return Ok(false);
    }
    if status.code() == Some(127) {
        // nice could not find ffmpeg.
        return Err(cannot_start(errors.trim().to_string()));
    }
    if !status.success() {
        let tail: Vec<&str> = errors.lines().rev().take(4).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        return Err(Error::video(source, format!("ffmpeg could not make its proxy ({status}): {}", tail.join(" / "))));
    }
    progress(frames, frames);
    Ok(true)
}

/// The source the app shows for a camera: `proxy` (a ready one, from [`proxy_state`]) when
/// given and it opens, else `source` itself (opened for seeking on `threads` decoding threads).
/// The second value is the proxy's path when it is the one opened.
pub fn open_for_viewing(
    source: &Path,
    proxy: Option<PathBuf>,
    threads: usize,
) -> Result<(Box<dyn FrameSource>, Option<PathBuf>)> {
    if let Some(proxy) = proxy {
        if let Ok(video) = FfmpegVideo::open(&proxy, threads) {
            return Ok((Box::new(video), Some(proxy)));
        }
    }
    Ok((super::open_source_for_seeking(source, threads)?, None))
}

/// The camera's ready proxy, if it has one (see [`proxy_state`]).
pub fn ready_proxy(root: &Path, camera: &str, source: &Path) -> Option<PathBuf> {
    match proxy_state(root, camera, source) {
        ProxyState::Ready(proxy) => Some(proxy),
        _ => None,
    }
}

/// What became of one camera in [`make_project_proxies`].
#[derive(Debug, Clone, PartialEq)]
pub enum ProxyOutcome {
    /// Made now.
    Made(ProxyReport),
    /// Its proxy was ready already (and `force` was not given).
    Ready(PathBuf),
    /// The camera reads a frame folder: nothing to do.
    FrameFolder,
}

/// Makes the proxies of the project's cameras named in `cameras` (all when empty) that are
/// missing or stale (all of them with `force`), one after another; `progress(camera, done,
/// total)`. Stops at the first error, which names the camera's file; `Ok` of what was done so far
/// when cancelled (the camera being encoded is left without a proxy).
pub fn make_project_proxies(
    project: &crate::project::Project,
    cameras: &[String],
    force: bool,
    progress: &mut dyn FnMut(&str, usize, usize),
    cancel: &AtomicBool,
) -> Result<Vec<(String, ProxyOutcome)>> {
    let chosen: Vec<&crate::project::CameraSpec> = if cameras.is_empty() {
        project.spec.cameras.iter().collect()
    } else {
        cameras.iter().map(|name| project.camera(name)).collect::<Result<_>>()?
    };
    let mut done = Vec::new();
    for camera in chosen {
        if cancel.load(Ordering::Relaxed) {
            break;
        }
        let source = project.resolve(&camera.source);
        if super::is_frame_folder(&source) {
            done.push((camera.name.clone(), ProxyOutcome::FrameFolder));
            continue;
        }
        if let (false, ProxyState::Ready(path)) = (force, proxy_state(&project.root, &camera.name, &source)) {
            done.push((camera.name.clone(), ProxyOutcome::Ready(path)));
            continue;
        }
        let name = camera.name.clone();
        match make_proxy(&project.root, &camera.name, &source, &mut |d, t| progress(&name, d, t), cancel)? {
            Some(report) => done.push((camera.name.clone(), ProxyOutcome::Made(report))),
            None => break,
        }
    }
    Ok(done)
}
