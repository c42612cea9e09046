//! `aviary proxy`: seeking proxies of a project's videos for the app (see `video::proxy`).

use crate::project::Project;
use crate::video::proxy::{make_project_proxies, proxy_state, ProxyOutcome, ProxyState};
use clap::Args;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

#[derive(Debug, Args)]
pub struct ProxyArgs {
    pub project: PathBuf,
    /// Only this camera; repeat for several (default: every camera).
    #[arg(long = "camera", value_name = "NAME")]
    pub cameras: Vec<String>,
    /// Remake proxies that are ready.
    #[arg(long)]
    pub force: bool,
    /// Only say which cameras have a usable proxy.
    #[arg(long)]
    pub status: bool,
}

pub fn run(args: ProxyArgs) -> anyhow::Result<()> {
    let project = Project::open(&args.project)?;
    if args.status {
        for camera in &project.spec.cameras {
            if !args.cameras.is_empty() && !args.cameras.contains(&camera.name) {
                continue;
            }
            let source = project.resolve(&camera.source);
            let state = match proxy_state(&project.root, &camera.name, &source) {
                ProxyState::Ready(path) => format!("ready ({})", path.display()),
                ProxyState::Missing => "none".to_string(),
                ProxyState::Stale(why) => format!("stale: {why}"),
            };
            println!("{}: {state}", camera.name);
        }
        return Ok(());
    }
    let mut bars = super::CameraBars::new(false);
    let started = std::time::Instant::now();
    let outcomes = make_project_proxies(
        &project,
        &args.cameras,
        args.force,
        &mut |camera, done, total| bars.update(camera, done, total),
        &AtomicBool::new(false),
    )?;
    bars.finish();
    for (camera, outcome) in outcomes {
        match outcome {
            ProxyOutcome::Made(r) => println!(
                "{camera}: made {} ({} frames, {:.1} MB; the source is {:.1} MB)",
                r.video.display(),
                r.frames,
                r.bytes as f64 / 1e6,
                r.source_bytes as f64 / 1e6
            ),
            ProxyOutcome::Ready(path) => println!("{camera}: ready already ({}; --force remakes it)", path.display()),
            ProxyOutcome::FrameFolder => println!("{camera}: reads a frame folder, which needs no proxy"),
        }
    }
    println!("in {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
