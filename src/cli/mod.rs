//! The command line: clap arguments → resolved inputs → engine calls. `main` maps errors to exit
//! codes (1: bad data or a failed step, 2: bad usage).

pub mod bands;
pub mod batch;
mod bench;
pub mod calibrate;
pub mod debug;
pub mod detect;
pub mod eval;
mod match_cmd;
pub mod memory;
mod project_cmd;
pub mod proxy;
pub mod run_cmd;
mod synth;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// aviary — identity-consistent 3D trajectories of similar small birds from synchronized videos.
#[derive(Debug, Parser)]
#[command(name = "aviary", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Open the desktop app (the default when no command is given).
    Gui {
        /// A project folder (or its project.toml) to open.
        project: Option<PathBuf>,
        /// Smoke test: write a PNG screenshot of the window to PATH, then exit.
        #[arg(long, value_name = "PATH")]
        screenshot: Option<PathBuf>,
        /// Smoke test: exit after drawing N frames once the project's frames are shown.
        #[arg(long, value_name = "N")]
        exit_after_frames: Option<u64>,
        /// Smoke test of playback: once the frames are shown, play the project from its first
        /// frame to its last (at the videos' rate, as the Play button does), then exit (after
        /// the screenshot, with --screenshot; --exit-after-frames does not apply).
        #[arg(long)]
        play: bool,
        /// With --play: write the app's resident memory (VmRSS) every 30 frames shown to this
        /// CSV (`frame,rss_mib`), a benchmark of memory over a long playback.
        #[arg(long, value_name = "PATH", requires = "play")]
        rss_csv: Option<PathBuf>,
    },
    /// Create a new project folder, optionally with cameras.
    New {
        /// The folder to create.
        dir: PathBuf,
        /// Project name (default: the folder's name).
        #[arg(long)]
        name: Option<String>,
        /// A camera source: a video file, a frame folder or a frame pattern; repeat for each
        /// camera. The camera is named after the file (or give NAME=PATH).
        #[arg(long = "camera", value_name = "[NAME=]PATH")]
        cameras: Vec<String>,
    },
    /// Check a project: its files parse, every camera's source opens and agrees with project.toml.
    Check {
        project: PathBuf,
        /// Also decode every frame to verify the containers' frame counts (slow).
        #[arg(long)]
        count_frames: bool,
        #[arg(long)]
        json: bool,
    },
    /// Cross-view matching statistics: keypoints, matches, rejection by each rule, and precision /
    /// recall against ground truth when the project has it.
    Match {
        project: PathBuf,
        /// Frame range `a..b` (end exclusive).
        #[arg(long, value_name = "A..B")]
        frames: Option<String>,
        /// Only this camera pair, `A,B`.
        #[arg(long, value_name = "A,B")]
        pair: Option<String>,
        /// Associate box centres without SIFT (the fast path).
        #[arg(long)]
        fast: bool,
        #[arg(long)]
        json: bool,
    },
    /// Write the built-in synthetic aviary (videos, calibration, landmarks, ground truth,
    /// simulated detections) as a ready-to-open project.
    Synth(synth::SynthArgs),
    /// Run the whole engine (matching, triangulation, tracking) and write a run folder.
    Run {
        project: PathBuf,
        /// Frame range `a..b` (end exclusive); default all frames.
        #[arg(long, value_name = "A..B")]
        frames: Option<String>,
        /// Output folder (default PROJECT/runs/run-YYYYMMDD-HHMMSS).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Associate box centres without SIFT (fast path for long runs; no video decoding).
        #[arg(long)]
        fast: bool,
        /// Only these cameras, comma-separated (default: the project's cameras in runs, all
        /// unless `in_runs = false`); the project file is not changed.
        #[arg(long, value_name = "A,B,…", value_delimiter = ',')]
        cameras: Option<Vec<String>>,
    },
    /// Camera calibration.
    Calibrate {
        #[command(subcommand)]
        command: calibrate::CalibrateCommand,
    },
    /// Batch processing in overlapping chunks, on Slurm or locally, and stitching the chunks.
    Batch {
        #[command(subcommand)]
        command: batch::BatchCommand,
    },
    /// Detect birds in each camera's frames (ONNX YOLO model or background subtraction), or
    /// import another tool's boxes; writes detections/<camera>.csv.
    Detect(detect::DetectArgs),
    /// Read the leg-band colours inside each detection box; writes detections/<camera>_bands.csv
    /// (with birds.csv, a run then names its tracks after the birds).
    Bands(bands::BandsArgs),
    /// Seeking proxies of the videos for the app: copies re-encoded for fast random access
    /// (PROJECT/proxies); the pipeline keeps reading the originals.
    Proxy(proxy::ProxyArgs),
    /// Benchmark: decode-only vs each pipeline stage vs the full pipeline, memory, seeks.
    Bench(bench::BenchArgs),
    /// Run the engine sampling resident memory every N frames (a long-run memory benchmark).
    Memory(memory::MemoryArgs),
    /// Tracking metrics (CLEAR-MOT, IDF1, HOTA, the paper's table) against ground truth.
    Eval(eval::EvalArgs),
    /// Tools for testing aviary itself (crash-safety loops); not for users' data.
    #[command(hide = true)]
    Debug {
        #[command(subcommand)]
        command: debug::DebugCommand,
    },
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => open_gui(None, None, None, None),
        Some(Command::Gui { project, screenshot, exit_after_frames, play, rss_csv }) => {
            open_gui(project, screenshot, exit_after_frames, play.then_some(rss_csv))
        }
        Some(Command::New { dir, name, cameras }) => project_cmd::new_project(&dir, name, &cameras),
        Some(Command::Check { project, count_frames, json }) => project_cmd::check(&project, count_frames, json),
        Some(Command::Calibrate { command }) => calibrate::run(command),
        Some(Command::Run { project, frames, out, fast, cameras }) => {
            let mut opened = crate::project::Project::open(&project)?;
            if let Some(names) = cameras {
                opened.set_run_cameras(&names)?;
            }
            if fast {
                opened.spec.params.matching.box_centre_association = true;
            }
            run_cmd::run_opened(opened, frames.as_deref(), out, false).map(|_| ())
        }
        Some(Command::Match { project, frames, pair, fast, json }) => {
            match_cmd::run(&project, frames.as_deref(), pair.as_deref(), fast, json)
        }
        Some(Command::Eval(args)) => eval::run(args),
        Some(Command::Batch { command }) => batch::run(command),
        Some(Command::Synth(args)) => synth::run(args),
        Some(Command::Detect(args)) => detect::run(args),
        Some(Command::Bands(args)) => bands::run(args),
        Some(Command::Bench(args)) => bench::run(args),
        Some(Command::Proxy(args)) => proxy::run(args),
        Some(Command::Memory(args)) => memory::run(args),
        Some(Command::Debug { command }) => debug::run(command),
    }
}

