//! The bundled projects in the app: `projects/encl4` (the paper's real footage) and a synthetic
//! aviary as `make run` writes `projects/demo`, each opened headless with its frames decoded by
//! the worker and its landmark, Voronoi and calibration views exercised on a few frames. An
//! on-demand test writes a screenshot of every mode of both projects (to look at them).

use crate::common::tempdir;
use crate::gui::{encl4_copy, open, press, wait_until, AppHarness};
use aviary::gui::state::Mode;
use aviary::gui::views::calibration::is_posed;
use aviary::project::ImagePoint;
use egui_kittest::kittest::Queryable;
use std::path::{Path, PathBuf};

/// A small synthetic aviary with video (as `aviary synth`, for `projects/demo`), 4 frames.
fn demo_copy() -> tempfile::TempDir {
    let dir = tempdir();
    let config = aviary::synth::SynthConfig {
        seed: 1,
        birds: 8,
        duration_secs: 4.0 / 30.0,
        cameras: 3,
        width_px: 640,
        height_px: 360,
        render_video: true,
        ..aviary::synth::SynthConfig::default()
    };
    crate::common::generate_quick(dir.path(), config);
    dir
}

/// Every camera decoded a frame and shows the current one.
fn frames_shown(h: &AppHarness) -> bool {
    let s = h.state().session.as_ref().unwrap();
    s.cameras.iter().all(|c| c.texture.is_some() && c.shown_frame == Some(s.frame))
}

/// Landmarks: the list names each landmark with its views; Voronoi per view has one cell per
/// placed landmark; Calibration: the views with enough clicks and intrinsics solve.
fn exercise(h: &mut AppHarness) {
    wait_until(h, "the first frames", |a| a.frames_ready());
    h.run_steps(2);
    let s = h.state().session.as_ref().unwrap();
    let names = s.camera_names();
    let doc = s.doc.clone();
    assert!(frames_shown(h), "the worker decoded every camera's frame");
    // Step a frame: the views follow.
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(2);
    wait_until(h, "frame 1 shown", |a| {
        let s = a.session.as_ref().unwrap();
        s.frame == 1 && s.cameras.iter().all(|c| c.shown_frame == Some(1))
    });
    // Landmarks mode, Voronoi on every view.
    press(h, "Landmarks");
    assert_eq!(h.state().state.mode, Mode::Landmarks);
    for n in &names {
        h.state_mut().state.voronoi.insert(n.clone(), true);
    }
    h.run_steps(3);
    for (i, camera) in names.iter().enumerate() {
        let placed = doc
            .landmarks
            .by_camera
            .get(camera)
            .map(|m| m.values().filter(|p| matches!(p, ImagePoint::Placed { .. })).count())
            .unwrap_or(0);
        let s = h.state_mut().session.as_mut().unwrap();
        match s.voronoi(i) {
            Ok(v) => assert_eq!(v.cells.len(), placed, "{camera}: one Voronoi cell per placed landmark"),
            Err(e) => assert!(placed < 3, "{camera}: {placed} landmarks but no Voronoi: {e}"),
        }
    }
    let first = doc.project.spec.landmark_names.first().expect("the project names landmarks").clone();
    h.get_by_label_contains(&first);
    // Calibration: solve every view that can be.
    press(h, "Calibration");
    h.state_mut().solve(None);
    wait_until(h, "the solves", |a| !a.busy());
    h.run_steps(2);
    let s = h.state().session.as_ref().unwrap();
    for camera in &names {
        let clicks = s.correspondences(camera).len();
        let solvable = clicks >= 4 && doc.calibration.camera(camera).is_some();
        let solved = s.solves.get(camera).and_then(|st| st.result.as_ref()).is_some_and(|r| r.is_ok());
        assert_eq!(
            solved,
            solvable,
            "{camera}: {clicks} clicks, intrinsics {}",
            doc.calibration.camera(camera).is_some()
        );
        if solved {
            assert!(s.doc.calibration.camera(camera).is_some_and(is_posed));
        }
    }
}

