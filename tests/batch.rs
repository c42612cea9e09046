//! `aviary batch`: a synthetic project planned into chunks, run chunk by chunk (locally and on a
//! real one-node Slurm cluster when one can be started here), stitched, and held against a single
//! `aviary run` of the same project and its ground truth; plus the faults: a killed chunk, a
//! re-run, a changed project, and names that must stay names in the Slurm scripts.

use crate::common::{repo, tempdir};
use aviary::batch::compare::{boundary_identities, broken_identities, tracked_birds};
use aviary::batch::{self, ChunkState, PlanOptions, RunChunkOptions, StitchOptions};
use aviary::eval::EvalReport;
use aviary::project::layout::RunLayout;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const AVIARY: &str = env!("CARGO_BIN_EXE_aviary");

/// The scene: 20 s of six birds, split into 4 chunks of 5 s with 4 s of overlap (2 s, the
/// tracker's gap-closing horizon, on each side of every cut).
const SECONDS: f64 = 20.0;
const BIRDS: usize = 6;
const SEED: u64 = 1;
const CHUNK_SECS: f64 = 5.0;
const OVERLAP_SECS: f64 = 4.0;

/// A synthetic project and a single fast-path run of it, shared by the tests that compare with it.
struct Fixture {
    project: PathBuf,
    single: PathBuf,
    root: PathBuf,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("batch-fixture");
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let project = root.join("scene");
        let cfg = aviary::synth::SynthConfig {
            seed: SEED,
            birds: BIRDS,
            duration_secs: SECONDS,
            render_video: false,
            ..Default::default()
        };
        aviary::synth::generate(&project, &cfg, &|_| {}).unwrap();
        let single = root.join("single");
        aviary::cli::run_cmd::run_project_fast(&project, None, Some(single.clone())).unwrap();
        Fixture { project, single, root }
    })
}

fn evaluation(run_dir: &Path) -> EvalReport {
    let path = RunLayout::new(run_dir).summary;
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    serde_json::from_value(v["evaluation"].clone()).expect("an evaluation in summary.json")
}

fn plan(project: &Path, out: &Path) -> batch::Manifest {
    let options = PlanOptions { chunk_secs: CHUNK_SECS, overlap_secs: OVERLAP_SECS, fast: true };
    batch::plan(project, &options, out).unwrap()
}

