//! Reliability: crash-safe saves (SIGKILL at random moments while a project is saved in a loop)
//! and damaged videos (truncated, corrupt mid-stream, a camera shorter than the others).

use crate::common::{tempdir, Rng};
use aviary::cli::debug::save_loop_states;
use aviary::project::{CameraSpec, ImagePoints, Project};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, SystemTime};

const AVIARY: &str = env!("CARGO_BIN_EXE_aviary");

/// Temporary files (`.NAME.*.tmp`) left in a folder, by target name.
fn temp_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n.ends_with(".tmp"))
        .collect()
}

fn mtime(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// 100 SIGKILLs at seeded random moments of `aviary debug save-loop`: after each, project.toml and
/// the landmark file both load and each equals state A or state B exactly, and at most one
/// temporary file per target is ever left behind.
#[test]
fn sigkill_during_saves_never_loses_a_project() {
    let dir = tempdir();
    let mut project = Project::create(dir.path(), "kill test").unwrap();
    for name in ["north", "south", "east"] {
        project.spec.cameras.push(CameraSpec {
            name: name.into(),
            source: format!("{name}.mp4"),
            frame_offset: 0,
            fps: 30.0,
            width: 1920,
            height: 1080,
            in_runs: true,
        });
    }
    project.save().unwrap();
    let states = save_loop_states(&project.spec);
    assert_ne!(states[0], states[1]);
    let landmarks_path = project.layout().landmarks;
    // Start from state A, so every moment of the loop has a known previous state.
    project.spec = states[0].spec.clone();
    project.save().unwrap();
    states[0].landmarks.save(&landmarks_path).unwrap();

    let mut rng = Rng::new(10);
    let (mut kills, mut kills_while_saving, mut seen_a, mut seen_b) = (0, 0, 0, 0);
    for round in 0..100 {
        let before = (mtime(&dir.path().join("project.toml")), mtime(&landmarks_path));
        let mut child = Command::new(AVIARY)
            .args(["debug", "save-loop"])
            .arg(dir.path())
            .args(["--iterations", "1000000"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Wait until the loop has saved once (process start-up varies with load), then kill it at a
        // random moment of the following 40 ms — a few dozen saves of both files.
        let started = std::time::Instant::now();
        while mtime(&dir.path().join("project.toml")) == before.0 && started.elapsed() < Duration::from_secs(20) {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        std::thread::sleep(Duration::from_micros((rng.uniform() * 40_000.0) as u64));
        match child.try_wait().unwrap() {
            // It must not stop on its own: a million saves outlast any delay here.
            Some(status) => {
                let out = child.wait_with_output().unwrap();
                panic!("round {round}: save loop exited early ({status}): {}", String::from_utf8_lossy(&out.stderr));
            }
            None => {
                child.kill().unwrap(); // SIGKILL on Unix
                child.wait().unwrap();
                kills += 1;
            }
        }
        let after = (mtime(&dir.path().join("project.toml")), mtime(&landmarks_path));
        if after != before {
            kills_while_saving += 1;
        }

        let opened = Project::open(dir.path()).unwrap_or_else(|e| panic!("round {round}: project.toml: {e}"));
        let spec_state = states.iter().position(|s| s.spec == opened.spec);
        assert!(spec_state.is_some(), "round {round}: project.toml is neither state A nor B");
        let landmarks = ImagePoints::load(&landmarks_path).unwrap_or_else(|e| panic!("round {round}: landmarks: {e}"));
        let lm_state = states.iter().position(|s| s.landmarks == landmarks);
        assert!(lm_state.is_some(), "round {round}: landmarks file is neither state A nor B");
        match spec_state {
            Some(0) => seen_a += 1,
            _ => seen_b += 1,
        }
        // Each target may hold at most one leftover (from this kill); earlier ones were cleaned.
        let temps = temp_files(dir.path());
        for target in ["project.toml", "landmarks.csv"] {
            let n = temps.iter().filter(|t| t.starts_with(&format!(".{target}."))).count();
            assert!(n <= 1, "round {round}: {n} temporary files of {target} accumulated: {temps:?}");
        }
    }
    eprintln!(
        "kill test: {kills} SIGKILLs survived, {kills_while_saving} landed after saving began, \
         final states A {seen_a} / B {seen_b}, leftover temps {:?}",
        temp_files(dir.path())
    );
    assert_eq!(kills, 100);
    // Every kill must hit the loop, not process start-up.
    assert_eq!(kills_while_saving, 100);
    assert!(seen_a > 0 && seen_b > 0);
}

/// A small synthetic project with videos (3 cameras, 320×180, 2 s = 60 frames).
fn synth_project(dir: &Path) {
    let out = Command::new(AVIARY)
        .arg("synth")
        .arg(dir)
        .args(["--size", "320x180", "--seconds", "2", "--birds", "6", "--cameras", "3"])
        .output()
        .unwrap();
    assert!(out.status.success(), "synth: {}", String::from_utf8_lossy(&out.stderr));
}

struct RunResult {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    summary: Option<serde_json::Value>,
}

/// `aviary run` (the SIFT path, which decodes every frame) with a watchdog: a hang fails the test.
/// Its output goes to files (FFmpeg's messages about a damaged stream would fill a pipe).
fn run_aviary(project: &Path, out: &Path) -> RunResult {
    let log = |name: &str| project.join(format!("run-{name}.log"));
    let mut child = Command::new(AVIARY)
        .arg("run")
        .arg(project)
        .arg("--out")
        .arg(out)
        .stdout(std::fs::File::create(log("stdout")).unwrap())
        .stderr(std::fs::File::create(log("stderr")).unwrap())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > Duration::from_secs(120) {
            child.kill().unwrap();
            panic!("aviary run hung on {}", project.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = child.wait().unwrap();
    let summary = std::fs::read(out.join("summary.json")).ok().map(|b| serde_json::from_slice(&b).unwrap());
    RunResult {
        code: status.code(),
        stdout: std::fs::read_to_string(log("stdout")).unwrap(),
        stderr: std::fs::read_to_string(log("stderr")).unwrap(),
        summary,
    }
}

/// Either a clean stop (exit 1, a message naming the camera, nothing written) or a finished run
/// whose summary lists the camera's damaged frames, also printed.
fn assert_stopped_or_reported(r: &RunResult, camera: &str) -> &'static str {
    assert_ne!(r.code, Some(101), "panic: {}", r.stderr);
    match r.code {
        Some(0) => {
            let summary = r.summary.as_ref().expect("a finished run writes summary.json");
            let problems = summary["video_problems"].as_array().cloned().unwrap_or_default();
            let mine = problems.iter().find(|p| p["camera"] == camera);
            match mine {
                Some(p) => {
                    assert!(r.stderr.contains(&format!("camera '{camera}'")), "not printed: {}", r.stderr);
                    assert!(
                        p["damaged_frames"].as_array().is_some_and(|f| !f.is_empty())
                            || !p["clip_ends_at_frame"].is_null()
                    );
                    "continued, reported"
                }
                // The decoder concealed the damage: every frame decoded, nothing to report.
                None => "continued, nothing undecodable",
            }
        }
        Some(1) => {
            assert!(r.stderr.contains(&format!("camera '{camera}'")), "the error names no camera: {}", r.stderr);
            assert!(r.summary.is_none(), "a stopped run wrote a summary");
            "stopped with a message"
        }
        other => panic!("exit status {other:?}: {}{}", r.stdout, r.stderr),
    }
}

#[test]
fn truncated_video_stops_with_a_message_naming_the_camera() {
    let dir = tempdir();
    synth_project(dir.path());
    let video = dir.path().join("video/cam2.mp4");
    let bytes = std::fs::read(&video).unwrap();
    std::fs::write(&video, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let r = run_aviary(dir.path(), &dir.path().join("run"));
    let outcome = assert_stopped_or_reported(&r, "cam2");
    eprintln!("truncated MP4: {outcome}: {}", r.stderr.trim());
}

#[test]
fn corrupt_bytes_mid_stream_are_run_around_and_reported() {
    let dir = tempdir();
    synth_project(dir.path());
    let video = dir.path().join("video/cam1.mp4");
    let mut bytes = std::fs::read(&video).unwrap();
    let mut rng = Rng::new(3);
    let n = bytes.len();
    for b in &mut bytes[n * 3 / 10..n * 6 / 10] {
        *b = rng.next_u64() as u8;
    }
    std::fs::write(&video, &bytes).unwrap();
    let r = run_aviary(dir.path(), &dir.path().join("run"));
    let outcome = assert_stopped_or_reported(&r, "cam1");
    // With this damage (seeded) FFmpeg fails on some frames and recovers after them: the run goes on
    // around exactly those frames and lists them.
    assert_eq!(outcome, "continued, reported");
    let summary = r.summary.as_ref().unwrap();
    let damaged = summary["video_problems"][0]["damaged_frames"].as_array().unwrap().len();
    assert!(damaged > 0 && damaged < 60, "{damaged} of 60 frames damaged: the decoder did not recover");
    assert_eq!(summary["frames"], serde_json::json!([0, 60]));
    let last = r.stderr.lines().filter(|l| l.contains("camera 'cam1'")).collect::<Vec<_>>().join("\n");
    eprintln!("corrupt MP4: {outcome}: {last}");
}

#[test]
fn a_shorter_clip_is_reported_with_the_frame_where_the_run_stops() {
    use opencv::prelude::*;
    let dir = tempdir();
    synth_project(dir.path());
    // Re-encode the first 40 of cam3's 60 frames.
    let video = dir.path().join("video/cam3.mp4");
    let short = dir.path().join("video/cam3-short.mp4");
    let mut reader = aviary::video::open_source(&video).unwrap();
    let fourcc = opencv::videoio::VideoWriter::fourcc('m', 'p', '4', 'v').unwrap();
    let mut writer =
        opencv::videoio::VideoWriter::new(&short, fourcc, 30.0, opencv::core::Size::new(320, 180), true).unwrap();
    assert!(writer.is_opened().unwrap());
    for i in 0..40 {
        writer.write(&reader.read(i).unwrap()).unwrap();
    }
    writer.release().unwrap();
    std::fs::rename(&short, &video).unwrap();

    let r = run_aviary(dir.path(), &dir.path().join("run"));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let summary = r.summary.unwrap();
    assert_eq!(summary["frames"], serde_json::json!([0, 40]));
    let problems = summary["video_problems"].as_array().unwrap();
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert_eq!(problems[0]["camera"], "cam3");
    assert_eq!(problems[0]["clip_ends_at_frame"], 40);
    assert!(r.stderr.contains("camera 'cam3': its clip ends at frame 40"), "{}", r.stderr);
}

/// An undamaged project reports no video problems (the field is absent).
#[test]
fn an_intact_project_reports_no_video_problems() {
    let dir = tempdir();
    synth_project(dir.path());
    let r = run_aviary(dir.path(), &dir.path().join("run"));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(r.summary.unwrap().get("video_problems").is_none());
    assert!(!r.stderr.contains("camera '"), "{}", r.stderr);
}

/// One seeded random mutation of a file's bytes: flips, deletions, duplications, insertions of
/// bytes or of tricky tokens, truncation, line swaps.
fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    const TOKENS: [&str; 12] =
        ["nan", "inf", "-1", "1e309", "", ",", "\n", "\"", "999999999999999999999", "0", "[", "="];
    let mut data = seed.to_vec();
    for _ in 0..1 + rng.next_u64() % 4 {
        let n = data.len().max(1);
        let at = (rng.next_u64() as usize) % n;
        match rng.next_u64() % 7 {
            0 if !data.is_empty() => {
                let i = at.min(data.len() - 1);
                data[i] ^= 1 << (rng.next_u64() % 8);
            }
            1 => {
                let end = (at + 1 + (rng.next_u64() as usize) % 16).min(data.len());
                data.drain(at.min(end)..end);
            }
            2 => {
                let end = (at + (rng.next_u64() as usize) % 64).min(data.len());
                let piece = data[at.min(end)..end].to_vec();
                data.splice(at.min(data.len())..at.min(data.len()), piece);
            }
            3 => {
                let token = TOKENS[(rng.next_u64() as usize) % TOKENS.len()].as_bytes().to_vec();
                data.splice(at.min(data.len())..at.min(data.len()), token);
            }
            4 => data.truncate(at),
            5 => {
                let byte = rng.next_u64() as u8;
                data.insert(at.min(data.len()), byte);
            }
            _ => {
                let mut lines: Vec<Vec<u8>> = data.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
                if lines.len() > 2 {
                    let (i, j) = ((rng.next_u64() as usize) % lines.len(), (rng.next_u64() as usize) % lines.len());
                    lines.swap(i, j);
                }
                data = lines.join(&b'\n');
            }
        }
    }
    data
}

/// Seeded mutation test (a quick stand-in in the suite for the cargo-fuzz targets of fuzz/, which
/// CI does not run; see docs/fuzzing.md): 400 mutations of
/// a valid file for each parser — project.toml, calibration JSON, Anipose TOML, landmark and
/// world-point CSVs, detection CSVs (ours, YOLOv5, MOT det), MOTChallenge boxes, trajectory
/// tables. Every parse returns Ok or Err; none panics.
#[test]
fn mutated_inputs_never_panic_a_parser() {
    use aviary::calib::CalibrationSet;
    use aviary::detect::import::{import, ImportFormat, ImportOptions};
    let dir = tempdir();
    let project = dir.path().join("p");
    let out = Command::new(AVIARY)
        .arg("synth")
        .arg(&project)
        .args(["--no-video", "--seconds", "1", "--birds", "4", "--cameras", "3"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let shared = crate::common::shared().join("reference");
    let yolo = b"Frame,Path,Extra,Label,Confidence,xmin,ymin,xmax,ymax\n1,a.jpg,,bird,0.9,10,20,30,40\n2,a.jpg,,bird,0.8,11,21,31,41\n";
    type Parser = Box<dyn Fn(&Path) -> bool>;
    let parsers: Vec<(&str, Vec<u8>, &str, Parser)> = vec![
        (
            "project.toml",
            std::fs::read(project.join("project.toml")).unwrap(),
            "toml",
            Box::new(|p| Project::parse(p, &String::from_utf8_lossy(&std::fs::read(p).unwrap())).is_ok()),
        ),
        (
            "calibration JSON",
            std::fs::read(project.join("calibration.json")).unwrap(),
            "json",
            Box::new(|p| CalibrationSet::load(p).is_ok()),
        ),
        (
            "Anipose TOML",
            std::fs::read(shared.join("anipose/calibration_7cam.toml")).unwrap(),
            "toml",
            Box::new(|p| CalibrationSet::load(p).is_ok()),
        ),
        (
            "landmarks CSV",
            std::fs::read(project.join("landmarks.csv")).unwrap(),
            "csv",
            Box::new(|p| ImagePoints::load(p).is_ok()),
        ),
        (
            "world points CSV",
            std::fs::read(project.join("calibration_points.csv")).unwrap(),
            "csv",
            Box::new(|p| aviary::project::points::load_world_points(p).is_ok()),
        ),
        (
            "detections CSV",
            std::fs::read(project.join("detections/cam1.csv")).unwrap(),
            "csv",
            Box::new(|p| import(p, ImportFormat::Aviary, &ImportOptions::default()).is_ok()),
        ),
        (
            "YOLOv5 CSV",
            yolo.to_vec(),
            "csv",
            Box::new(|p| import(p, ImportFormat::Yolov5Csv, &ImportOptions::default()).is_ok()),
        ),
        (
            "MOT det / boxes",
            {
                let text = std::fs::read(shared.join("mot/data/TUD-Campus/gt.txt")).unwrap();
                let end = text[..4000.min(text.len())].iter().rposition(|&b| b == b'\n').map_or(text.len(), |i| i + 1);
                text[..end].to_vec()
            },
            "txt",
            Box::new(|p| {
                let a = import(p, ImportFormat::Mot, &ImportOptions::default()).is_ok();
                let b = aviary::eval::input::read_mot_boxes(p, true).is_ok();
                a || b
            }),
        ),
        (
            "trajectory table",
            std::fs::read(project.join("gt_3d.csv")).unwrap(),
            "csv",
            Box::new(|p| aviary::track::output::read_point_table(p, "bird_id").is_ok()),
        ),
    ];
    let mut rng = Rng::new(2026);
    for (name, seed, ext, parse) in &parsers {
        let path = dir.path().join(format!("input.{ext}"));
        std::fs::write(&path, seed).unwrap();
        assert!(parse(&path), "{name}: the unmutated seed must parse");
        let mut accepted = 0;
        for i in 0..400 {
            let data = mutate(&mut rng, seed);
            std::fs::write(&path, &data).unwrap();
            match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| parse(&path))) {
                Ok(ok) => accepted += usize::from(ok),
                Err(_) => {
                    let keep = dir.path().join(format!("crash-{i}.{ext}"));
                    std::fs::write(&keep, &data).unwrap();
                    panic!("{name}: mutation {i} panicked the parser (input: {})", String::from_utf8_lossy(&data));
                }
            }
        }
        eprintln!("mutation test: {name}: 400 mutations, {accepted} still parse, no panic");
    }
}

/// The memory sampler of `aviary memory` on a short run (a 1-second synthetic scene without
/// video, the box-centre path): one sample every 5 frames and one at the end, in frame order,
/// each a positive resident size, written as `frame,rss_mib`. No threshold on the sizes.
#[test]
fn the_memory_sampler_records_a_sample_every_n_frames() {
    use aviary::cli::memory::memory_curve;
    let dir = tempdir();
    let project = dir.path().join("p");
    let cfg = aviary::synth::SynthConfig {
        seed: 5,
        birds: 4,
        cameras: 3,
        duration_secs: 1.0,
        render_video: false,
        ..Default::default()
    };
    aviary::synth::generate(&project, &cfg, &|_| {}).expect("synthetic project");
    let mut opened = Project::open(&project).unwrap();
    opened.spec.params.matching.box_centre_association = true;
    let curve = memory_curve(&opened, Some(3..26), Some(dir.path().join("run")), 5).unwrap();
    assert_eq!(curve.frames, [3, 26]);
    let frames: Vec<usize> = curve.samples.iter().map(|s| s.frame).collect();
    assert_eq!(frames, vec![8, 13, 18, 23, 26]);
    assert!(curve.samples.iter().all(|s| s.rss_mib > 1.0 && s.rss_mib.is_finite()), "{:?}", curve.samples);
    let rows = aviary::track::read_trajectories(&curve.run_dir.join("trajectories.csv")).unwrap();
    assert!(!rows.is_empty());
    assert_eq!(curve.trajectory_points, rows.len());
    assert_eq!(curve.observed_points, rows.iter().filter(|r| r.n_views.unwrap_or(0) > 0).count());
    assert!(curve.observed_points > 0 && curve.observed_points <= curve.trajectory_points);
    let per_point = std::mem::size_of::<aviary::track::TrackPoint>() as f64;
    assert!(curve.trajectory_mib() * 1024.0 * 1024.0 > per_point * rows.len() as f64);
    let csv = dir.path().join("memory.csv");
    curve.write_csv(&csv).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "frame,rss_mib");
    assert_eq!(lines.len(), 6);
    assert!(lines[1].starts_with("8,"));
    let growth = curve.growth(10).expect("three samples after warm-up");
    assert_eq!((growth.warmup_frame, growth.end_frame), (13, 26));
    assert!(memory_curve(&opened, Some(3..26), Some(dir.path().join("run2")), 0).is_err());
}

/// The growth report on a known curve: flat at 100 MiB during warm-up noise, then 2 MiB per
/// 1000 frames exactly.
#[test]
fn memory_growth_is_measured_from_the_end_of_warm_up() {
    use aviary::bench::RssSample;
    use aviary::cli::memory::MemoryCurve;
    let mut samples = vec![RssSample { frame: 100, rss_mib: 40.0 }, RssSample { frame: 500, rss_mib: 95.0 }];
    for k in 0..=10 {
        let frame = 1000 + 500 * k;
        samples.push(RssSample { frame, rss_mib: 100.0 + 2.0 * (frame - 1000) as f64 / 1000.0 });
    }
    let curve = MemoryCurve {
        run_dir: "run".into(),
        frames: [0, 6000],
        samples,
        peak_rss_mib: None,
        trajectory_points: 0,
        observed_points: 0,
    };
    let g = curve.growth(900).unwrap();
    assert_eq!((g.warmup_frame, g.end_frame), (1000, 6000));
    assert!((g.warmup_rss_mib - 100.0).abs() < 1e-12 && (g.end_rss_mib - 110.0).abs() < 1e-12);
    assert!((g.growth_mib - 10.0).abs() < 1e-9);
    assert!((g.slope_mib_per_1000_frames - 2.0).abs() < 1e-9, "{g:?}");
    assert!((g.max_after_warmup_mib - 110.0).abs() < 1e-12);
    assert!(curve.growth(5600).is_none(), "one sample after warm-up is no curve");
}

/// A crash input the fuzzers (fuzz/, docs/fuzzing.md) found, kept in tests/data/fuzz-regressions/.
fn fuzz_regression(name: &str) -> (std::path::PathBuf, String) {
    let path = crate::common::repo().join("tests/data/fuzz-regressions").join(name);
    let text = String::from_utf8(std::fs::read(&path).unwrap()).unwrap();
    (path, text)
}

/// Fuzzer crash (detection_truth): a `det_index` of 25 555 555 555 sized the frame's table by
/// it and aborted the process asking for 613 GB. Now an error naming the file and line.
#[test]
fn fuzz_regression_a_huge_detection_index_is_an_error_not_an_allocation() {
    let (path, text) = fuzz_regression("detection_truth-huge-index.csv");
    let err = aviary::detect::DetectionTruth::parse(&path, &text).unwrap_err().to_string();
    assert!(err.contains("detection_truth-huge-index.csv") && err.contains("line 23"), "{err}");
    assert!(err.contains("det_index counts from 0"), "{err}");
    // The valid rows before it still describe a well-formed file.
    let valid: String = text.lines().take(22).map(|l| format!("{l}\n")).collect();
    let truth = aviary::detect::DetectionTruth::parse(&path, &valid).unwrap();
    assert_eq!(truth.birds(0, 1), &[2]);
}

/// Fuzzer crash (calib_opencv_yaml): `cols:I1` in an `!!opencv-matrix` reads as 2³¹ − 1 in
/// OpenCV, which then allocated 3 × 2³¹ doubles before comparing with the data. The header is
/// now checked first: an error naming the file and the matrix.
#[test]
fn fuzz_regression_an_opencv_matrix_header_is_checked_before_opencv_allocates() {
    use aviary::calib::CalibrationSet;
    let (path, text) = fuzz_regression("opencv-yaml-cols-not-a-number.yml");
    let err = CalibrationSet::parse(&path, &text).unwrap_err().to_string();
    assert!(err.contains("opencv-yaml-cols-not-a-number.yml") && err.contains("tvec"), "{err}");
    assert!(err.contains("is not an OpenCV matrix"), "{err}");
    // The same file with the header repaired reads (the header check refuses nothing valid).
    let repaired = text.replace("cols:I1", "cols: 1");
    let set = CalibrationSet::parse(&path, &repaired).unwrap();
    assert_eq!(set.cameras[0].name, "cam1");
    // Declared sizes that disagree with the data, or are absurd, are errors too.
    let err = CalibrationSet::parse(&path, &repaired.replace("rows: 4", "rows: 5")).unwrap_err().to_string();
    assert!(err.contains("distortion_coefficients.data") && err.contains("has 4 values"), "{err}");
    let err = CalibrationSet::parse(&path, &repaired.replace("rows: 4", "rows: 100000")).unwrap_err().to_string();
    assert!(err.contains("declares 100000 × 1"), "{err}");
    // FileStorage XML and JSON matrices pass the same header check.
    let xml = r#"<?xml version="1.0"?>
<opencv_storage>
<image_width>640</image_width>
<image_height>480</image_height>
<camera_matrix type_id="opencv-matrix"><rows>3</rows><cols>3</cols><dt>d</dt>
  <data>532.8 0. 342.4 0. 532.9 233.8 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix"><rows>5</rows><cols>1</cols><dt>d</dt>
  <data>-0.28 0.02 0.001 -0.0002 0.14</data></distortion_coefficients>
</opencv_storage>
"#;
    let set = CalibrationSet::parse(Path::new("left.xml"), xml).unwrap();
    assert_eq!((set.cameras[0].name.as_str(), set.cameras[0].dist.len()), ("left", 5));
    let json = r#"{"image_width": 640, "image_height": 480,
        "camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d",
            "data": [532.8, 0.0, 342.4, 0.0, 532.9, 233.8, 0.0, 0.0, 1.0]}}"#;
    let set = CalibrationSet::parse(Path::new("left.yml"), json).unwrap();
    assert_eq!(set.cameras[0].k[(0, 2)], 342.4);
}

/// Found while writing the corrections fuzz target: a track id of u64::MAX (a file may name any
/// id) overflowed `unused_track_id`'s `max + 1` (a panic in debug builds, id 0 in release).
#[test]
fn an_unused_track_id_exists_when_a_file_names_track_u64_max() {
    use aviary::track::corrections::{apply_corrections, parse_corrections, unused_track_id};
    let text = r#"{"version": 1, "corrections": [
        {"action": "split", "track": 1, "frame": 2, "new_track": 18446744073709551615}]}"#;
    let corrections = parse_corrections(Path::new("corrections.json"), text).unwrap();
    let rows: Vec<aviary::track::TrajectoryRow> = (0..4)
        .flat_map(|frame| {
            (1..=2).map(move |track_id| aviary::track::TrajectoryRow {
                frame,
                track_id,
                x: 0.0,
                y: 0.0,
                z: 0.0,
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
                n_views: 2,
                reproj_px: None,
            })
        })
        .collect();
    let corrected = apply_corrections(&rows, &corrections);
    assert!(corrected.iter().any(|r| r.track_id == u64::MAX));
    let id = unused_track_id(&corrected, &corrections);
    assert!(id != u64::MAX && corrected.iter().all(|r| r.track_id != id), "{id}");
    assert_eq!(id, 3, "tracks 1 (frames 0–1), 2 and u64::MAX are in use: the smallest free id");
}

/// Fuzzer hang (calib_opencv_yaml): OpenCV 4.6's YAML reader never returned on `%YAML:1.0`,
/// `----x`, then two lines without a colon (the raw find and its 19-byte minimised form). The
/// layout OpenCV writes is now checked first: an error naming the file and line.
#[test]
fn fuzz_regression_malformed_filestorage_yaml_is_refused_before_opencv_reads_it() {
    use aviary::calib::CalibrationSet;
    for (name, line) in [("opencv-yaml-parser-hang.yml", "line 2"), ("opencv-yaml-parser-hang-min.yml", "line 2")] {
        let (path, text) = fuzz_regression(name);
        let err = CalibrationSet::parse(&path, &text).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains(line), "{err}");
        assert!(err.contains("document marker"), "{err}");
    }
    let path = Path::new("camera.yml");
    let err = CalibrationSet::parse(path, "%YAML:1.0\n---\nimage_width: 640\nm\nm").unwrap_err().to_string();
    assert!(err.contains("line 4") && err.contains("key: value"), "{err}");
    let err = CalibrationSet::parse(path, "image_width: 640\n").unwrap_err().to_string();
    assert!(err.contains("line 1") && err.contains("%YAML"), "{err}");
}
