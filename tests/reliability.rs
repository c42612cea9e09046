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

/// Seeded mutation test (in place of cargo-fuzz, which is not installed here): 400 mutations of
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
