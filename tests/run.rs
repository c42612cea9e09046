//! `aviary run` end to end on a synthetic aviary with ground truth, and its refusals.

use crate::common::tempdir;
use aviary::project::layout::RunLayout;

/// A 20 s synthetic aviary of 20 birds without video (simulated detections), made in `dir/scene`.
fn twenty_second_scene(dir: &std::path::Path, seed: u64) -> std::path::PathBuf {
    let project = dir.join("scene");
    let cfg =
        aviary::synth::SynthConfig { seed, birds: 20, duration_secs: 20.0, render_video: false, ..Default::default() };
    aviary::synth::generate(&project, &cfg, &|_| {}).unwrap();
    project
}

#[test]
fn a_run_writes_every_output_and_measures_itself_against_truth() {
    let dir = tempdir();
    let project = twenty_second_scene(dir.path(), 5);
    let out = dir.path().join("run");
    let run_dir = aviary::cli::run_cmd::run_project_fast(&project, None, Some(out.clone())).unwrap();
    assert_eq!(run_dir, out);
    let run = RunLayout::new(&out);
    for f in [&run.run_config, &run.trajectories, &run.id_switch_candidates, &run.summary] {
        assert!(f.exists(), "{} missing", f.display());
    }
    let rows = aviary::track::read_trajectories(&run.trajectories).unwrap();
    assert!(rows.len() > 20 * 600 / 2, "{} trajectory rows", rows.len());
    let tracks_2d = std::fs::read_to_string(run.tracks_2d("cam1")).unwrap();
    assert!(tracks_2d.lines().count() > 1000);
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(&run.summary).unwrap()).unwrap();
    let eval = &summary["evaluation"];
    let rmse = eval["rmse_m"].as_f64().unwrap();
    let mota = eval["motmetrics"]["mota"].as_f64().unwrap();
    let idf1 = eval["identity"]["idf1"].as_f64().unwrap();
    eprintln!("run vs truth: MOTA {mota:.3} IDF1 {idf1:.3} RMSE {rmse:.4} m");
    // Box-centre triangulation is accurate to a few centimetres.
    assert!(rmse < 0.04, "3D RMSE {rmse} m");
    // Regression floor of the current engine on this scene (MOTA 0.91, IDF1 0.78 measured);
    // the targets (IDF1 ≥ 0.95, HOTA ≥ 0.85) are not met yet.
    assert!(mota > 0.85, "MOTA {mota}");
    assert!(idf1 > 0.7, "IDF1 {idf1}");
    assert!(summary["matching"]["birds"]["observations"].as_u64().unwrap() > 1000);
}

#[test]
fn a_run_without_calibration_names_the_cameras() {
    let dir = tempdir();
    let project = dir.path().join("scene");
    crate::common::detections_scene(&project, 2, 3, 1.0);
    std::fs::remove_file(project.join("calibration.json")).unwrap();
    let err = aviary::cli::run_cmd::run_project(&project, None, None, true).unwrap_err().to_string();
    assert!(err.contains("cameras without calibration") && err.contains("cam1") && err.contains("cam5"), "{err}");
}

