//! The worker thread: owns the project's frame sources and decodes frames on request. The UI sends
//! [`Command`]s and drains [`Event`]s each frame; the worker wakes the UI with `request_repaint`.

use crate::project::{ImagePoints, Project};
use crate::video::{open_camera, to_rgba, FrameSource, SourceInfo};
use crossbeam_channel::{Receiver, Sender};
use std::path::PathBuf;

/// What the UI asks of the worker.
#[derive(Debug)]
pub enum Command {
    OpenProject(PathBuf),
    /// Decode `camera`'s frame for project frame `frame` (offset applied by the worker).
    LoadFrame {
        camera: usize,
        frame: usize,
    },
}

/// A decoded frame ready for a texture.
#[derive(Debug)]
pub struct DecodedFrame {
    pub camera: usize,
    pub frame: usize,
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

/// What the worker reports.
#[derive(Debug)]
pub enum Event {
    ProjectOpened {
        project: Box<Project>,
        sources: Vec<Option<SourceInfo>>,
        landmarks: ImagePoints,
        problems: Vec<String>,
    },
    Frame(DecodedFrame),
    Error(String),
}

/// The UI's end of the worker.
pub struct WorkerHandle {
    pub commands: Sender<Command>,
    pub events: Receiver<Event>,
}

/// Starts the worker thread; `wake` is called after each event (the UI's repaint request).
pub fn spawn(wake: impl Fn() + Send + 'static) -> WorkerHandle {
    let (cmd_tx, cmd_rx) = crossbeam_channel::unbounded::<Command>();
    let (evt_tx, evt_rx) = crossbeam_channel::unbounded::<Event>();
    std::thread::Builder::new()
        .name("aviary-worker".into())
        .spawn(move || worker_loop(cmd_rx, evt_tx, wake))
        .expect("spawn worker thread");
    WorkerHandle { commands: cmd_tx, events: evt_rx }
}

struct State {
    project: Option<Project>,
    sources: Vec<Option<Box<dyn FrameSource>>>,
}

fn worker_loop(commands: Receiver<Command>, events: Sender<Event>, wake: impl Fn()) {
    let mut state = State { project: None, sources: Vec::new() };
    while let Ok(first) = commands.recv() {
        // Coalesce: of several frame requests for one camera, only the newest matters.
        let mut batch = vec![first];
        batch.extend(commands.try_iter());
        let mut latest: Vec<Option<usize>> = Vec::new();
        for cmd in batch {
            match cmd {
                Command::OpenProject(path) => {
                    latest.clear();
                    let event = open(&mut state, &path);
                    let _ = events.send(event);
                    wake();
                }
                Command::LoadFrame { camera, frame } => {
                    if latest.len() <= camera {
                        latest.resize(camera + 1, None);
                    }
                    latest[camera] = Some(frame);
                }
            }
        }
        for (camera, frame) in latest.iter().enumerate() {
            if let Some(frame) = frame {
                let event = load(&mut state, camera, *frame);
                let _ = events.send(event);
                wake();
            }
        }
    }
}

fn open(state: &mut State, path: &std::path::Path) -> Event {
    let project = match Project::open(path) {
        Ok(p) => p,
        Err(e) => return Event::Error(format!("{e:#}")),
    };
    let mut problems = Vec::new();
    let mut infos = Vec::new();
    state.sources = project
        .spec
        .cameras
        .iter()
        .map(|c| match open_camera(&project, c) {
            Ok(s) => {
                infos.push(Some(s.info().clone()));
                Some(s)
            }
            Err(e) => {
                problems.push(format!("camera {}: {e:#}", c.name));
                infos.push(None);
                None
            }
        })
        .collect();
    let landmarks = match ImagePoints::load(&project.layout().landmarks) {
        Ok(l) => l,
        Err(e) => {
            problems.push(format!("{e:#}"));
            ImagePoints::default()
        }
    };
    state.project = Some(project.clone());
    Event::ProjectOpened { project: Box::new(project), sources: infos, landmarks, problems }
}

fn load(state: &mut State, camera: usize, frame: usize) -> Event {
    let Some(project) = &state.project else {
        return Event::Error("no project is open".into());
    };
    let Some(Some(source)) = state.sources.get_mut(camera) else {
        return Event::Error(format!("camera {camera} has no usable source"));
    };
    let offset = project.spec.cameras[camera].frame_offset;
    let index = frame as i64 + offset;
    if index < 0 {
        return Event::Error(format!(
            "camera {}: frame {frame} is before its first frame (offset {offset})",
            project.spec.cameras[camera].name
        ));
    }
    match source.read(index as usize).and_then(|m| to_rgba(&m)) {
        Ok((width, height, rgba)) => Event::Frame(DecodedFrame { camera, frame, width, height, rgba }),
        Err(e) => Event::Error(format!("camera {}: {e:#}", project.spec.cameras[camera].name)),
    }
}
