//! `aviary bench`: measures decoding, each pipeline stage and the full pipeline on a project in
//! one process (see `crate::bench`), optionally also random seeks and the Voronoi rebuild, and
//! prints the ratios the performance targets are stated in.

use crate::bench::{
    camera_seek_benchmark, seek_benchmark, voronoi_benchmark, BenchOptions, BenchReport, CameraSeekBench, ReaderMode,
    SeekBench, SeekReader, VoronoiBench,
};
use crate::project::Project;
use crate::video::proxy::ready_proxy;
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;

/// Arguments of `aviary bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    pub project: PathBuf,
    /// Number of frames to measure.
    #[arg(long, default_value_t = 100)]
    pub frames: usize,
    /// First frame.
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Only these cameras, comma-separated names (e.g. GoPro3,GoPro4).
    #[arg(long, value_name = "A,B,…")]
    pub cameras: Option<String>,
    /// How frames are decoded: read-ahead threads (as `aviary run`) or inline (the old way).
    #[arg(long, value_enum, default_value_t = ReaderMode::Prefetch)]
    pub reader: ReaderMode,
    /// What decodes the frames: grey through FFmpeg (as `aviary run`: the luma plane, no colour
    /// conversion) or BGR through OpenCV's VideoCapture (the earlier way, for comparison).
    #[arg(long, value_enum, default_value_t = crate::video::PipelineDecoding::Grey)]
    pub decoding: crate::video::PipelineDecoding,
    /// Sample resident memory every N frames of the full run.
    #[arg(long, default_value_t = 10)]
    pub rss_every: usize,
    /// Also time N random seeks in the first selected camera's video (0 = skip).
    #[arg(long, default_value_t = 0)]
    pub seeks: usize,
    /// Decoding threads of the FFmpeg reader in the seek benchmark, comma-separated to compare
    /// several in one run (0 = as many as the machine has, what the app scrubs with).
    #[arg(long, value_name = "N,…", default_value = "0", value_delimiter = ',')]
    pub seek_threads: Vec<usize>,
    /// Also time N seeded jumps of every selected camera to the same frame, as the app's views
    /// need them, and N consecutive frames (playing): one camera after another with each video
    /// decoded on all cores (the app before 2026-12-14), at once with one decoding thread per
    /// video (the app now), and at once on all cores (0 = skip).
    #[arg(long, default_value_t = 0)]
    pub camera_seeks: usize,
    /// Also time N Voronoi rebuilds per camera after a simulated landmark drag (0 = skip).
    #[arg(long, default_value_t = 0)]
    pub voronoi: usize,
    /// Only the full-pipeline phase (long memory curves).
    #[arg(long)]
    pub full_only: bool,
    /// SIFT on every box, also those the live tracks claimed (`tracking.sift_claimed_boxes`; a run
    /// describes only the unclaimed ones by default): for comparing, and for match statistics
    /// over every box.
    #[arg(long)]
    pub sift_claimed_boxes: bool,
    /// SIFT also on the boxes no box of another view could pair with
    /// (`matching.sift_unpairable_boxes`; a run leaves them out by default).
    #[arg(long)]
    pub sift_unpairable_boxes: bool,
    /// Skip the pipeline phases (only seeks / Voronoi).
    #[arg(long)]
    pub no_pipeline: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Output {
    #[serde(skip_serializing_if = "Option::is_none")]
    pipeline: Option<BenchReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    seeks: Option<SeekOutput>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    camera_seeks: Vec<CameraSeekBench>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    voronoi: Vec<VoronoiBench>,
}