/// A camera that is not calibrated (nor has boxes) can stay in the project and out of runs: the
/// run uses the others, says which it left out, and its 3D points still match the truth.
#[test]
fn a_camera_left_out_of_runs_is_not_needed_and_the_run_says_so() {
    let dir = tempdir();
    let project = dir.path().join("scene");
    crate::common::detections_scene(&project, 2, 5, 3.0);
    // cam5 loses its calibration and its boxes.
    let calib_path = project.join("calibration.json");
    let mut set = aviary::calib::CalibrationSet::load(&calib_path).unwrap();
    set.cameras.retain(|c| c.name != "cam5");
    set.save(&calib_path).unwrap();
    std::fs::remove_file(project.join("detections/cam5.csv")).unwrap();
    let mut p = aviary::project::Project::open(&project).unwrap();
    p.spec.params.matching.box_centre_association = true;
    let err =
        aviary::cli::run_cmd::run_opened(p.clone(), None, Some(dir.path().join("r0")), true).unwrap_err().to_string();
    assert!(err.contains("cam5") && err.contains("in_runs"), "{err}");
    // Out of runs in project.toml (as the Project and Run panels write it) ...
    p.spec.cameras[4].in_runs = false;
    p.save().unwrap();
    let text = std::fs::read_to_string(project.join("project.toml")).unwrap();
    assert_eq!(text.matches("in_runs = false").count(), 1, "only the camera left out says so:\n{text}");
    assert!(!text.contains("in_runs = true"));
    let reopened = aviary::project::Project::open(&project).unwrap();
    assert_eq!(reopened.cameras_out_of_runs(), vec!["cam5"]);
    let mut fast = reopened.clone();
    fast.spec.params.matching.box_centre_association = true;
    let out = dir.path().join("r1");
    aviary::cli::run_cmd::run_opened(fast, None, Some(out.clone()), true).unwrap();
    let run = RunLayout::new(&out);
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(&run.summary).unwrap()).unwrap();
    assert_eq!(summary["cameras"], serde_json::json!(["cam1", "cam2", "cam3", "cam4"]));
    assert_eq!(summary["cameras_left_out"], serde_json::json!(["cam5"]));
    assert!(!run.tracks_2d("cam5").exists() && run.tracks_2d("cam4").exists());
    let rmse = summary["evaluation"]["rmse_m"].as_f64().unwrap();
    let mota = summary["evaluation"]["motmetrics"]["mota"].as_f64().unwrap();
    assert!(rmse < 0.04 && mota > 0.8, "four cameras: RMSE {rmse} m, MOTA {mota}");
    // ... or for one run from the command line (`aviary run --cameras`), naming unknown ones.
    let mut q = aviary::project::Project::open(&project).unwrap();
    let err = q.set_run_cameras(&["cam1".into(), "nope".into()]).unwrap_err().to_string();
    assert!(err.contains("nope") && err.contains("cam1, cam2"), "{err}");
    q.set_run_cameras(&["cam1".into(), "cam3".into()]).unwrap();
    assert_eq!(
        q.for_runs().unwrap().spec.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(),
        ["cam1", "cam3"]
    );
    q.set_run_cameras(&[]).unwrap();
    let err = q.for_runs().unwrap_err().to_string();
    assert!(err.contains("no camera") && err.contains("in_runs"), "{err}");
}

