//! `aviary debug` (hidden): tools for testing the program itself, not for users' data.
//!
//! `save-loop` rewrites a project's `project.toml` and landmark file through the engine's real save
//! functions ([`Project::save`], [`ImagePoints::save`]), alternating between two known states, so
//! that a test can SIGKILL it at random moments and check that every file still loads and holds
//! one state or the other (see tests/reliability.rs).

use crate::project::{ImagePoint, ImagePoints, Project, ProjectSpec};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum DebugCommand {
    /// Save PROJECT repeatedly, alternating its project.toml and landmark file between two known
    /// states (A, B); for crash-safety tests.
    SaveLoop {
        project: PathBuf,
        /// How many saves (each rewrites both files).
        #[arg(long, default_value_t = 1000)]
        iterations: u64,
    },
}

pub fn run(command: DebugCommand) -> anyhow::Result<()> {
    match command {
        DebugCommand::SaveLoop { project, iterations } => save_loop(&project, iterations),
    }
}

/// One of the two states the save loop alternates between.
#[derive(Debug, Clone, PartialEq)]
pub struct SaveLoopState {
    pub spec: ProjectSpec,
    pub landmarks: ImagePoints,
}

/// Number of landmark names in state A (state B has more, so the files differ in size too).
const NAMES_A: usize = 40;
const NAMES_B: usize = 64;

/// The two states (A = 0, B = 1) of a project: its own spec with a fixed name and landmark list,
/// and landmarks for every camera (cameras `cam0`, `cam1` when the project has none).
pub fn save_loop_states(base: &ProjectSpec) -> [SaveLoopState; 2] {
    let cameras: Vec<String> = if base.cameras.is_empty() {
        vec!["cam0".into(), "cam1".into()]
    } else {
        base.cameras.iter().map(|c| c.name.clone()).collect()
    };
    let state = |tag: &str, n_names: usize, scale: f64| {
        let mut spec = base.clone();
        spec.name = format!("save-loop state {tag}");
        spec.landmark_names = (0..n_names).map(|i| format!("landmark-{tag}-{i:03}")).collect();
        let mut landmarks = ImagePoints::default();
        for (c, camera) in cameras.iter().enumerate() {
            for (i, name) in spec.landmark_names.iter().enumerate() {
                let point = if (i + c) % 7 == 3 {
                    ImagePoint::Skipped
                } else {
                    ImagePoint::Placed { x_px: scale * (i as f64 + 0.25), y_px: scale * (c as f64 * 100.0 + i as f64) }
                };
                landmarks.set(camera, name, point);
            }
        }
        SaveLoopState { spec, landmarks }
    };
    [state("A", NAMES_A, 1.5), state("B", NAMES_B, 2.75)]
}

fn save_loop(root: &std::path::Path, iterations: u64) -> anyhow::Result<()> {
    let mut project = Project::open(root)?;
    let states = save_loop_states(&project.spec);
    let landmarks_path = project.layout().landmarks;
    for i in 0..iterations {
        let state = &states[(i % 2) as usize];
        project.spec = state.spec.clone();
        project.save()?;
        state.landmarks.save(&landmarks_path)?;
    }
    Ok(())
}
