//! The desktop app (eframe/egui on wgpu). The UI thread only draws and handles input; opening and
//! saving projects, decoding frames and solving run on worker threads (`worker.rs`) reached
//! through command and event channels.
//!
//! - `app.rs`: the window's panels, turning the views' actions into edits and jobs.
//! - `session.rs`: an open project's runtime state (cameras, frame, selections, solves).
//! - `document.rs`: the edited project files, undoable edits and history, save and autosave.
//! - `state.rs`: persisted interface preferences.
//! - `worker.rs`, `frame_cache.rs`: background threads, decoded-frame cache and read-ahead.
//! - `runs.rs`: the project's run folders, a loaded run (with its identity corrections applied),
//!   a run in progress.
//! - `views/`: camera view, landmark list, calibration, parameters, project, scrubber, runs,
//!   3D trajectories (`tracks3d.rs`), ID-switch review and swimlanes (`review.rs`), run report,
//!   box annotation for fine-tuning a detector (`annotate.rs`).

pub mod app;
pub mod document;
pub mod frame_cache;
pub mod runs;
pub mod session;
pub mod state;
pub mod views;
pub mod worker;

pub use app::{AviaryApp, PlaySmoke, SmokeTest};
use std::path::PathBuf;

/// How to start the app.
#[derive(Debug, Clone, Default)]
pub struct GuiOptions {
    /// A project folder (or its project.toml) to open.
    pub project: Option<PathBuf>,
    /// Render, write a screenshot and exit (a smoke test of the real window).
    pub smoke: Option<SmokeTest>,
}

/// Every allocation of 4 MiB or more (a decoded 1080p frame is 6–8 MB) gets a mapping of its
/// own, returned to the system when freed. glibc's default threshold rises each time such a
/// block is freed, after which the frames the decoding threads allocate and the cache frees come
/// from its heaps, which fragment: over two minutes of five-camera playback (`aviary gui
/// --play`) resident memory wandered between 1.9 and 2.3 GB, drifting up ≈ 33 MiB per 1000
/// frames; with the threshold fixed it stays at 1.52 GB (±4 MiB) once the frame cache is full.
fn keep_large_blocks_mapped() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes a setting of the allocator; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 4 << 20);
    }
}

/// Initial window size, points.
pub const WINDOW_SIZE: [f32; 2] = [1400.0, 900.0];

/// Opens the app window.
pub fn run(options: GuiOptions) -> anyhow::Result<()> {
    keep_large_blocks_mapped();
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size(WINDOW_SIZE).with_title("aviary"),
        ..Default::default()
    };
    let smoke = options.smoke.clone();
    eframe::run_native(
        "aviary",
        native,
        Box::new(move |cc| {
            // A smoke test leaves the user's preferences alone.
            let mut app = match &smoke {
                Some(_) => AviaryApp::new(cc.egui_ctx.clone(), None),
                None => AviaryApp::with_default_config(cc.egui_ctx.clone()),
            };
            if let Some(s) = smoke {
                app.set_smoke_test(s);
            }
            if let Some(p) = options.project {
                app.open_project(p);
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| {
        anyhow::anyhow!(
            "cannot open the app window: {e} (is a display available? on a server use the CLI, or run under xvfb-run)"
        )
    })
}
