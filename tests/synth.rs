//! The synthetic aviary against its own exact truth: the written project opens and checks, the
//! calibration round-trips, landmark pixels land on the rendered frame bars, ground-truth points
//! reproject inside the rendered silhouette boxes, the sparse (no-video) visibility agrees with
//! the z-buffer, a seed reproduces bit-identically, and SIFT finds structure on a rendered frame
//! comparable to the real footage. Scenes are small (480×270, a few birds, half a second).

use crate::common::shared;
use aviary::calib::CalibrationSet;
use aviary::project::points::load_world_points;
use aviary::project::{ImagePoint, ImagePoints, Project};
use aviary::synth::render::{geometric_box, BirdShape, CameraRays};
use aviary::synth::{generate, is_bar, Synth, SynthConfig};
use opencv::core::{KeyPoint, Mat, Vector};
use opencv::prelude::*;
use opencv::{features2d, imgcodecs, imgproc};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn small_config(seed: u64) -> SynthConfig {
    SynthConfig { seed, birds: 8, duration_secs: 0.5, width_px: 480, height_px: 270, ..SynthConfig::default() }
}

/// One generated project shared by the tests that only read it.
fn project_dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = crate::common::fixture_dir("synth-project");
        generate(&dir, &small_config(5), &|_| {}).expect("generate");
        dir
    })
}

fn files_of(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_written_project_opens_checks_and_its_calibration_round_trips() {
    let dir = project_dir();
    let project = Project::open(dir).unwrap();
    assert_eq!(project.spec.cameras.len(), 5);
    assert_eq!(project.spec.landmark_names.len(), 33);
    let out = Command::new(env!("CARGO_BIN_EXE_aviary")).arg("check").arg(dir).output().unwrap();
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));

    // The calibration file holds exactly the cameras that rendered the scene.
    let synth = Synth::new(&small_config(5)).unwrap();
    let layout = project.layout();
    let loaded = CalibrationSet::load(&layout.calibration).unwrap();
    assert_eq!(loaded.cameras, synth.scene.cameras);

    // Landmark pixels are the loaded cameras' projections of landmarks_3d.csv.
    let truth = load_world_points(&dir.join("landmarks_3d.csv")).unwrap();
    let clicks = ImagePoints::load(&layout.landmarks).unwrap();
    let mut placed = 0;
    for cam in &loaded.cameras {
        for wp in &truth {
            match clicks.get(&cam.name, &wp.name).expect("every camera lists every landmark") {
                ImagePoint::Placed { x_px, y_px } => {
                    let q = cam.project(&wp.position()).unwrap();
                    assert!((q.x - x_px).abs() < 1e-9 && (q.y - y_px).abs() < 1e-9, "{} {}", cam.name, wp.name);
                    placed += 1;
                }
                ImagePoint::Skipped => {}
            }
        }
    }
    assert!(placed >= 5 * 8, "only {placed} landmark placements over 5 cameras");

    // Calibration clicks likewise, for the calibration points.
    let points = load_world_points(&layout.calibration_points).unwrap();
    assert!(points.len() >= 8);
    let cal_clicks = ImagePoints::load(&layout.calibration_clicks).unwrap();
    for cam in &loaded.cameras {
        let n = cal_clicks.placed(&cam.name).len();
        assert!(n >= 4, "{} sees only {n} calibration points", cam.name);
    }

    // Truth tables: every bird in every frame; detections linked to birds or marked false.
    let gt3d = std::fs::read_to_string(dir.join("gt_3d.csv")).unwrap();
    assert_eq!(gt3d.lines().count(), 1 + 15 * 8);
    assert!(gt3d.lines().next().unwrap() == "frame,bird_id,x,y,z,state");
    for cam in &project.spec.cameras {
        let dets = std::fs::read_to_string(layout.detections(&cam.name)).unwrap();
        assert_eq!(dets.lines().next().unwrap(), "frame,xmin,ymin,xmax,ymax,confidence");
        let truth = std::fs::read_to_string(layout.detections_dir.join(format!("{}_truth.csv", cam.name))).unwrap();
        let n_det = dets.lines().count() - 1;
        let mut linked = std::collections::BTreeSet::new();
        for line in truth.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            linked.insert((f[0].parse::<usize>().unwrap(), f[1].parse::<usize>().unwrap()));
            if !f[2].is_empty() {
                assert!((1..=8).contains(&f[2].parse::<usize>().unwrap()));
            }
        }
        assert_eq!(linked.len(), n_det, "{}: every detection has a truth row", cam.name);
        let gt2d = std::fs::read_to_string(dir.join(format!("gt_2d_{}.csv", cam.name))).unwrap();
        assert_eq!(gt2d.lines().next().unwrap(), "frame,bird_id,xmin,ymin,xmax,ymax,visible_fraction");
    }
}

