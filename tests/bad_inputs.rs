//! The bad-input catalogue (`docs/bad-inputs.md`) as a test: every row of its table is run.
//!
//! A row names what is wrong, the case file that carries it (under `tests/data/bad-inputs/`)
//! and where it goes in a small valid synthetic project, the `aviary` command, and the
//! fragments of the message the user must see (in backticks). For each row the test copies a
//! fresh project, applies the case, runs the real binary and checks: a non-zero exit, every
//! fragment in what it printed, no panic, and nothing in the project changed by the failed
//! command (nothing half-written).

use crate::common::{repo, tempdir};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// One row of the catalogue.
#[derive(Debug)]
struct Case {
    id: String,
    /// `file → target`, `delete target`, `truncate target BYTES`, or `—`.
    action: String,
    command: String,
    fragments: Vec<String>,
}

fn catalogue() -> Vec<Case> {
    let path = repo().join("docs/bad-inputs.md");
    let text = std::fs::read_to_string(&path).expect("docs/bad-inputs.md");
    let mut cases = Vec::new();
    for line in text.lines() {
        let cells: Vec<&str> = line.trim().trim_matches('|').split('|').map(str::trim).collect();
        if cells.len() != 6 || !cells[0].chars().next().is_some_and(|c| c.is_ascii_uppercase()) {
            continue;
        }
        if cells[0] == "ID" {
            continue;
        }
        let ticks = |s: &str| -> Vec<String> { s.split('`').skip(1).step_by(2).map(str::to_string).collect() };
        let command = ticks(cells[4]).into_iter().next().unwrap_or_default();
        cases.push(Case {
            id: cells[0].to_string(),
            action: ticks(cells[3]).into_iter().next().unwrap_or_else(|| "—".into()),
            command,
            fragments: ticks(cells[5]),
        });
    }
    cases
}

/// The small valid project every case starts from (3 cameras with tiny videos, 5 birds, 10
/// frames), generated once.
fn base_project() -> &'static Path {
    static BASE: OnceLock<PathBuf> = OnceLock::new();
    BASE.get_or_init(|| {
        let project = crate::common::fixture_dir("bad-inputs-base");
        let cfg = aviary::synth::SynthConfig {
            seed: 3,
            birds: 5,
            cameras: 3,
            duration_secs: 10.0 / 30.0,
            width_px: 320,
            height_px: 180,
            render_video: true,
            ..Default::default()
        };
        aviary::synth::generate(&project, &cfg, &|_| {}).expect("base project");
        project
    })
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(path.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

fn apply(case: &Case, project: &Path) {
    let data = repo().join("tests/data/bad-inputs");
    let words: Vec<&str> = case.action.split_whitespace().collect();
    match words.as_slice() {
        ["—"] => {}
        [file, "→", target] => {
            let target = project.join(target);
            std::fs::create_dir_all(target.parent().unwrap()).unwrap();
            std::fs::copy(data.join(file), &target).unwrap_or_else(|e| panic!("{}: case file {file}: {e}", case.id));
        }
        ["delete", target] => std::fs::remove_file(project.join(target)).unwrap(),
        ["truncate", target, bytes] => {
            let f = std::fs::OpenOptions::new().write(true).open(project.join(target)).unwrap();
            f.set_len(bytes.parse().unwrap()).unwrap();
        }
        ["corrupt", target, from, len] => {
            let path = project.join(target);
            let mut bytes = std::fs::read(&path).unwrap();
            let (from, len): (usize, usize) = (from.parse().unwrap(), len.parse().unwrap());
            for b in bytes.iter_mut().skip(from).take(len) {
                *b ^= 0x5a;
            }
            std::fs::write(&path, bytes).unwrap();
        }
        _ => panic!("{}: unknown action '{}'", case.id, case.action),
    }
}

#[test]
fn every_row_of_the_bad_input_catalogue_fails_cleanly_with_its_message() {
    let cases = catalogue();
    assert!(cases.len() >= 40, "the catalogue has {} rows", cases.len());
    let mut ids = std::collections::HashSet::new();
    let data = repo().join("tests/data/bad-inputs");
    let mut failures = Vec::new();
    for case in &cases {
        assert!(ids.insert(case.id.clone()), "duplicate id {}", case.id);
        assert!(!case.fragments.is_empty() && !case.command.is_empty(), "{case:?}");
        let dir = tempdir();
        let project = dir.path().join("p");
        crate::common::copy_dir(base_project(), &project);
        apply(case, &project);
        let before = snapshot(dir.path());
        let args: Vec<String> = case
            .command
            .split_whitespace()
            .map(|w| w.replace("{p}", &project.to_string_lossy()).replace("{d}", &data.to_string_lossy()))
            .collect();
        let out = Command::new(env!("CARGO_BIN_EXE_aviary"))
            .args(&args)
            .env("AVIARY_NO_GUI", "1")
            .output()
            .expect("run aviary");
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        let after = snapshot(dir.path());
        let mut problems = Vec::new();
        if out.status.success() {
            problems.push("exited 0".to_string());
        }
        if text.contains("panicked") {
            problems.push("panicked".to_string());
        }
        for f in &case.fragments {
            if !text.contains(f.as_str()) {
                problems.push(format!("missing `{f}`"));
            }
        }
        if before != after {
            let changed: Vec<_> = after
                .keys()
                .chain(before.keys())
                .filter(|k| before.get(*k) != after.get(*k))
                .map(|k| k.display().to_string())
                .collect();
            problems.push(format!("files changed: {changed:?}"));
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{} (aviary {}): {}\n    output: {}",
                case.id,
                case.command,
                problems.join("; "),
                text.trim()
            ));
        }
    }
    assert!(failures.is_empty(), "{} of {} cases fail:\n{}", failures.len(), cases.len(), failures.join("\n"));
}