#[derive(Serialize)]
struct SeekOutput {
    video: PathBuf,
    /// The same seeded frames read by OpenCV's reader and by the FFmpeg shim the app scrubs with.
    readers: Vec<SeekBench>,
    /// Mean wall time of the OpenCV reader's seeks over the FFmpeg shim's (the first thread count).
    wall_ratio_opencv_over_ffmpeg: f64,
    /// The camera's seeking proxy, when it has a ready one, and the same frames read from it by
    /// the FFmpeg shim at each thread count.
    proxy: Option<PathBuf>,
    proxy_readers: Vec<SeekBench>,
    /// The FFmpeg shim's mean (and max) seek wall time in the original over the proxy's.
    wall_ratio_original_over_proxy: Option<f64>,
    max_ratio_original_over_proxy: Option<f64>,
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    let mut project = Project::open(&args.project)?;
    let cameras: Option<Vec<String>> =
        args.cameras.as_deref().map(|t| t.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect());
    if let Some(names) = &cameras {
        crate::bench::select_cameras(&mut project, names)?;
    }
    let pipeline = if args.no_pipeline {
        None
    } else {
        let options = BenchOptions {
            start_frame: args.start,
            frames: args.frames,
            cameras: None,
            rss_every: args.rss_every,
            reader: args.reader,
            decoding: args.decoding,
            full_only: args.full_only,
            sift_claimed_boxes: args.sift_claimed_boxes,
            sift_unpairable_boxes: args.sift_unpairable_boxes,
        };
        Some(crate::bench::run(project.clone(), &options)?)
    };
    let seeks = if args.seeks > 0 {
        let cam =
            project.spec.cameras.first().ok_or_else(|| crate::Error::Usage("the project has no cameras".into()))?;
        let video = project.resolve(&cam.source);
        if args.seek_threads.is_empty() {
            return Err(crate::Error::Usage("--seek-threads needs at least one thread count".into()).into());
        }
        let mut readers = vec![seek_benchmark(&video, args.seeks, 7, SeekReader::Opencv, 0)?];
        for &threads in &args.seek_threads {
            readers.push(seek_benchmark(&video, args.seeks, 7, SeekReader::Ffmpeg, threads)?);
        }
        let wall_ratio_opencv_over_ffmpeg = readers[0].wall.mean_ms / readers[1].wall.mean_ms.max(1e-9);
        // The same frames in the camera's seeking proxy, when it has one.
        let mut proxy_readers = Vec::new();
        let mut proxy = None;
        if let Some(path) = ready_proxy(&project.root, &cam.name, &video) {
            for &threads in &args.seek_threads {
                proxy_readers.push(seek_benchmark(&path, args.seeks, 7, SeekReader::Ffmpeg, threads)?);
            }
            proxy = Some(path);
        }
        let wall_ratio_original_over_proxy =
            proxy_readers.first().map(|p| readers[1].wall.mean_ms / p.wall.mean_ms.max(1e-9));
        let max_ratio_original_over_proxy =
            proxy_readers.first().map(|p| readers[1].wall.max_ms / p.wall.max_ms.max(1e-9));
        Some(SeekOutput {
            video,
            readers,
            wall_ratio_opencv_over_ffmpeg,
            proxy,
            proxy_readers,
            wall_ratio_original_over_proxy,
            max_ratio_original_over_proxy,
        })
    } else {
        None
    };
    let mut camera_seeks = Vec::new();
    if args.camera_seeks > 0 {
        let now = crate::video::seeking_threads(project.spec.cameras.len());
        let proxies = project
            .spec
            .cameras
            .iter()
            .all(|c| ready_proxy(&project.root, &c.name, &project.resolve(&c.source)).is_some());
        for playing in [false, true] {
            for (at_once, threads) in [(false, 0), (true, now), (true, 0)] {
                let n = args.camera_seeks;
                camera_seeks.push(camera_seek_benchmark(&project, n, 7, playing, at_once, threads, false)?);
            }
            if proxies {
                // The app's way (at once, its threads) on the seeking proxies.
                camera_seeks.push(camera_seek_benchmark(&project, args.camera_seeks, 7, playing, true, now, true)?);
            }
        }
    }
    let voronoi = if args.voronoi > 0 { voronoi_benchmark(&project, args.voronoi, 11)? } else { Vec::new() };
    let out = Output { pipeline, seeks, camera_seeks, voronoi };
    if args.json {
        return super::print_json(&out);
    }
    if let Some(r) = &out.pipeline {
        print_pipeline(r);
    }
    if let Some(s) = &out.seeks {
        for r in &s.readers {
            let threads = r.threads.map(|t| format!(", {t} threads")).unwrap_or_default();
            println!(
                "random seeks in {} ({} seeks, {:?} reader{threads}): {}",
                s.video.display(),
                r.wall.count,
                r.reader,
                seek_figures(r)
            );
        }
        println!("seek wall time, OpenCV / FFmpeg reader: {:.2}×", s.wall_ratio_opencv_over_ffmpeg);
        for r in &s.proxy_readers {
            println!(
                "the same seeks in its proxy {} ({} threads): {}",
                s.proxy.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
                r.threads.unwrap_or(0),
                seek_figures(r)
            );
        }
        if let (Some(mean), Some(max)) = (s.wall_ratio_original_over_proxy, s.max_ratio_original_over_proxy) {
            println!("seek wall time, original / proxy (first thread count): mean {mean:.2}×, max {max:.2}×");
        }
    }
    for c in &out.camera_seeks {
        let how = match (c.at_once, c.proxies) {
            (true, true) => "at once, seeking proxies",
            (true, false) => "at once",
            (false, _) => "one after another",
        };
        let what = if c.playing { "consecutive frames" } else { "jumps to one frame" };
        println!(
            "all {} cameras, {} {what} ({how}, {} decoding threads per video): wall mean {:.1} ms, max {:.1} ms · CPU mean {:.1} ms",
            c.cameras, c.wall.count, c.threads, c.wall.mean_ms, c.wall.max_ms, c.cpu.mean_ms
        );
    }
    for v in &out.voronoi {
        println!(
            "Voronoi rebuild {} ({} landmarks, {} drags): mean {:.3} ms, max {:.3} ms",
            v.camera, v.landmarks, v.rebuild.count, v.rebuild.mean_ms, v.rebuild.max_ms
        );
    }
    Ok(())
}