#[test]
fn camera_rays_invert_the_calibrated_projection() {
    let synth = Synth::new(&small_config(2)).unwrap();
    for cam in &synth.scene.cameras {
        let rays = CameraRays::new(cam);
        for (u, v) in [(0.0, 0.0), (479.0, 269.0), (240.3, 135.7), (10.0, 260.0), (470.0, 5.0)] {
            let ray = rays.ray(u, v).unwrap();
            let p = ray.origin + ray.dir * 2.0;
            let q = cam.project(&p).unwrap();
            assert!((q.x - u).abs() < 1e-6 && (q.y - v).abs() < 1e-6, "{}: ({u},{v}) → {q}", cam.name);
            // The renderer's cached projection is the calibrated camera's.
            let fast = rays.project(&p).unwrap();
            assert!((fast - q).norm() < 1e-9, "{}: {fast} vs {q}", cam.name);
        }
    }
}

#[test]
fn landmark_pixels_land_on_the_rendered_frame_bars() {
    for seed in [3, 9, 21] {
        landmarks_on_bars(seed);
    }
}

fn landmarks_on_bars(seed: u64) {
    let synth = Synth::new(&small_config(seed)).unwrap();
    let clicks = synth.image_points(&synth.scene.landmarks);
    let mut checked = 0;
    for (c, cam) in synth.scene.cameras.iter().enumerate() {
        let view = synth.render_static(c, false);
        for lm in &synth.scene.landmarks {
            let Some(ImagePoint::Placed { x_px, y_px }) = clicks.get(&cam.name, &lm.name) else { continue };
            let (x, y) = (x_px.round() as usize, y_px.round() as usize);
            let what = view.primitive[y * view.width + x];
            let what = synth.scene.primitives.get(what as usize).map(|p| format!("{:?}", p.material));
            assert!(
                is_bar(&synth, &view, x, y),
                "seed {seed} {} {}: pixel ({x},{y}) from ({x_px:.2},{y_px:.2}) is {what:?}, not a bar",
                cam.name,
                lm.name
            );
            // The renderer's own ray through the landmark pixel first meets a bar that holds the
            // joint, in front of the joint's centre.
            let ray = synth.rays[c].ray(x_px, y_px).unwrap();
            let (depth, prim) = synth.scene.depth(&ray);
            let dist = (lm.position - cam.centre_in_world()).norm();
            let prim = &synth.scene.primitives[prim.expect("a primitive")];
            assert!(prim.shape.contains(&lm.position, 1e-9), "{} {}: another surface is seen", cam.name, lm.name);
            assert!(depth <= dist + 1e-9, "{} {}: depth {depth} beyond {dist}", cam.name, lm.name);
            checked += 1;
        }
    }
    assert!(checked >= 40, "only {checked} landmarks checked");
}

