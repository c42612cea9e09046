//! The desktop app (eframe/egui on wgpu). The UI thread only draws and handles input; opening
//! projects and decoding frames run on a worker thread that owns the frame sources
//! (`worker.rs`), reached through command and event channels.

pub mod app;
pub mod worker;

pub use app::AviaryApp;
use std::path::PathBuf;

/// Opens the app window, optionally on a project.
pub fn run(project: Option<PathBuf>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1400.0, 900.0]).with_title("aviary"),
        ..Default::default()
    };
    eframe::run_native(
        "aviary",
        options,
        Box::new(move |cc| {
            let mut app = AviaryApp::new(cc.egui_ctx.clone());
            if let Some(p) = project {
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