/// A seek benchmark's timings as one line's tail (wall, CPU, frames decoded per seek).
fn seek_figures(r: &SeekBench) -> String {
    let (w, c) = (&r.wall, &r.cpu);
    let decoded = r.decoded_frames_mean.map(|d| format!(" · {d:.1} frames decoded per seek")).unwrap_or_default();
    format!(
        "wall mean {:.1} ms, max {:.1} ms, min {:.1} ms · CPU mean {:.1} ms, max {:.1} ms{decoded}",
        w.mean_ms, w.max_ms, w.min_ms, c.mean_ms, c.max_ms
    )
}

fn print_pipeline(r: &BenchReport) {
    println!(
        "project {} · cameras {} · frames {}..{} · {} pair(s) · {:.1} boxes per camera-frame · {} threads · reader {:?} · decoding {:?}",
        r.project,
        r.cameras.join(","),
        r.frames[0],
        r.frames[1],
        r.pairs,
        r.boxes_per_camera_frame,
        r.threads,
        r.reader,
        r.decoding
    );
    for w in &r.warnings {
        println!("  note: {w}");
    }
    println!(
        "{:<26} {:>9} {:>9} {:>12} {:>12} {:>14}",
        "phase", "wall s", "CPU s", "wall ms/fr", "CPU ms/fr", "cam-frames/s"
    );
    for (name, p) in
        [("(a) decode only", &r.decode_only), ("(b) pipeline, stage hooks", &r.staged), ("(c) full pipeline", &r.full)]
    {
        println!(
            "{:<26} {:>9.2} {:>9.2} {:>12.1} {:>12.1} {:>14.1}",
            name, p.wall_secs, p.cpu_secs, p.wall_ms_per_frame, p.cpu_ms_per_frame, p.camera_frames_per_sec
        );
    }
    let s = &r.stage_ms;
    println!("stages, thread-CPU ms (decode/masking/SIFT per camera-frame, the rest per frame):");
    println!(
        "  decode {:.2} · masking {:.2} · SIFT {:.2} · matching {:.2} · rejection {:.3} · clustering {:.3} · triangulation {:.3} · tracking {}",
        s.decode,
        s.masking,
        s.sift,
        s.matching,
        s.rejection,
        s.clustering,
        s.triangulation,
        if r.tracking { format!("{:.3}", s.tracking) } else { "(not run)".into() }
    );
    let (ran, reused) = (r.stage_totals.sift_crops, r.stage_totals.reused_crops);
    let m = &r.matching;
    println!(
        "  full run: {}{}",
        crate::matching::stats::sift_boxes_note(m.boxes, m.described_boxes, m.unpairable_boxes),
        if m.described_boxes < m.boxes {
            " (--sift-claimed-boxes and --sift-unpairable-boxes describe them too)"
        } else {
            ""
        }
    );
    if reused > 0 {
        println!(
            "  SIFT ran on {ran} crops; {reused} unchanged crops ({:.1} %) reused an earlier frame's keypoints",
            100.0 * reused as f64 / (ran + reused).max(1) as f64
        );
    }
    println!(
        "full / decode-only: {:.2}× wall, {:.2}× CPU · CPU per frame {:.1} ms end to end · peak RSS {}",
        r.full_over_decode_wall,
        r.full_over_decode_cpu,
        r.full.cpu_ms_per_frame,
        r.peak_rss_mib.map(|m| format!("{m:.0} MiB")).unwrap_or_else(|| "n/a".into())
    );
    let m = &r.matching;
    let kps: Vec<String> = m.keypoints.iter().map(|(c, k)| format!("{c} {:.1}", k.mean)).collect();
    let a = &m.all_pairs;
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "n/a".into());
    println!("keypoints per camera-frame: {}", kps.join(" · "));
    println!(
        "matches (all pairs): {} putative, {} kept, {} box correspondences · initial precision {} · precision {} · recall {} · box precision {} · bird precision {}",
        a.counts.initial,
        a.counts.kept,
        a.counts.box_correspondences,
        opt(a.initial_precision),
        opt(a.precision),
        opt(a.recall),
        opt(a.box_precision),
        opt(m.birds.precision())
    );
    if !r.rss_curve.is_empty() {
        let curve: Vec<String> = r.rss_curve.iter().map(|p| format!("{}:{:.0}", p.frame, p.rss_mib)).collect();
        println!("RSS MiB by frame: {}", curve.join(" "));
    }
}
