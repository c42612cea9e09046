//! `aviary synth`: writes the built-in synthetic aviary as a ready-to-open project.

use crate::synth::{generate, Progress, SynthConfig, VideoOutput};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::Mutex;

/// Arguments of `aviary synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The project folder to create (refused if it already holds a project).
    pub out_dir: PathBuf,
    /// Seed of every random choice; the same seed writes bit-identical files.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of birds.
    #[arg(long, default_value_t = 20)]
    pub birds: usize,
    /// Length of the scene, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Number of cameras (1–8; the first five follow the study's layout).
    #[arg(long, default_value_t = 5)]
    pub cameras: usize,
    /// Skip rendering: write calibration, ground truth and simulated detections only.
    #[arg(long)]
    pub no_video: bool,
    /// Write lossless PNG frame folders instead of MP4 videos (exact pixels, much larger).
    #[arg(long)]
    pub png: bool,
    /// Image size WIDTHxHEIGHT (default 1920x1080; smaller sizes scale the lenses).
    #[arg(long, value_name = "WxH")]
    pub size: Option<String>,
    /// Flights keep at least this distance (metres) from every other bird at every frame
    /// (default 0: flights ignore the other birds; see `birds.min_flight_separation_m`).
    #[arg(long, value_name = "M", default_value_t = 0.0)]
    pub min_flight_separation: f64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: SynthArgs) -> anyhow::Result<()> {
    let mut config = SynthConfig {
        seed: args.seed,
        birds: args.birds,
        duration_secs: args.seconds,
        cameras: args.cameras,
        ..Default::default()
    };
    config.render_video = !args.no_video;
    if !(args.min_flight_separation.is_finite() && args.min_flight_separation >= 0.0) {
        anyhow::bail!("--min-flight-separation must be a distance in metres ≥ 0, not {}", args.min_flight_separation);
    }
    config.bird.min_flight_separation_m = args.min_flight_separation;
    config.render.png_frames = args.png;
    if let Some(size) = &args.size {
        let parsed =
            size.split_once(['x', 'X']).and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
        let Some((w, h)) = parsed else {
            return Err(crate::Error::Usage(format!("--size must look like 1920x1080, got '{size}'")).into());
        };
        config.width_px = w;
        config.height_px = h;
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} frames").unwrap_or(ProgressStyle::default_bar()),
    );
    let last_stage = Mutex::new(String::new());
    let on_progress = |p: &Progress| {
        let mut last = last_stage.lock().unwrap_or_else(|e| e.into_inner());
        if *last != p.stage {
            bar.set_length(p.total as u64);
            bar.set_message(p.stage.clone());
            *last = p.stage.clone();
        }
        bar.set_position(p.done as u64);
    };
    let summary = generate(&args.out_dir, &config, &on_progress)?;
    bar.finish_and_clear();
    if args.json {
        return super::print_json(&summary);
    }
    let video = match &summary.video {
        VideoOutput::Mp4 { fourcc } => format!("MP4 ({fourcc})"),
        VideoOutput::Frames => "PNG frame folders".into(),
        VideoOutput::None => "none (--no-video)".into(),
    };
    println!(
        "wrote a synthetic aviary to {}: {} cameras × {} frames, {} birds; video: {video}",
        summary.root.display(),
        summary.cameras.len(),
        summary.frames,
        summary.birds
    );
    println!(
        "  {} ground-truth boxes, {} simulated detections ({} false positives); static scene {:.2} s per camera ({:.1} s CPU), {:.1} ms CPU per frame, {:.1} s in all",
        summary.gt_boxes,
        summary.detections,
        summary.false_positives,
        summary.static_secs_per_camera,
        summary.static_cpu_secs_per_camera,
        summary.frame_render_secs * 1000.0,
        summary.total_secs
    );
    Ok(())
}