#[test]
fn ground_truth_points_reproject_inside_the_rendered_silhouette_boxes() {
    let synth = Synth::new(&SynthConfig { birds: 12, ..small_config(4) }).unwrap();
    let (mut full, mut partial, mut equal_small) = (0, 0, 0);
    for (c, cam) in synth.scene.cameras.iter().enumerate() {
        let view = synth.render_static(c, true);
        let depth_only = synth.render_static(c, false);
        assert_eq!(view.depth, depth_only.depth, "colour does not change the depth buffer");
        for frame in [0, 7, 14] {
            let rendered = synth.render_frame(c, &view, frame);
            let sparse = synth.views_without_render(c, &depth_only, frame);
            let poses = synth.poses(frame);
            let shapes = synth.bird_shapes(frame);
            for (v, s) in rendered.views.iter().zip(&sparse) {
                // The sparse depth test never sees a bird the z-buffer hides, sees every bird the
                // z-buffer shows a quarter of (a thinner sliver can fall between its samples),
                // and agrees exactly for boxes it samples at every pixel.
                let what = format!("{} frame {frame} bird {}", cam.name, v.index);
                assert!(s.box_px.is_none() || v.box_px.is_some(), "{what}: seen only by the sparse test");
                assert!(v.visible_fraction < 0.25 || s.box_px.is_some(), "{what}: missed by the sparse test");
                let Some(b) = v.box_px else { continue };
                let g = geometric_box(&synth.rays[c], &shapes[v.index]).unwrap();
                let side = (g[2].ceil() - g[0].floor()).max(g[3].ceil() - g[1].floor()) + 1.0;
                if side <= synth.config.render.no_video_grid as f64 {
                    assert_eq!(Some(b), s.box_px, "{what}");
                    assert!((v.visible_fraction - s.visible_fraction).abs() < 1e-12);
                    equal_small += 1;
                }
                // The box is exactly the bird's pixels in the id buffer.
                let id = (v.index + 1) as u16;
                let w = view.width;
                let inside = |x: usize, y: usize| rendered.bird_id[y * w + x] == id;
                let (x0, y0) = ((b[0] + 0.5) as usize, (b[1] + 0.5) as usize);
                let (x1, y1) = ((b[2] - 0.5) as usize, (b[3] - 0.5) as usize);
                assert!((x0..=x1).any(|x| inside(x, y0)) && (x0..=x1).any(|x| inside(x, y1)));
                assert!((y0..=y1).any(|y| inside(x0, y)) && (y0..=y1).any(|y| inside(x1, y)));
                if v.visible_fraction >= 0.999 {
                    // Fully visible: the 3D truth reprojects inside; the rendered silhouette lies
                    // inside the analytic outline (pixel centres inside it), and the outline of
                    // the body and head (parts wider than a pixel) inside the silhouette.
                    let q = cam.project(&poses[v.index].position).unwrap();
                    assert!(
                        q.x >= b[0] - 1.0 && q.x <= b[2] + 1.0 && q.y >= b[1] - 1.0 && q.y <= b[3] + 1.0,
                        "{} frame {frame} bird {}: {q} outside {b:?}",
                        cam.name,
                        v.index
                    );
                    let tol = 0.5 + 1e-9;
                    assert!(
                        b[0] >= g[0] - tol && b[1] >= g[1] - tol && b[2] <= g[2] + tol && b[3] <= g[3] + tol,
                        "{} bird {}: silhouette {b:?} outside outline {g:?}",
                        cam.name,
                        v.index
                    );
                    let core = BirdShape { parts: shapes[v.index].parts[..2].to_vec(), ..shapes[v.index].clone() };
                    let gc = geometric_box(&synth.rays[c], &core).unwrap();
                    assert!(
                        gc[0] >= b[0] - 1.0 && gc[1] >= b[1] - 1.0 && gc[2] <= b[2] + 1.0 && gc[3] <= b[3] + 1.0,
                        "{} bird {}: body outline {gc:?} outside silhouette {b:?}",
                        cam.name,
                        v.index
                    );
                    full += 1;
                } else {
                    partial += 1;
                }
            }
        }
    }
    assert!(full >= 20, "only {full} fully visible bird views");
    assert!(equal_small >= 20, "only {equal_small} small boxes compared");
    let _ = partial;
}