/// Track-driven association (tracks claim the boxes their predictions project onto, and only
/// unexplained boxes start tracks) against the paper's order (tracks take the per-frame
/// triangulated birds), and the perched mode of the filter against the constant-acceleration
/// model alone: on the same 20 s scene each must keep identities far better.
#[test]
fn claiming_boxes_the_perched_mode_and_the_nearest_box_rule_each_keep_identities_better() {
    let dir = tempdir();
    let project = twenty_second_scene(dir.path(), 3);
    let metrics = |claim: bool, perched: bool, nearest: bool| {
        let mut p = aviary::project::Project::open(&project).unwrap();
        p.spec.params.matching.box_centre_association = true;
        p.spec.params.tracking.claim_boxes = claim;
        p.spec.params.tracking.perched_mode = perched;
        p.spec.params.tracking.shared_box_nearest = nearest;
        // The tracker itself is compared here, without naming by bands.
        p.spec.params.tracking.band_identity = false;
        let out = dir.path().join(format!("run-{claim}-{perched}-{nearest}"));
        aviary::cli::run_cmd::run_opened(p, None, Some(out.clone()), true).unwrap();
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(RunLayout::new(&out).summary).unwrap()).unwrap();
        let e = &summary["evaluation"];
        (e["identity"]["idf1"].as_f64().unwrap(), e["motmetrics"]["num_switches"].as_f64().unwrap())
    };
    let (idf1, switches) = metrics(true, true, true);
    let (idf1_no_claim, switches_no_claim) = metrics(false, true, true);
    let (idf1_no_perch, switches_no_perch) = metrics(true, false, true);
    let (idf1_no_nearest, switches_no_nearest) = metrics(true, true, false);
    eprintln!(
        "default: IDF1 {idf1:.3}, {switches} switches; per-frame association: IDF1 {idf1_no_claim:.3}, \
         {switches_no_claim}; constant acceleration only: IDF1 {idf1_no_perch:.3}, {switches_no_perch}; \
         every box near two predictions merged: IDF1 {idf1_no_nearest:.3}, {switches_no_nearest}"
    );
    // Measured (seed 3, with consensus triangulation of the claims, their geometric covariance,
    // position std 2 cm, smoothing and gap closing across overlaps): 0.979 / 4 switches, against
    // 0.456 / 75 without claims, 0.948 / 10 without the perched mode and 0.918 / 8 without the
    // nearest-box rule (before gap closing across overlaps 0.973 / 5, 0.451 / 80, 0.925 / 12 and
    // 0.910 / 9: linking across overlaps mends more of the constant-acceleration filter's lost
    // tracks, so the perched mode's IDF1 margin is now 0.03 while it still halves the switches). The rule's
    // share has shrunk as the claims got more robust (session 4: 0.965 / 3 against 0.923 / 10 on
    // seed 5, where it now ties); on the 300 s scenes it still saves switches (seed 11, before the
    // 2 cm position std: 76 against 110; seed 12 with flights apart: 39 against 42).
    assert!(idf1 > idf1_no_claim + 0.25, "IDF1 {idf1} vs {idf1_no_claim}");
    assert!(switches * 3.0 < switches_no_claim, "switches {switches} vs {switches_no_claim}");
    assert!(idf1 > idf1_no_perch + 0.02, "IDF1 {idf1} vs {idf1_no_perch}");
    assert!(switches * 2.0 <= switches_no_perch, "switches {switches} vs {switches_no_perch}");
    assert!(idf1 > idf1_no_nearest + 0.02, "IDF1 {idf1} vs {idf1_no_nearest}");
    assert!(switches < switches_no_nearest, "switches {switches} vs {switches_no_nearest}");
}