/// The criteria for a stitched result against the single run of the same project.
fn assert_matches_single(fx: &Fixture, batch_dir: &Path, label: &str) {
    let b = batch::Batch::open(batch_dir).unwrap();
    let stitched = b.layout.stitched.clone();
    let (single_eval, stitched_eval) = (evaluation(&fx.single), evaluation(&stitched));
    let gt = aviary::track::output::read_point_table(&fx.project.join("gt_3d.csv"), "bird_id").unwrap();
    let single_rows = aviary::track::read_trajectories(&RunLayout::new(&fx.single).trajectories).unwrap();
    let stitched_rows = aviary::track::read_trajectories(&RunLayout::new(&stitched).trajectories).unwrap();
    let cuts: Vec<i64> = b.manifest.chunks.iter().skip(1).map(|c| c.core[0] as i64).collect();
    let window = (b.manifest.overlap_frames / 2).max(1) as i64;
    let single_ids = boundary_identities(&gt, &single_rows, &cuts, window, 0.1);
    let stitched_ids = boundary_identities(&gt, &stitched_rows, &cuts, window, 0.1);
    let broken = broken_identities(&single_ids, &stitched_ids);
    let kept_single = single_ids.iter().filter(|i| i.kept()).count();
    let kept_stitched = stitched_ids.iter().filter(|i| i.kept()).count();
    let _ = writeln!(
        std::io::stderr(),
        "{label}: {} chunks, IDF1 single {:.4} stitched {:.4}; GT birds tracked single {} stitched {} (of {}); \
         identities kept across {} cuts: single {kept_single}, stitched {kept_stitched} (of {}); broken {}",
        b.manifest.chunks.len(),
        single_eval.identity.idf1,
        stitched_eval.identity.idf1,
        tracked_birds(&single_eval),
        tracked_birds(&stitched_eval),
        single_eval.motmetrics.num_unique_objects,
        cuts.len(),
        single_ids.len(),
        broken.len()
    );
    assert_eq!(tracked_birds(&stitched_eval), tracked_birds(&single_eval), "{label}: GT birds tracked");
    assert!(
        stitched_eval.identity.idf1 >= single_eval.identity.idf1 - 0.01,
        "{label}: stitched IDF1 {} vs single {}",
        stitched_eval.identity.idf1,
        single_eval.identity.idf1
    );
    assert!(broken.is_empty(), "{label}: identities the single run kept but the stitch broke: {broken:?}");
    assert!(kept_single > 0, "{label}: the single run kept no identity across a cut; the check would be empty");
    // Named by leg bands over the whole span (the synthetic project has a roster and readings):
    // the stitched rows carry the birds' ids, as the single run's do.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(RunLayout::new(&stitched).summary).unwrap()).unwrap();
    assert!(summary["tracking"]["bands"].is_object(), "{label}: no band naming in the stitched summary");
    let single_at: std::collections::HashMap<(i64, u64), nalgebra::Point3<f64>> =
        single_rows.iter().map(|r| ((r.frame, r.id), r.position_m)).collect();
    let same = stitched_rows
        .iter()
        .filter(|r| single_at.get(&(r.frame, r.id)).is_some_and(|p| (p - r.position_m).norm() < 0.05))
        .count();
    let share = same as f64 / stitched_rows.len() as f64;
    let _ = writeln!(std::io::stderr(), "{label}: {share:.4} of the stitched rows under the single run's id");
    assert!(share > 0.95, "{label}: {share} of the stitched rows under the single run's id at the same place");
    // The stitched folder has every file a run has.
    let run = RunLayout::new(&stitched);
    for f in [&run.run_config, &run.trajectories, &run.id_switch_candidates, &run.summary, &run.tracks_2d("cam1")] {
        assert!(f.exists(), "{} missing", f.display());
    }
    // Its per-frame statistics are the single run's, row for row (each frame once).
    let stitched_stats: Vec<aviary::pipeline::FrameStatsRow> = aviary::io::read_csv(&run.frame_stats).unwrap();
    let single_stats: Vec<aviary::pipeline::FrameStatsRow> =
        aviary::io::read_csv(&RunLayout::new(&fx.single).frame_stats).unwrap();
    assert!(!single_stats.is_empty());
    assert_eq!(stitched_stats, single_stats, "{label}: frame_stats.csv");
}

#[test]
fn a_batch_run_locally_and_stitched_matches_a_single_run() {
    let fx = fixture();
    let dir = fx.root.join("local-batch");
    let _ = std::fs::remove_dir_all(&dir);
    let m = plan(&fx.project, &dir);
    assert_eq!(m.chunks.len(), 4);
    let fps = m.fps;
    assert_eq!(m.chunk_frames, (CHUNK_SECS * fps) as usize);
    // Cores tile the frames; runs reach half the overlap into each neighbour.
    assert_eq!(m.chunks[0].core[0], 0);
    assert_eq!(m.chunks[3].core[1], m.frames[1]);
    for w in m.chunks.windows(2) {
        assert_eq!(w[0].core[1], w[1].core[0]);
        assert_eq!(w[0].run[1] - w[1].run[0], m.overlap_frames);
    }
    let outcome = batch::local(&dir, 2, RunChunkOptions::default()).unwrap();
    assert_eq!(outcome.ran, vec![0, 1, 2, 3]);
    let report = outcome.stitch.expect("stitched");
    assert_eq!(report.boundaries.len(), 3);
    assert!(report.boundaries.iter().all(|b| b.links > 0), "{:?}", report.boundaries);
    assert_matches_single(fx, &dir, "local batch");
    // Running the plan again does nothing new.
    let again = batch::local(&dir, 2, RunChunkOptions::default()).unwrap();
    assert!(again.ran.is_empty() && again.already_done.len() == 4);
}

