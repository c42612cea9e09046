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