/// Leg bands: with the roster (`birds.csv`) and the simulated band reader's readings, every
/// trajectory is cut where it meets another and each piece is named after the bird its boxes'
/// bands showed. Checked against truth: named rows lie on the bird of their id, and the naming
/// mends a poor tracker's identities (box claiming off) as well as keeping a good one's.
#[test]
fn band_readings_name_each_track_after_its_bird_and_mend_identities() {
    let dir = tempdir();
    let project = twenty_second_scene(dir.path(), 3);
    let gt = aviary::track::output::read_point_table(&project.join("gt_3d.csv"), "bird_id").unwrap();
    let truth: std::collections::HashMap<(i64, u64), nalgebra::Point3<f64>> =
        gt.iter().map(|r| ((r.frame, r.id), r.position_m)).collect();
    let run = |bands: bool, claim: bool| {
        let mut p = aviary::project::Project::open(&project).unwrap();
        p.spec.params.matching.box_centre_association = true;
        p.spec.params.tracking.band_identity = bands;
        p.spec.params.tracking.claim_boxes = claim;
        let out = dir.path().join(format!("run-{bands}-{claim}"));
        aviary::cli::run_cmd::run_opened(p, None, Some(out.clone()), true).unwrap();
        let run = RunLayout::new(&out);
        let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(&run.summary).unwrap()).unwrap();
        let rows = aviary::track::read_trajectories(&run.trajectories).unwrap();
        // Rows under a roster id (1..=20) and those of them within 0.1 m of that bird.
        let named: Vec<_> = rows.iter().filter(|r| (1..=20).contains(&r.id)).collect();
        let on_bird = named
            .iter()
            .filter(|r| truth.get(&(r.frame, r.id)).is_some_and(|t| (r.position_m - t).norm() < 0.1))
            .count();
        let e = &summary["evaluation"];
        let idf1 = e["identity"]["idf1"].as_f64().unwrap();
        let switches = e["motmetrics"]["num_switches"].as_f64().unwrap();
        (idf1, switches, named.len() as f64 / rows.len() as f64, on_bird as f64 / named.len().max(1) as f64, summary)
    };
    let (idf1, sw, named, on_bird, summary) = run(true, true);
    let (idf1_plain, sw_plain, _, _, plain) = run(false, true);
    let (idf1_poor, sw_poor, named_poor, on_bird_poor, _) = run(true, false);
    let (idf1_poor_plain, sw_poor_plain, _, _, _) = run(false, false);
    eprintln!(
        "bands: IDF1 {idf1:.3}, {sw} switches, {named:.3} of rows named, {on_bird:.4} of them on their bird; \
         without: {idf1_plain:.3}, {sw_plain}; claiming off with bands: {idf1_poor:.3}, {sw_poor}, {named_poor:.3} named, \
         {on_bird_poor:.4} on their bird; claiming off without: {idf1_poor_plain:.3}, {sw_poor_plain}"
    );
    // Measured (seed 3): IDF1 0.986 and 0 switches against 0.979 and 4 without bands; all the
    // rows named, 0.988 of them on their bird.
    let b = &summary["tracking"]["bands"];
    assert_eq!(b["roster_birds"].as_u64(), Some(20));
    assert_eq!(b["indistinguishable"].as_array().map(|a| a.len()), Some(0));
    assert!(plain["tracking"].get("bands").is_none());
    assert!(named > 0.9, "{named} of the rows named");
    assert!(on_bird > 0.98, "{on_bird} of the named rows on their bird");
    assert!(idf1 >= idf1_plain, "IDF1 {idf1} with bands, {idf1_plain} without");
    assert!(sw <= sw_plain, "{sw} switches with bands, {sw_plain} without");
    // Measured: 0.930 of the named rows on their bird, IDF1 0.753 against 0.455 (its tracks
    // also change birds away from the places where two tracks meet, inside a named piece).
    assert!(on_bird_poor > 0.8, "claiming off: {on_bird_poor} of the named rows on their bird");
    assert!(idf1_poor > idf1_poor_plain + 0.1, "claiming off: IDF1 {idf1_poor} with bands, {idf1_poor_plain} without");
}