#[test]
fn the_real_footage_project_opens_decodes_and_its_landmark_voronoi_and_calibration_views_work() {
    let (_dir, root) = encl4_copy();
    let mut h = open(&root, [1400.0, 900.0]);
    assert_eq!(h.state().session.as_ref().unwrap().cameras.len(), 5);
    exercise(&mut h);
}

#[test]
fn the_synthetic_demo_project_opens_decodes_and_its_landmark_voronoi_and_calibration_views_work() {
    let dir = demo_copy();
    let mut h = open(dir.path(), [1400.0, 900.0]);
    exercise(&mut h);
    // Its exact calibration solves every view.
    let s = h.state().session.as_ref().unwrap();
    assert!(s.camera_names().iter().all(|c| s.solves.get(c).is_some_and(|st| st.result.is_some())));
}

/// The Project panel makes the cameras' seeking proxies in the background (progress, then each
/// camera marked "proxy"), the views then show frames from them, and the setting switches the
/// views back to the videos.
#[test]
fn the_project_panel_makes_seeking_proxies_and_the_views_show_them() {
    let dir = demo_copy();
    let mut h = open(dir.path(), [1400.0, 900.0]);
    h.state_mut().state.mode = Mode::Project;
    wait_until(&mut h, "the first frames", |a| a.frames_ready());
    let cameras = h.state().session.as_ref().unwrap().cameras.len();
    assert!(h.state().session.as_ref().unwrap().cameras.iter().all(|c| c.proxy.is_none()));
    assert_eq!(h.query_all_by_label("video").count(), cameras, "each camera seeks in its video");
    assert!(h.state().status.contains("Make seeking proxies"), "the status line says so: {}", h.state().status);
    press(&mut h, "Make seeking proxies");
    assert!(h.state().busy(), "making proxies counts as background work");
    wait_until(&mut h, "the proxies", |a| !a.busy());
    wait_until(&mut h, "the views on the proxies", |a| {
        a.session.as_ref().unwrap().cameras.iter().all(|c| c.proxy.is_some())
    });
    assert!(h.state().messages.is_empty(), "{:?}", h.state().messages);
    assert!(h.state().status.contains("proxy made"), "{}", h.state().status);
    for c in &h.state().session.as_ref().unwrap().cameras {
        let proxy = c.proxy.as_ref().unwrap();
        assert_eq!(proxy, &dir.path().join("proxies").join(format!("{}.mp4", c.name)));
        assert!(proxy.exists());
    }
    h.run_steps(2);
    assert_eq!(h.query_all_by_label("proxy").count(), cameras, "each camera marked as seeking in its proxy");
    // Frames come from the proxies.
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(2);
    wait_until(&mut h, "frame 1 from the proxies", |a| {
        let s = a.session.as_ref().unwrap();
        s.frame == 1 && s.cameras.iter().all(|c| c.shown_frame == Some(1))
    });
    // Off: the views read the videos again.
    press(&mut h, "Show the proxies in the views");
    assert!(!h.state().state.seek_in_proxies);
    wait_until(&mut h, "the views on the videos", |a| {
        a.session.as_ref().unwrap().cameras.iter().all(|c| c.proxy.is_none() && c.info().is_some())
    });
    wait_until(&mut h, "frame 1 from the videos", |a| a.frames_ready());
}

fn shoot(h: &mut AppHarness, dir: &Path, name: &str) {
    h.run_steps(3);
    let image = h.render().expect("render");
    let path = dir.join(format!("{name}.png"));
    image.save(&path).expect("write the screenshot");
    eprintln!("wrote {}", path.display());
}