fn small_project(dir: &Path, name: &str) -> PathBuf {
    let project = dir.join(name);
    let cfg =
        aviary::synth::SynthConfig { seed: 2, birds: 3, duration_secs: 2.0, render_video: false, ..Default::default() };
    aviary::synth::generate(&project, &cfg, &|_| {}).unwrap();
    project
}

fn plan_small(project: &Path, out: &Path) -> batch::Manifest {
    batch::plan(project, &PlanOptions { chunk_secs: 1.0, overlap_secs: 0.4, fast: true }, out).unwrap()
}

fn files_of(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_chunk_run_twice_gives_identical_output_and_a_duplicate_changes_nothing() {
    let dir = tempdir();
    let project = small_project(dir.path(), "scene");
    let bdir = dir.path().join("batch");
    plan_small(&project, &bdir);
    let first = batch::run_chunk(&bdir, 1, RunChunkOptions::default()).unwrap();
    let out = batch::BatchLayout::new(&bdir).chunk(1);
    assert_eq!(first, batch::ChunkOutcome::Ran(std::path::absolute(&out).unwrap()));
    let before = files_of(&out);
    assert!(before.iter().any(|(p, _)| p.ends_with("chunk.json")));
    // A duplicate task (Slurm retry) leaves the finished output alone.
    let dup = batch::run_chunk(&bdir, 1, RunChunkOptions::default()).unwrap();
    assert!(matches!(dup, batch::ChunkOutcome::AlreadyDone(_)));
    // A forced re-run replaces it with byte-identical files.
    batch::run_chunk(&bdir, 1, RunChunkOptions { rerun: true, ..Default::default() }).unwrap();
    assert_eq!(files_of(&out), before);
    // Two tasks of the same chunk at once: one wins the rename, the other discards its copy.
    let spawn = || Command::new(AVIARY).args(["batch", "run"]).arg(&bdir).args(["--chunk", "0"]).spawn().unwrap();
    let (mut a, mut b) = (spawn(), spawn());
    assert!(a.wait().unwrap().success() && b.wait().unwrap().success());
    let chunk0 = batch::BatchLayout::new(&bdir).chunk(0);
    let raced = files_of(&chunk0);
    batch::run_chunk(&bdir, 0, RunChunkOptions { rerun: true, ..Default::default() }).unwrap();
    assert_eq!(files_of(&chunk0), raced);
    // No temporary folder is left behind.
    let names: Vec<String> = std::fs::read_dir(out.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    // A chunk that does not exist is a usage error naming the count.
    let err = batch::run_chunk(&bdir, 9, RunChunkOptions::default()).unwrap_err().to_string();
    assert!(err.contains("chunk 9") && err.contains("2 chunks"), "{err}");
}

#[test]
fn a_killed_chunk_leaves_nothing_stitch_trusts() {
    let fx = fixture();
    let bdir = fx.root.join("killed-batch");
    let _ = std::fs::remove_dir_all(&bdir);
    plan(&fx.project, &bdir);
    let layout = batch::BatchLayout::new(&bdir);
    for i in [0, 2, 3] {
        batch::run_chunk(&bdir, i, RunChunkOptions::default()).unwrap();
    }
    // Chunk 1 is killed with SIGKILL while it runs.
    let mut child = Command::new(AVIARY).args(["batch", "run"]).arg(&bdir).args(["--chunk", "1"]).spawn().unwrap();
    let prefix = batch::BatchLayout::chunk_temp_prefix(1);
    let started = Instant::now();
    let temp_seen = loop {
        let seen = std::fs::read_dir(&layout.chunks_dir)
            .map(|rd| rd.filter_map(|e| e.ok()).any(|e| e.file_name().to_string_lossy().starts_with(&prefix)))
            .unwrap_or(false);
        if seen || started.elapsed() > Duration::from_secs(60) || child.try_wait().unwrap().is_some() {
            break seen;
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(temp_seen, "chunk 1 never started");
    assert!(!layout.chunk(1).exists(), "the chunk finished before it was killed; the test needs a longer chunk");
    // A folder that looks like a finished chunk but has no chunk.json (killed while moving files
    // by hand, say) is not trusted either.
    let b = batch::Batch::open(&bdir).unwrap();
    let statuses = batch::chunk_statuses(&b);
    assert_eq!(statuses[1].state, ChunkState::Missing);
    assert_eq!(statuses[1].temp_folders, 1);
    let err = batch::stitch(&bdir, StitchOptions::default()).unwrap_err().to_string();
    assert!(err.contains("1 (missing)") && err.contains("--chunk 1"), "{err}");
    assert!(!layout.stitched.exists());
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&layout.stitch_report).unwrap()).unwrap();
    assert_eq!(report["unusable"][0]["index"], 1);
    assert!(report["rerun"][0].as_str().unwrap().ends_with("--chunk 1"));
    // A partial folder in the finished name (no chunk.json) is reported invalid, never read.
    std::fs::create_dir_all(layout.chunk(1)).unwrap();
    std::fs::copy(RunLayout::new(&layout.chunk(0)).trajectories, RunLayout::new(&layout.chunk(1)).trajectories)
        .unwrap();
    let statuses = batch::chunk_statuses(&b);
    assert!(matches!(statuses[1].state, ChunkState::Invalid { .. }), "{:?}", statuses[1]);
    assert!(batch::stitch(&bdir, StitchOptions::default()).is_err());
    // With --allow-missing the rest is stitched; the re-run then completes the batch.
    let partial = batch::stitch(&bdir, StitchOptions { allow_missing: true, ..Default::default() }).unwrap();
    assert_eq!(partial.done, 3);
    assert_eq!(partial.boundaries.len(), 1, "only chunks 2 and 3 are adjacent");
    std::fs::remove_dir_all(layout.chunk(1)).unwrap();
    batch::run_chunk(&bdir, 1, RunChunkOptions::default()).unwrap();
    batch::stitch(&bdir, StitchOptions::default()).unwrap();
    assert_matches_single(fx, &bdir, "after re-running the killed chunk");
}

#[test]
fn stitch_refuses_a_project_changed_since_planning_unless_forced() {
    let dir = tempdir();
    let project = small_project(dir.path(), "scene");
    let bdir = dir.path().join("batch");
    plan_small(&project, &bdir);
    batch::local(&bdir, 1, RunChunkOptions::default()).unwrap();
    // One detection file changes by a byte.
    let det = project.join("detections/cam2.csv");
    let mut text = std::fs::read_to_string(&det).unwrap();
    text.push('\n');
    std::fs::write(&det, text).unwrap();
    let err = batch::stitch(&bdir, StitchOptions::default()).unwrap_err().to_string();
    assert!(err.contains("project changed") && err.contains("detections/cam2.csv") && err.contains("--force"), "{err}");
    let err = batch::run_chunk(&bdir, 0, RunChunkOptions { rerun: true, ..Default::default() }).unwrap_err();
    assert!(err.to_string().contains("detections/cam2.csv"), "{err}");
    let report = batch::stitch(&bdir, StitchOptions { ignore_project_changes: true, ..Default::default() }).unwrap();
    assert_eq!(report.project_changed, vec!["detections/cam2.csv".to_string()]);
    assert!(report.stitched.is_some());
    // Status reads the chunk outputs.
    let out = Command::new(AVIARY).args(["batch", "status"]).arg(&bdir).arg("--json").output().unwrap();
    let statuses: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(statuses.as_array().unwrap().len(), 2);
    assert!(statuses.as_array().unwrap().iter().all(|s| s["state"] == "done"), "{statuses}");
    // The CLI says the same and exits with the usage code.
    let out = Command::new(AVIARY).args(["batch", "stitch"]).arg(&bdir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));
}

#[test]
fn slurm_scripts_keep_hostile_names_as_names() {
    let dir = tempdir();
    let hostile = "a; rm -rf ~ $(touch PWNED) `touch PWNED` 'q\" \\";
    let base = dir.path().join(hostile);
    std::fs::create_dir_all(&base).unwrap();
    let project = small_project(&base, "scene");
    // A project and a camera called `a; rm -rf ~`.
    let mut p = aviary::project::Project::open(&project).unwrap();
    p.spec.name = "a; rm -rf ~".into();
    let old_cam = p.spec.cameras[0].name.clone();
    p.spec.cameras[0].name = "a; rm -rf ~".into();
    p.save().unwrap();
    std::fs::rename(project.join(format!("detections/{old_cam}.csv")), project.join("detections/a; rm -rf ~.csv"))
        .unwrap();
    let calib_path = project.join("calibration.json");
    let mut calib = aviary::calib::CalibrationSet::load(&calib_path).unwrap();
    calib.cameras.iter_mut().find(|c| c.name == old_cam).unwrap().name = "a; rm -rf ~".into();
    calib.save(&calib_path).unwrap();
    let bdir = base.join("batch $HOME");
    let m = plan_small(&project, &bdir);
    // Slurm values go into #SBATCH lines unquoted, so they are checked.
    let bad = batch::SlurmOptions { partition: Some("x\n#SBATCH --uid=0".into()), ..Default::default() };
    assert!(batch::write_scripts(&bdir, &bad).is_err());
    let options = batch::SlurmOptions {
        partition: Some("debug".into()),
        time: Some("0:10:00".into()),
        cpus: Some(1),
        mem: Some("1G".into()),
        aviary: Some(AVIARY.into()),
    };
    let scripts = batch::write_scripts(&bdir, &options).unwrap();
    assert_eq!(scripts.array.as_deref(), Some("0-1"));
    for s in [&scripts.chunks, &scripts.stitch, &scripts.submit] {
        let st = Command::new("bash").arg("-n").arg(s).status().unwrap();
        assert!(st.success(), "{} does not parse", s.display());
    }
    // Submit with a stand-in sbatch that records its arguments.
    let fake = dir.path().join("fakebin");
    std::fs::create_dir_all(&fake).unwrap();
    let calls = dir.path().join("calls");
    std::fs::create_dir_all(&calls).unwrap();
    std::fs::write(
        fake.join("sbatch"),
        "#!/bin/bash\nn=$(ls \"$CALLS\" | wc -l)\nprintf '%s\\0' \"$@\" > \"$CALLS/call$n\"\necho \"$((100 + n));cluster\"\n",
    )
    .unwrap();
    Command::new("chmod").arg("+x").arg(fake.join("sbatch")).status().unwrap();
    let path = format!("{}:{}", fake.display(), std::env::var("PATH").unwrap_or_default());
    let out = Command::new("bash")
        .arg(&scripts.submit)
        .current_dir(dir.path())
        .env("PATH", path)
        .env("CALLS", &calls)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout), "array_job=100\nstitch_job=101\n");
    let args = |n: usize| -> Vec<String> {
        let raw = std::fs::read(calls.join(format!("call{n}"))).unwrap();
        raw.split(|b| *b == 0).filter(|s| !s.is_empty()).map(|s| String::from_utf8(s.to_vec()).unwrap()).collect()
    };
    let bdir_abs = std::path::absolute(&bdir).unwrap().to_string_lossy().into_owned();
    let array = args(0);
    assert!(array.contains(&"--array=0-1".to_string()), "{array:?}");
    assert!(array.contains(&format!("--chdir={bdir_abs}")), "{array:?}");
    assert_eq!(array.last().unwrap(), &scripts.chunks.to_string_lossy());
    let stitch = args(1);
    assert!(stitch.contains(&"--dependency=afterok:100".to_string()), "{stitch:?}");
    assert_eq!(stitch.last().unwrap(), &scripts.stitch.to_string_lossy());
    // The job scripts themselves run the chunks and the stitch with these paths.
    for i in 0..m.chunks.len() {
        let out = Command::new("bash")
            .arg(&scripts.chunks)
            .current_dir(dir.path())
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .output()
            .unwrap();
        assert!(out.status.success(), "chunk {i}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let out = Command::new("bash").arg(&scripts.stitch).current_dir(dir.path()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(bdir.join("stitched/tracks_2d/a; rm -rf ~.csv").exists());
    // Nothing was executed out of a name.
    for d in [dir.path(), &base, &bdir] {
        assert!(!d.join("PWNED").exists(), "a name was executed in {}", d.display());
    }
    assert!(dir.path().join(hostile).exists());
}

/// Runs `scripts/slurm-local.sh start`; `Err(reason)` when no cluster can be started here.
fn start_local_slurm() -> Result<bool, String> {
    let script = repo().join("scripts/slurm-local.sh");
    let out = Command::new("bash").arg(&script).arg("start").output().map_err(|e| format!("cannot run bash: {e}"))?;
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    if !out.status.success() {
        let tail: Vec<&str> = text.lines().rev().take(3).collect();
        return Err(tail.into_iter().rev().collect::<Vec<_>>().join(" | "));
    }
    Ok(text.contains("started"))
}

fn job_state(id: &str) -> Option<String> {
    let out = Command::new("scontrol").args(["show", "job", id]).output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.split_whitespace().find_map(|w| w.strip_prefix("JobState=").map(str::to_string))
}

fn skip(test: &str, reason: &str) {
    // Straight to stderr (not captured), so a skip is never silent.
    let _ = writeln!(std::io::stderr(), "SKIP {test}: {reason}");
}

#[test]
fn a_batch_on_a_real_one_node_slurm_cluster_matches_a_single_run() {
    const TEST: &str = "batch::a_batch_on_a_real_one_node_slurm_cluster_matches_a_single_run";
    let started = match start_local_slurm() {
        Ok(s) => s,
        Err(reason) => return skip(TEST, &format!("no local Slurm cluster could be started: {reason}")),
    };
    let fx = fixture();
    let bdir = fx.root.join("slurm-batch");
    let _ = std::fs::remove_dir_all(&bdir);
    plan(&fx.project, &bdir);
    let options = batch::SlurmOptions { cpus: Some(1), aviary: Some(AVIARY.into()), ..Default::default() };
    let scripts = batch::write_scripts(&bdir, &options).unwrap();
    let submitted = batch::slurm::submit(&scripts).unwrap();
    let array = submitted.array_job.clone().expect("an array job");
    let _ = writeln!(std::io::stderr(), "slurm: array job {array}, stitch job {}", submitted.stitch_job);
    // Wait for the stitch job to leave the queue; a cluster that never starts the array is a skip.
    let t0 = Instant::now();
    let mut array_started = false;
    loop {
        let queued = Command::new("squeue").args(["-h", "-o", "%i %T", "-j"]).arg(&submitted.stitch_job).output();
        let queued = queued.map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string()).unwrap_or_default();
        let array_state = job_state(&format!("{array}_0")).or_else(|| job_state(&array)).unwrap_or_default();
        array_started |= !array_state.is_empty() && array_state != "PENDING";
        if queued.is_empty() {
            break;
        }
        if !array_started && t0.elapsed() > Duration::from_secs(120) {
            let _ = Command::new("scancel").arg(&array).arg(&submitted.stitch_job).status();
            return skip(TEST, &format!("the local cluster did not start the array in 120 s (state {array_state})"));
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "the Slurm jobs did not finish in 600 s: {queued}");
        std::thread::sleep(Duration::from_millis(500));
    }
    let state = job_state(&submitted.stitch_job).unwrap_or_default();
    let log = std::fs::read_to_string(bdir.join("logs/stitch.out")).unwrap_or_default();
    assert_eq!(state, "COMPLETED", "stitch job {}: {log}", submitted.stitch_job);
    let b = batch::Batch::open(&bdir).unwrap();
    assert!(batch::chunk_statuses(&b).iter().all(|s| s.state == ChunkState::Done));
    let _ = writeln!(std::io::stderr(), "slurm: array + stitch finished in {:.1} s", t0.elapsed().as_secs_f64());
    assert_matches_single(fx, &bdir, "Slurm batch");
    if started {
        let _ = Command::new("bash").arg(repo().join("scripts/slurm-local.sh")).arg("stop").status();
    }
}