#[cfg(feature = "gui")]
fn open_gui(
    project: Option<PathBuf>,
    screenshot: Option<PathBuf>,
    exit_after_frames: Option<u64>,
    play: Option<Option<PathBuf>>,
) -> anyhow::Result<()> {
    let smoke =
        (screenshot.is_some() || exit_after_frames.is_some() || play.is_some()).then(|| crate::gui::SmokeTest {
            screenshot,
            exit_after_frames: exit_after_frames.unwrap_or(if play.is_some() { u64::MAX } else { 10 }),
            play: play.map(|rss_csv| crate::gui::PlaySmoke { rss_csv }),
        });
    crate::gui::run(crate::gui::GuiOptions { project, smoke })
}

#[cfg(not(feature = "gui"))]
fn open_gui(
    _project: Option<PathBuf>,
    _screenshot: Option<PathBuf>,
    _exit: Option<u64>,
    _play: Option<Option<PathBuf>>,
) -> anyhow::Result<()> {
    Err(crate::Error::Usage(
        "this aviary was built without the desktop app (feature 'gui'); use its commands, see `aviary --help`".into(),
    )
    .into())
}

/// The message of an error with its causes, each cause once (a cause already quoted in the
/// message above it is not repeated).
pub fn error_text(err: &anyhow::Error) -> String {
    let mut text = err.to_string();
    for cause in err.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

/// Whether an error is the user's usage mistake (exit code 2) rather than bad data (1).
pub fn exit_code(err: &anyhow::Error) -> i32 {
    match err.downcast_ref::<crate::Error>() {
        Some(crate::Error::Usage(_)) => 2,
        _ => 1,
    }
}

/// A progress bar per camera in turn, in frames: a camera's bar starts with its first report
/// and the previous one is cleared (`hidden`: none is drawn, for `--json`).
pub(crate) struct CameraBars {
    bar: Option<(String, indicatif::ProgressBar)>,
    hidden: bool,
}

impl CameraBars {
    pub(crate) fn new(hidden: bool) -> Self {
        Self { bar: None, hidden }
    }

    pub(crate) fn update(&mut self, camera: &str, done: usize, total: usize) {
        if self.bar.as_ref().is_none_or(|(c, _)| c != camera) {
            self.finish();
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template("{msg:>10} {bar:40} {pos}/{len} frames, eta {eta}")
                    .unwrap_or(indicatif::ProgressStyle::default_bar()),
            );
            b.set_message(camera.to_string());
            if self.hidden {
                b.set_draw_target(indicatif::ProgressDrawTarget::hidden());
            }
            self.bar = Some((camera.to_string(), b));
        }
        if let Some((_, b)) = &self.bar {
            b.set_position(done as u64);
        }
    }

    pub(crate) fn finish(&mut self) {
        if let Some((_, b)) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

/// Prints a value as pretty JSON on stdout.
pub(crate) fn print_json<T: serde::Serialize>(value: &T) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string_pretty(value)?);
    Ok(())
}