/// Writes a screenshot of every mode of both projects (to look at; asserts nothing of their
/// content). `AVIARY_SCREENSHOTS` names the folder (default `target/screenshots`), `AVIARY_DEMO`
/// a demo project (default `projects/demo`, else a small synthetic one).
/// `cargo test --test tests -- --ignored screenshots_of_every_mode --nocapture`
#[test]
#[ignore]
fn screenshots_of_every_mode() {
    let out = std::env::var_os("AVIARY_SCREENSHOTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::common::repo().join("target/screenshots"));
    std::fs::create_dir_all(&out).unwrap();
    let (_encl4_dir, encl4) = encl4_copy();
    let demo_dir = demo_copy();
    let demo = std::env::var_os("AVIARY_DEMO").map(PathBuf::from).unwrap_or_else(|| {
        let bundled = crate::common::repo().join("projects/demo");
        if bundled.join("project.toml").exists() {
            bundled
        } else {
            demo_dir.path().to_path_buf()
        }
    });
    // encl4 as the Run panel leaves it: its calibrated pair in runs, GoPro5's boxes detected.
    let mut project = aviary::project::Project::open(&encl4).unwrap();
    for c in &mut project.spec.cameras {
        c.in_runs = c.name == "GoPro3" || c.name == "GoPro5";
    }
    project.save().unwrap();
    let request = aviary::detect::run::DetectRequest {
        kind: aviary::config::DetectorKind::Bgsub,
        cameras: vec!["GoPro5".into()],
        frames: None,
        model: None,
        options: Default::default(),
    };
    aviary::detect::run::detect_project(&project, &request, &mut |_, _, _| true).unwrap();
    for (tag, root) in [("encl4", encl4), ("demo", demo)] {
        let real = tag == "encl4";
        let mut h = open(&root, [1400.0, 900.0]);
        wait_until(&mut h, "frames", |a| a.frames_ready());
        h.state_mut().session.as_mut().unwrap().doc.project.spec.name = tag.into();
        shoot(&mut h, &out, &format!("{tag}-1-project"));
        h.state_mut().state.mode = Mode::Landmarks;
        let names = h.state().session.as_ref().unwrap().camera_names();
        for n in &names {
            h.state_mut().state.voronoi.insert(n.clone(), true);
        }
        shoot(&mut h, &out, &format!("{tag}-2-landmarks-voronoi"));
        h.state_mut().focus(Some(0));
        shoot(&mut h, &out, &format!("{tag}-3-landmarks-focused"));
        h.state_mut().focus(None);
        for n in &names {
            h.state_mut().state.voronoi.insert(n.clone(), false);
        }
        h.state_mut().state.mode = Mode::Calibration;
        shoot(&mut h, &out, &format!("{tag}-4-calibration"));
        h.state_mut().solve(None);
        wait_until(&mut h, "solves", |a| !a.busy());
        shoot(&mut h, &out, &format!("{tag}-5-calibration-solved"));
        h.state_mut().state.mode = Mode::Matches;
        shoot(&mut h, &out, &format!("{tag}-6-matches-empty"));
        // encl4: its calibrated pair.
        h.state_mut().match_view.camera_a = Some(if real { 2 } else { 0 });
        h.state_mut().match_view.camera_b = Some(if real { 4 } else { 1 });
        h.run_steps(2);
        wait_until(&mut h, "matches", |a| {
            !a.match_view.busy() && (a.match_view.result.is_some() || a.match_view.error.is_some())
        });
        shoot(&mut h, &out, &format!("{tag}-7-matches"));
        h.state_mut().state.mode = Mode::Tracks;
        h.state_mut().state.show_params = true;
        shoot(&mut h, &out, &format!("{tag}-8-runs-empty-params"));
        h.state_mut().state.show_params = false;
        h.state_mut().run_form.fast = !real;
        h.state_mut().start_run();
        wait_until(&mut h, "the run", |a| !a.session.as_ref().unwrap().run_status.is_running());
        wait_until(&mut h, "its results", |a| {
            let s = a.session.as_ref().unwrap();
            s.run.is_some() || !matches!(s.run_status, aviary::gui::runs::RunStatus::Finished(_))
        });
        shoot(&mut h, &out, &format!("{tag}-9-run-done"));
        if let Some(track) = h
            .state()
            .session
            .as_ref()
            .and_then(|s| s.run.as_ref())
            .and_then(|r| r.tracks.iter().max_by_key(|t| t.rows.len()))
            .map(|t| t.track_id)
        {
            h.state_mut().select_track(Some(track), false);
            h.state_mut().step_candidate(1);
            shoot(&mut h, &out, &format!("{tag}-10-review"));
        }
        if h.state().session.as_ref().is_some_and(|s| s.run.is_some()) {
            h.state_mut().timeline_tab = aviary::gui::app::TimelineTab::Report;
            shoot(&mut h, &out, &format!("{tag}-11-report"));
        }
    }
}