#[test]
fn one_seed_reproduces_bit_identically_and_two_seeds_differ() {
    let cfg = |seed| SynthConfig {
        seed,
        birds: 4,
        duration_secs: 0.2,
        cameras: 2,
        width_px: 320,
        height_px: 180,
        ..SynthConfig::default()
    };
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("synth-seeds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let dirs = [base.join("a/scene"), base.join("b/scene"), base.join("c/scene")];
    generate(&dirs[0], &cfg(11), &|_| {}).unwrap();
    generate(&dirs[1], &cfg(11), &|_| {}).unwrap();
    generate(&dirs[2], &cfg(12), &|_| {}).unwrap();
    let files = files_of(&dirs[0]);
    assert_eq!(files, files_of(&dirs[1]));
    assert!(files.iter().any(|f| f.extension().is_some_and(|e| e == "mp4" || e == "png")));
    for f in &files {
        let a = std::fs::read(dirs[0].join(f)).unwrap();
        let b = std::fs::read(dirs[1].join(f)).unwrap();
        assert!(a == b, "{} differs between two runs of one seed", f.display());
    }
    for f in ["gt_3d.csv", "calibration.json", "landmarks.csv", "birds.csv"] {
        let a = std::fs::read(dirs[0].join(f)).unwrap();
        let c = std::fs::read(dirs[2].join(f)).unwrap();
        assert!(a != c, "{f} is the same for two seeds");
    }
    // A second generation into an existing project is refused, not overwritten.
    let err = generate(&dirs[0], &cfg(11), &|_| {}).unwrap_err();
    assert!(err.to_string().contains("already exists"), "{err}");
    let _ = std::fs::remove_dir_all(&base);
}

fn sift_count(gray: &Mat) -> usize {
    let mut sift = features2d::SIFT::create_def().unwrap();
    let mut kps = Vector::<KeyPoint>::new();
    sift.detect_def(gray, &mut kps).unwrap();
    kps.len()
}

fn gray_resized(bgr: &Mat, w: i32, h: i32) -> Mat {
    let mut small = Mat::default();
    imgproc::resize(bgr, &mut small, opencv::core::Size::new(w, h), 0.0, 0.0, imgproc::INTER_AREA).unwrap();
    let mut gray = Mat::default();
    imgproc::cvt_color_def(&small, &mut gray, imgproc::COLOR_BGR2GRAY).unwrap();
    gray
}

#[test]
fn sift_finds_structure_on_a_rendered_frame_like_on_the_real_footage() {
    let cfg = SynthConfig { width_px: 640, height_px: 360, birds: 20, ..small_config(6) };
    let synth = Synth::new(&cfg).unwrap();
    let mut synthetic = Vec::new();
    let mut real = Vec::new();
    for c in [0usize, 1, 2] {
        let view = synth.render_static(c, true);
        let frame = synth.render_frame(c, &view, 0);
        let mat = aviary::synth::to_mat(&frame.bgr, cfg.width_px, cfg.height_px).unwrap();
        synthetic.push(sift_count(&gray_resized(&mat, 640, 360)));
        let path = shared().join(format!("data/real-encl4/first-frames/GoPro{}_frame_0000.jpg", c + 1));
        let real_frame = imgcodecs::imread(&path, imgcodecs::IMREAD_COLOR).unwrap();
        real.push(sift_count(&gray_resized(&real_frame, 640, 360)));
    }
    let (s, r): (usize, usize) = (synthetic.iter().sum(), real.iter().sum());
    eprintln!("SIFT keypoints at 640×360: synthetic {synthetic:?}, real {real:?}");
    assert!(synthetic.iter().all(|&n| n >= 200), "synthetic frames have too little texture: {synthetic:?}");
    assert!(s * 3 >= r && s <= r * 3, "synthetic {s} vs real {r} keypoints differ by more than 3×");
}

#[test]
fn written_frames_are_the_rendered_frames() {
    // Lossless PNG frames: bit-exact, read back through the project's own frame source.
    let mut cfg =
        SynthConfig { birds: 5, duration_secs: 0.2, cameras: 2, width_px: 320, height_px: 180, ..small_config(8) };
    cfg.render.png_frames = true;
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("synth-png-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    generate(&dir, &cfg, &|_| {}).unwrap();
    let project = Project::open(&dir).unwrap();
    let synth = Synth::new(&cfg).unwrap();
    for (c, spec) in project.spec.cameras.iter().enumerate() {
        assert!(spec.source.ends_with("%06d.png"), "{}", spec.source);
        let mut source = aviary::video::open_camera(&project, spec).unwrap();
        assert_eq!(source.info().frame_count, 6);
        let view = synth.render_static(c, true);
        for f in [0, 5] {
            let mat = source.read(f).unwrap();
            let expected = synth.render_frame(c, &view, f);
            assert!(mat.data_bytes().unwrap() == expected.bgr.as_slice(), "{} frame {f}", spec.name);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);

    // The shared project's H.264 video decodes close to the render (same colour order and layout).
    let dir = project_dir();
    let project = Project::open(dir).unwrap();
    let synth = Synth::new(&small_config(5)).unwrap();
    let spec = &project.spec.cameras[1];
    let mut video = aviary::video::open_camera(&project, spec).unwrap();
    assert_eq!(video.info().frame_count, 15);
    let decoded = video.read(4).unwrap();
    let expected = synth.render_frame(1, &synth.render_static(1, true), 4);
    let bytes = decoded.data_bytes().unwrap();
    let mean_abs =
        bytes.iter().zip(&expected.bgr).map(|(a, b)| (*a as f64 - *b as f64).abs()).sum::<f64>() / bytes.len() as f64;
    assert!(mean_abs < 6.0, "decoded video differs from the render by {mean_abs:.2} levels on average");
}

#[test]
fn the_engine_recovers_every_camera_pose_from_the_synthetic_calibration_clicks() {
    // Copy the project without its videos, then solve each pose by PnP from the exact clicks
    // (the command uses the intrinsics and ignores the stored pose).
    let src = project_dir();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("synth-pnp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["project.toml", "calibration.json", "calibration_points.csv", "calibration_clicks.csv"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    let truth = Synth::new(&small_config(5)).unwrap().scene.cameras;
    for cam in &truth {
        let out = Command::new(env!("CARGO_BIN_EXE_aviary"))
            .args(["calibrate", "extrinsics"])
            .arg(&dir)
            .args(["--camera", &cam.name, "--json"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}: {}", cam.name, String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for k in 0..3 {
            let r = v["rvec"][k].as_f64().unwrap();
            let t = v["tvec"][k].as_f64().unwrap();
            assert!((r - cam.rvec[k]).abs() < 1e-6, "{} rvec[{k}] {r} vs {}", cam.name, cam.rvec[k]);
            assert!((t - cam.tvec[k]).abs() < 1e-6, "{} tvec[{k}] {t} vs {}", cam.name, cam.tvec[k]);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// (frame, bird) → (position, state) from a scene's `gt_3d.csv`.
fn gt_positions(dir: &Path) -> std::collections::BTreeMap<i64, Vec<(nalgebra::Point3<f64>, String)>> {
    let mut out: std::collections::BTreeMap<i64, Vec<_>> = Default::default();
    let mut reader = csv::Reader::from_path(dir.join("gt_3d.csv")).unwrap();
    for row in reader.records() {
        let r = row.unwrap();
        let v = |i: usize| r[i].parse::<f64>().unwrap();
        out.entry(r[0].parse().unwrap()).or_default().push((nalgebra::Point3::new(v(2), v(3), v(4)), r[5].to_string()));
    }
    out
}

/// The closest a flying bird came to a bird that was not hopping, over every frame, metres.
fn closest_flight_pass(dir: &Path) -> f64 {
    let mut closest = f64::INFINITY;
    for birds in gt_positions(dir).values() {
        for (i, (p, s)) in birds.iter().enumerate() {
            for (q, t) in &birds[i + 1..] {
                let flying = s == "flying" || t == "flying";
                if flying && s != "hopping" && t != "hopping" {
                    closest = closest.min((p - q).norm());
                }
            }
        }
    }
    closest
}

/// By default flights ignore the other birds (a bird can fly through a perched one); with
/// `birds.min_flight_separation_m` every frame keeps flying birds that far from the others.
#[test]
fn flights_keep_their_distance_from_other_birds_when_asked() {
    let dir = crate::common::tempdir();
    let base = SynthConfig { seed: 5, birds: 20, duration_secs: 30.0, render_video: false, ..Default::default() };
    generate(&dir.path().join("free"), &base, &|_| {}).unwrap();
    let free = closest_flight_pass(&dir.path().join("free"));
    assert!(free < 0.05, "without the option a flight passed {free} m from another bird");
    let mut apart = base.clone();
    apart.bird.min_flight_separation_m = 0.10;
    generate(&dir.path().join("apart"), &apart, &|_| {}).unwrap();
    let closest = closest_flight_pass(&dir.path().join("apart"));
    // gt_3d.csv holds millimetres: two rounded points are off by at most √3 mm together.
    assert!(closest >= 0.10 - 0.0018, "a flight passed {closest} m from another bird");
    // Still a busy scene: as many birds, and most of them fly in 30 s.
    let flew: std::collections::BTreeSet<usize> = gt_positions(&dir.path().join("apart"))
        .values()
        .flat_map(|b| b.iter().enumerate().filter(|(_, (_, s))| s == "flying").map(|(i, _)| i))
        .collect();
    assert!(flew.len() >= 15, "{} birds flew", flew.len());
}

/// The simulated band reader (`detections/<cam>_bands.csv`) against the truth of its boxes:
/// readings name colours the box's birds wear at the configured rate, misreads are rare, white
/// (unreadable) is never reported, and no two birds of the roster show the same readable colours.
#[test]
fn the_simulated_band_reader_reads_the_box_birds_colours_at_its_rate() {
    use aviary::detect::{DetectionTable, DetectionTruth};
    use aviary::track::bands::{BandReadings, Roster};
    let dir = crate::common::tempdir();
    let project = dir.path().join("scene");
    let cfg = SynthConfig { seed: 7, birds: 20, duration_secs: 20.0, render_video: false, ..SynthConfig::default() };
    generate(&project, &cfg, &|_| {}).unwrap();
    let roster = Roster::load(&project.join("birds.csv")).unwrap();
    assert_eq!(roster.birds.len(), 20);
    let shows = |id: u32| {
        let b = roster.birds.iter().find(|b| b.bird_id == id as u64).unwrap();
        let mut s: Vec<String> = b.bands.iter().filter(|c| c.as_str() != "white").cloned().collect();
        s.sort();
        s.dedup();
        s
    };
    let mut sets: Vec<Vec<String>> = (1..=20).map(shows).collect();
    sets.sort();
    sets.dedup();
    assert_eq!(sets.len(), 20, "two birds show the same readable colours");
    let (mut chances, mut read, mut right, mut wrong, mut boxes) = (0usize, 0usize, 0usize, 0usize, 0usize);
    for cam in 1..=5 {
        let det = DetectionTable::load(&project.join(format!("detections/cam{cam}.csv"))).unwrap();
        let truth = DetectionTruth::load(&project.join(format!("detections/cam{cam}_truth.csv"))).unwrap();
        let bands = BandReadings::load(&project.join(format!("detections/cam{cam}_bands.csv"))).unwrap();
        for (&f, dets) in &det.frames {
            for k in 0..dets.len() {
                boxes += 1;
                let mut worn: Vec<String> = truth.birds(f, k).iter().flat_map(|&b| shows(b)).collect();
                worn.sort();
                worn.dedup();
                chances += worn.len();
                for c in bands.boxes.get(&(f, k)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    assert_ne!(c, "white", "white was read (frame {f}, box {k})");
                    read += 1;
                    if worn.contains(c) {
                        right += 1;
                    } else {
                        wrong += 1;
                    }
                }
            }
        }
    }
    let rate = right as f64 / chances as f64;
    let misreads = wrong as f64 / boxes as f64;
    eprintln!("{read} readings: {rate:.4} of {chances} chances, {misreads:.4} misreads per box");
    assert!((rate - 0.12).abs() < 0.01, "read rate {rate}");
    assert!((misreads - 0.01).abs() < 0.003, "misreads per box {misreads}");
}

/// The image band reader (`aviary bands`) on rendered 1080p video against the boxes' truth:
/// nearly every reading is a colour a bird in the box wears. (How often it reads depends on the
/// clip: its background is the median of frames spread over it, and a bird perched for most of
/// a clip is part of that background — measured 5.4 % of the chances on this 3 s clip, 11–17 %
/// per camera on a 10 s one, where the simulated reader assumes 12 %; see README.)
#[test]
fn the_band_reader_reads_rendered_leg_bands_mostly_right() {
    use aviary::detect::DetectionTruth;
    use aviary::track::bands::{BandReadings, Roster};
    let dir = crate::common::tempdir();
    let project = dir.path().join("scene");
    // 3 s: the reader's background is the median of frames spread over the clip, so a
    // shorter one holds every bird in its background.
    let mut cfg = SynthConfig { seed: 11, birds: 20, cameras: 2, duration_secs: 3.0, ..SynthConfig::default() };
    cfg.bird.min_flight_separation_m = 0.1;
    generate(&project, &cfg, &|_| {}).unwrap();
    let simulated = BandReadings::load(&project.join("detections/cam1_bands.csv")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_aviary")).arg("bands").arg(&project).output().unwrap();
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "aviary bands: {}{}", printed, String::from_utf8_lossy(&out.stderr));
    eprintln!("{printed}");
    let roster = Roster::load(&project.join("birds.csv")).unwrap();
    let (mut right, mut wrong, mut chances) = (0usize, 0usize, 0usize);
    for cam in 1..=2 {
        let truth = DetectionTruth::load(&project.join(format!("detections/cam{cam}_truth.csv"))).unwrap();
        let read = BandReadings::load(&project.join(format!("detections/cam{cam}_bands.csv"))).unwrap();
        for (&f, boxes) in &truth.frames {
            for (k, ids) in boxes.iter().enumerate() {
                let mut worn: Vec<String> = ids
                    .iter()
                    .flat_map(|&id| roster.birds.iter().find(|b| b.bird_id == id as u64).unwrap().bands.clone())
                    .filter(|c| c != "white")
                    .collect();
                worn.sort();
                worn.dedup();
                chances += worn.len();
                for c in read.boxes.get(&(f, k)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    assert_ne!(c, "white");
                    if worn.contains(c) {
                        right += 1;
                    } else {
                        wrong += 1;
                    }
                }
            }
        }
    }
    // The image reader's file replaced the simulated one.
    assert_ne!(BandReadings::load(&project.join("detections/cam1_bands.csv")).unwrap(), simulated);
    let precision = right as f64 / (right + wrong).max(1) as f64;
    let rate = right as f64 / chances.max(1) as f64;
    eprintln!("{right} right, {wrong} wrong readings: precision {precision:.3}, {rate:.3} of {chances} chances read");
    // Measured: 316 right, 30 wrong (0.913), 0.054 of 5808 chances.
    assert!(right >= 150, "{right} right readings");
    assert!(precision >= 0.88, "precision {precision}");
    assert!(rate >= 0.03, "read rate {rate}");
}