#[test]
fn the_identity_vote_relinks_the_run_where_most_passes_disagree_and_keeps_identities_better() {
    use aviary::pipeline::run::{run_engine, RunProgress};
    use std::sync::atomic::AtomicBool;
    let dir = tempdir();
    let project = twenty_second_scene(dir.path(), 3);
    let opened = |vote: bool| {
        let mut p = aviary::project::Project::open(&project).unwrap();
        p.spec.params.matching.box_centre_association = true;
        p.spec.params.tracking.identity_vote = vote;
        // The vote alone: naming by leg bands (on by default, and the scene has readings)
        // would mend most of what the vote mends (see the band test below).
        p.spec.params.tracking.band_identity = false;
        p
    };
    let run = |vote: bool| {
        let p = opened(vote);
        let out = dir.path().join(format!("run-{vote}"));
        let mut seen: Vec<RunProgress> = Vec::new();
        run_engine(&p, None, Some(out.clone()), &mut |r| seen.push(r), &AtomicBool::new(false)).unwrap();
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(RunLayout::new(&out).summary).unwrap()).unwrap();
        let rows = aviary::track::read_trajectories(&RunLayout::new(&out).trajectories).unwrap();
        (summary, rows, seen)
    };
    let (plain, plain_rows, plain_progress) = run(false);
    let (voted, voted_rows, voted_progress) = run(true);
    // Eleven passes after the run's own, each reporting every frame and when it is over.
    let done = RunProgress { frames_done: 600, frames_total: 600, vote_passes: None };
    assert_eq!(plain_progress.last(), Some(&done));
    assert!(plain_progress.iter().all(|p| p.vote_passes.is_none()));
    let voted_done = RunProgress { frames_done: 600 * 12, frames_total: 600 * 12, vote_passes: Some((11, 11)) };
    assert_eq!(voted_progress.last(), Some(&voted_done));
    let first_pass = voted_progress.iter().position(|p| p.vote_passes.is_some()).unwrap();
    assert_eq!(voted_progress[first_pass - 1].frames_done, 600);
    assert!(voted_progress[first_pass..].windows(2).all(|w| {
        let (a, b) = (w[0].vote_passes.unwrap(), w[1].vote_passes.unwrap());
        b.0 >= a.0 && w[1].frames_done >= w[0].frames_done
    }));
    let vote = &voted["tracking"]["vote"];
    assert_eq!(vote["voters"], 11);
    assert!(plain["tracking"].get("vote").is_none());
    // Only identities change: every row written is one of the run's own (or bridges a gap).
    let key = |r: &aviary::track::output::PointRecord| {
        (r.frame, r.position_m.x.to_bits(), r.position_m.y.to_bits(), r.position_m.z.to_bits())
    };
    let own: std::collections::HashSet<_> = plain_rows.iter().map(key).collect();
    let new_rows = voted_rows.iter().filter(|r| !own.contains(&key(r))).count();
    assert!(new_rows <= vote["relinks"].as_u64().unwrap() as usize * 90, "{new_rows} rows not the run's");
    // Every track's rows are consecutive frames.
    let mut by_track: std::collections::BTreeMap<u64, Vec<i64>> = Default::default();
    for r in &voted_rows {
        by_track.entry(r.id).or_default().push(r.frame);
    }
    assert!(by_track.values().all(|f| f.windows(2).all(|w| w[1] == w[0] + 1)));
    let metrics = |s: &serde_json::Value| {
        let e = &s["evaluation"];
        (e["identity"]["idf1"].as_f64().unwrap(), e["motmetrics"]["num_switches"].as_f64().unwrap())
    };
    let ((idf1, switches), (idf1_voted, switches_voted)) = (metrics(&plain), metrics(&voted));
    eprintln!("identity vote {vote}: IDF1 {idf1:.3} -> {idf1_voted:.3}, switches {switches} -> {switches_voted}");
    // Measured (release and debug alike): IDF1 0.979 -> 0.981, 4 -> 3 switches, one relink. The
    // vote pays on long runs (eight 300 s scenes: 392 -> 317 switches); on short ones it can cost
    // (20 s seed 5: 0 -> 2 switches) — README *Tracking*.
    assert!(vote["relinks"].as_u64().unwrap() >= 1);
    // Each identity the vote changed is listed for review, at a frame of the track it names.
    let candidates = aviary::track::output::read_switch_candidates(
        &RunLayout::new(&dir.path().join("run-true")).id_switch_candidates,
    )
    .unwrap();
    let relinks: Vec<_> = candidates.iter().filter(|c| c.kind == aviary::track::SwitchKind::VoteRelink).collect();
    assert!(!relinks.is_empty() && relinks.len() as u64 <= vote["relinks"].as_u64().unwrap(), "{relinks:?}");
    for c in &relinks {
        assert!(by_track.get(&c.track_a).is_some_and(|f| f.contains(&c.frame)), "{c:?}");
        assert!((1.0..=2.0).contains(&c.score) && c.event >= 1, "{c:?}");
    }
    assert!(idf1_voted > idf1, "IDF1 {idf1} -> {idf1_voted}");
    assert!(switches_voted < switches, "switches {switches} -> {switches_voted}");
    // A cancel during the passes stops the run, and nothing is written.
    let p = opened(true);
    let cancel = AtomicBool::new(false);
    let out = dir.path().join("cancelled");
    let mut seen = 0;
    let err = run_engine(
        &p,
        None,
        Some(out.clone()),
        &mut |r| {
            seen = r.frames_done;
            if r.frames_done == 900 {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        },
        &cancel,
    )
    .unwrap_err();
    assert!(aviary::pipeline::run::is_cancelled(&err), "{err}");
    assert!(seen < 600 * 12, "ran on to frame {seen}");
    assert!(!out.exists());
    // The passes track the boxes the run read (held once, not read again); they do read the
    // landmarks again. A pass that fails (here: the landmarks file damaged once the run's own
    // tracking is done, so every pass fails as it opens it) fails the run with an error naming the
    // pass and the file, and nothing is written.
    let detections = project.join("detections").join("cam1.csv");
    let kept_boxes = std::fs::read_to_string(&detections).unwrap();
    let out = dir.path().join("boxes-changed");
    let damage_boxes = |r: RunProgress| {
        if r.vote_passes.is_none() && r.frames_done == 60 {
            std::fs::write(&detections, format!("{kept_boxes}12,x,1,2,3,0.9\n")).unwrap();
        }
    };
    let outcome = run_engine(&p, Some(0..60), Some(out.clone()), &mut { damage_boxes }, &AtomicBool::new(false));
    std::fs::write(&detections, &kept_boxes).unwrap();
    assert_eq!(outcome.unwrap().vote.map(|v| v.voters), Some(11));
    let landmarks = project.join("landmarks.csv");
    let kept = std::fs::read_to_string(&landmarks).unwrap();
    let out = dir.path().join("failed");
    let mut pass_frames = 0;
    let err = run_engine(
        &p,
        Some(0..60),
        Some(out.clone()),
        &mut |r| {
            if r.vote_passes.is_none() && r.frames_done == 60 {
                std::fs::write(&landmarks, format!("{kept}cam1,left-top1,x,2,placed\n")).unwrap();
            }
            if r.vote_passes.is_some() {
                pass_frames = r.frames_done - 60;
            }
        },
        &AtomicBool::new(false),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("identity vote, ") && err.contains("pass with"), "{err}");
    assert!(err.contains("landmarks.csv"), "{err}");
    assert_eq!(pass_frames, 0, "{err}");
    assert!(!out.exists());
}

#[test]
fn the_engine_run_reports_progress_per_frame_and_a_cancel_writes_nothing() {
    use aviary::pipeline::run::{is_cancelled, run_engine, RunProgress};
    use std::sync::atomic::AtomicBool;
    let dir = tempdir();
    let project = dir.path().join("scene");
    let cfg =
        aviary::synth::SynthConfig { seed: 4, birds: 3, duration_secs: 1.0, render_video: false, ..Default::default() };
    aviary::synth::generate(&project, &cfg, &|_| {}).unwrap();
    let mut opened = aviary::project::Project::open(&project).unwrap();
    opened.spec.params.matching.box_centre_association = true;
    let mut seen: Vec<RunProgress> = Vec::new();
    let out = dir.path().join("run");
    let outcome =
        run_engine(&opened, Some(5..20), Some(out.clone()), &mut |p| seen.push(p), &AtomicBool::new(false)).unwrap();
    assert_eq!(outcome.dir, out);
    assert_eq!(outcome.frames, 5..20);
    // One report before the first frame, one after each.
    assert_eq!(seen.len(), 16);
    for (k, p) in seen.iter().enumerate() {
        assert_eq!(*p, RunProgress { frames_done: k, frames_total: 15, vote_passes: None });
    }
    let rows = aviary::track::read_trajectories(&RunLayout::new(&out).trajectories).unwrap();
    assert!(rows.iter().all(|r| (5..20).contains(&r.frame)), "rows outside the range");
    assert_eq!(outcome.tracks, rows.iter().map(|r| r.id).collect::<std::collections::BTreeSet<_>>().len());
    // A cancelled run stops and writes no folder.
    let cancelled = dir.path().join("cancelled");
    let cancel = AtomicBool::new(false);
    let mut frames = 0;
    let err = run_engine(
        &opened,
        None,
        Some(cancelled.clone()),
        &mut |p| {
            frames = p.frames_done;
            if p.frames_done == 3 {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        },
        &cancel,
    )
    .unwrap_err();
    assert!(is_cancelled(&err), "{err}");
    assert_eq!(frames, 3);
    assert!(!cancelled.exists());
}
