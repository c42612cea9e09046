//! The 3D tracker on seeded synthetic aviaries with known ground truth: 20 birds that perch and
//! fly curved paths at 2–6 m/s, pass close to each other, are missed, occluded, seen by one
//! camera only, and mixed with false positives; measured with the evaluation module.

use crate::common::{enclosure_rig, tempdir, Rng};
use aviary::config::{AssignmentMethod, TrackingConfig};
use aviary::eval::{evaluate_points, EvalReport, MotEventKind};
use aviary::geometry::{Camera, LensModel};
use aviary::project::layout::RunLayout;
use aviary::project::points::ENCLOSURE_DIMENSIONS_M;
use aviary::track::output::{read_point_table, read_switch_candidates, PointRecord};
use aviary::track::tracker::track_frames;
use aviary::track::{
    read_trajectories, BirdObservation3d, BoxRef, FrameObservations, PointSource, SingleViewObservation, Tracker,
    TrackingResult,
};
use nalgebra::{Point2, Point3, Vector3};

const FPS: f64 = 30.0;

/// How the synthetic detections are degraded.
#[derive(Clone, Copy)]
struct Degradation {
    /// Per-axis noise of a triangulated position, metres.
    noise_m: f64,
    /// Probability that a bird is not detected in a frame.
    p_miss: f64,
    /// Probability that a detected bird is seen by one camera only.
    p_single_view: f64,
    /// Per frame and bird, probability that an occlusion of 5–40 frames starts; while occluded a
    /// bird is seen by one camera only (probability `p_seen_when_occluded` per frame) or not at all.
    p_occlusion: f64,
    p_seen_when_occluded: f64,
    /// Expected false 3D points and false single-view boxes per frame.
    false_3d_per_frame: f64,
    false_single_per_frame: f64,
}

const DEFAULT_DEGRADATION: Degradation = Degradation {
    noise_m: 0.01,
    p_miss: 0.05,
    p_single_view: 0.08,
    p_occlusion: 0.002,
    p_seen_when_occluded: 0.6,
    false_3d_per_frame: 0.3,
    false_single_per_frame: 0.3,
};

struct Scene {
    cameras: Vec<Camera>,
    /// positions[bird][frame]
    positions: Vec<Vec<Point3<f64>>>,
    frames: Vec<FrameObservations>,
    /// Closest distance between two birds over the scene, and frames with a pair closer than 15 cm.
    closest_pair_m: f64,
    close_pair_frames: usize,
    max_speed_m_per_s: f64,
    /// occluded[bird][frame]
    occluded: Vec<Vec<bool>>,
}

fn inside(p: Point3<f64>) -> Point3<f64> {
    let (w, l, h) = ENCLOSURE_DIMENSIONS_M;
    Point3::new(p.x.clamp(0.15, w - 0.15), p.y.clamp(0.15, l - 0.15), p.z.clamp(0.2, h - 0.2))
}

fn random_site(rng: &mut Rng) -> Point3<f64> {
    let (w, l, h) = ENCLOSURE_DIMENSIONS_M;
    Point3::new(rng.range(0.2, w - 0.2), rng.range(0.2, l - 0.2), rng.range(0.3, h - 0.3))
}

/// One bird's path: perches (1–6 s) and flights between perches along cubic Bézier curves with
/// a smootherstep speed profile (zero speed and acceleration at both ends, mean 2.0–3.2 m/s so
/// the peak is 3.75–6 m/s). Perches are kept ≥ 15 cm from every other bird's perch.
fn bird_paths(rng: &mut Rng, birds: usize, frames: usize) -> Vec<Vec<Point3<f64>>> {
    let mut paths: Vec<Vec<Point3<f64>>> = vec![Vec::with_capacity(frames); birds];
    // Current perch of each bird (where it sits or is heading to).
    let mut perches: Vec<Point3<f64>> = Vec::new();
    for _ in 0..birds {
        loop {
            let p = random_site(rng);
            if perches.iter().all(|q| (p - q).norm() > 0.3) {
                perches.push(p);
                break;
            }
        }
    }
    for b in 0..birds {
        let mut pos = perches[b];
        let mut perching = rng.uniform() < 0.5;
        while paths[b].len() < frames {
            if perching {
                let n = (rng.range(1.0, 6.0) * FPS) as usize;
                paths[b].extend(std::iter::repeat_n(pos, n));
                perching = false;
                continue;
            }
            let target = random_site(rng);
            if (target - pos).norm() < 1.0
                || perches.iter().enumerate().any(|(o, q)| o != b && (target - q).norm() < 0.15)
            {
                continue;
            }
            let chord = target - pos;
            let len = chord.norm();
            let mut lateral = || Vector3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-0.5, 0.5));
            let (l1, l2) = (lateral() * 0.4 * len, lateral() * 0.4 * len);
            let (c1, c2) = (inside(pos + chord / 3.0 + l1), inside(pos + chord * (2.0 / 3.0) + l2));
            let flight = fly(&pos, &c1, &c2, &target, rng.range(2.0, 3.2));
            // Keep manoeuvres within 3 g (small birds turn hard, not harder): try another curve.
            let mut check = vec![pos, pos];
            check.extend(flight.iter().copied());
            check.push(target);
            if max_acceleration(&check) > MAX_ACCELERATION_M_PER_S2 {
                continue;
            }
            perches[b] = target;
            paths[b].extend(flight);
            pos = target;
            perching = true;
        }
        paths[b].truncate(frames);
    }
    paths
}

const MAX_ACCELERATION_M_PER_S2: f64 = 30.0;

fn max_acceleration(points: &[Point3<f64>]) -> f64 {
    points.windows(3).map(|w| ((w[2] - w[1]) - (w[1] - w[0])).norm() * FPS * FPS).fold(0.0, f64::max)
}

/// The positions, frame by frame, of a flight from `pos` (excluded) to `target` (included) along
/// a cubic Bézier curve, with a smootherstep speed profile over arc length (zero speed and
/// acceleration at both ends; peak 1.875 × the mean).
fn fly(
    pos: &Point3<f64>,
    c1: &Point3<f64>,
    c2: &Point3<f64>,
    target: &Point3<f64>,
    mean_speed: f64,
) -> Vec<Point3<f64>> {
    let samples = 400;
    let mut cumulative = vec![0.0];
    for i in 1..=samples {
        let (a, c) = (i as f64 / samples as f64, (i - 1) as f64 / samples as f64);
        let step = (bezier(pos, c1, c2, target, a) - bezier(pos, c1, c2, target, c)).norm();
        cumulative.push(cumulative[i - 1] + step);
    }
    let arc = cumulative[samples];
    let n = (arc / mean_speed * FPS).ceil() as usize;
    (1..=n)
        .map(|k| {
            let u = k as f64 / n as f64;
            let wanted = arc * u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            let i = cumulative.partition_point(|&c| c < wanted).clamp(1, samples);
            let frac = (wanted - cumulative[i - 1]) / (cumulative[i] - cumulative[i - 1]).max(1e-12);
            bezier(pos, c1, c2, target, (i as f64 - 1.0 + frac.clamp(0.0, 1.0)) / samples as f64)
        })
        .collect()
}

fn bezier(p0: &Point3<f64>, p1: &Point3<f64>, p2: &Point3<f64>, p3: &Point3<f64>, s: f64) -> Point3<f64> {
    let r = 1.0 - s;
    Point3::from(
        p0.coords * (r * r * r)
            + p1.coords * (3.0 * r * r * s)
            + p2.coords * (3.0 * r * s * s)
            + p3.coords * (s * s * s),
    )
}

/// A visible camera for a point, chosen at random.
fn visible_camera(rng: &mut Rng, cameras: &[Camera], p: &Point3<f64>) -> Option<(usize, Point2<f64>)> {
    let vis: Vec<(usize, Point2<f64>)> = cameras
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.project(p).filter(|q| c.contains(q)).map(|q| (i, q)))
        .collect();
    (!vis.is_empty()).then(|| vis[(rng.next_u64() % vis.len() as u64) as usize])
}

fn make_scene(seed: u64, seconds: f64, birds: usize, d: Degradation) -> Scene {
    let mut rng = Rng::new(seed);
    let cameras = enclosure_rig(LensModel::Standard);
    let n = (seconds * FPS) as usize;
    let positions = bird_paths(&mut rng, birds, n);
    let mut occluded_until = vec![0usize; birds];
    let mut occluded_log = vec![vec![false; n]; birds];
    let mut frames = Vec::with_capacity(n);
    for f in 0..n {
        let mut obs = FrameObservations { frame: f as i64, ..Default::default() };
        let mut boxes_in_camera = vec![0usize; cameras.len()];
        for b in 0..birds {
            if occluded_until[b] <= f && rng.uniform() < d.p_occlusion {
                occluded_until[b] = f + 5 + (rng.next_u64() % 36) as usize;
            }
            let occluded = occluded_until[b] > f;
            occluded_log[b][f] = occluded;
            if occluded && rng.uniform() >= d.p_seen_when_occluded {
                continue;
            }
            if !occluded && rng.uniform() < d.p_miss {
                continue;
            }
            let p = positions[b][f];
            if occluded || rng.uniform() < d.p_single_view {
                if let Some((cam, q)) = visible_camera(&mut rng, &cameras, &p) {
                    let pixel = Point2::new(q.x + 1.5 * rng.normal(), q.y + 1.5 * rng.normal());
                    let source = BoxRef { camera_index: cam, box_index: boxes_in_camera[cam] };
                    boxes_in_camera[cam] += 1;
                    obs.single_view.push(SingleViewObservation::new(&cameras[cam], source, pixel));
                }
                continue;
            }
            let n_views = 2 + (rng.next_u64() % 4) as usize;
            obs.birds.push(BirdObservation3d {
                position_m: p + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * d.noise_m,
                reprojection_px: (0..n_views).map(|_| rng.range(2.0, 30.0)).collect(),
                n_views,
                sources: (0..n_views).map(|c| BoxRef { camera_index: c, box_index: 0 }).collect(),
            });
        }
        // False positives.
        if rng.uniform() < d.false_3d_per_frame {
            obs.birds.push(BirdObservation3d {
                position_m: random_site(&mut rng),
                reprojection_px: vec![12.0, 18.0],
                n_views: 2,
                sources: vec![BoxRef { camera_index: 0, box_index: 99 }, BoxRef { camera_index: 1, box_index: 99 }],
            });
        }
        if rng.uniform() < d.false_single_per_frame {
            let cam = (rng.next_u64() % cameras.len() as u64) as usize;
            let pixel = Point2::new(rng.range(0.0, 1919.0), rng.range(0.0, 1079.0));
            obs.single_view.push(SingleViewObservation::new(
                &cameras[cam],
                BoxRef { camera_index: cam, box_index: 98 },
                pixel,
            ));
        }
        // Shuffle so the order carries no identity.
        for i in (1..obs.birds.len()).rev() {
            obs.birds.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        frames.push(obs);
    }
    let mut closest_pair_m = f64::INFINITY;
    let mut close_pair_frames = 0;
    for f in 0..n {
        let mut close = false;
        for a in 0..birds {
            for b in a + 1..birds {
                let d = (positions[a][f] - positions[b][f]).norm();
                closest_pair_m = closest_pair_m.min(d);
                close |= d < 0.15;
            }
        }
        close_pair_frames += close as usize;
    }
    let max_speed_m_per_s =
        positions.iter().flat_map(|p| p.windows(2).map(|w| (w[1] - w[0]).norm() * FPS)).fold(0.0, f64::max);
    Scene { cameras, positions, frames, closest_pair_m, close_pair_frames, max_speed_m_per_s, occluded: occluded_log }
}

fn ground_truth(scene: &Scene) -> Vec<PointRecord> {
    let n = scene.positions[0].len();
    let mut out = Vec::new();
    for f in 0..n {
        for (b, path) in scene.positions.iter().enumerate() {
            out.push(PointRecord {
                frame: f as i64,
                id: b as u64 + 1,
                position_m: path[f],
                velocity_m_per_s: None,
                n_views: None,
                reproj_px: None,
                state: None,
                line: 0,
            });
        }
    }
    out
}

/// Tracks a scene, writes the run folder, reads the trajectories back and evaluates them.
fn track_and_evaluate(scene: &Scene, config: &TrackingConfig) -> (TrackingResult, EvalReport) {
    let result = track_frames(config, FPS, scene.cameras.clone(), &scene.frames).unwrap();
    let dir = tempdir();
    let run = RunLayout::new(dir.path());
    result.write(&run).unwrap();
    let pred = read_trajectories(&run.trajectories).unwrap();
    assert_eq!(pred.len(), result.rows().len());
    let report = evaluate_points(&ground_truth(scene), &pred, 0.1, FPS);
    (result, report)
}

fn describe(name: &str, scene: &Scene, r: &EvalReport, t: &TrackingResult) -> String {
    format!(
        "{name}: IDF1 {:.4} HOTA {:.4} MOTA {:.4} IDSW {} ({:.2}/min) >60s {:.1}% (strict {:.1}%) >30s {:.1}% >10s {:.1}% RMSE {:.4} m \
         FP {} FN {} frag {} | tracks {} links {} candidates {} | scene: closest pair {:.3} m, {} frames with a pair < 15 cm, \
         max speed {:.2} m/s",
        r.identity.idf1,
        r.hota.HOTA,
        r.motmetrics.mota,
        r.paper.id_switches,
        r.paper.id_switches_per_minute,
        r.paper.pct_tracked_over_60s,
        r.paper.pct_tracked_over_60s_strict,
        r.paper.pct_tracked_over_30s,
        r.paper.pct_tracked_over_10s,
        r.rmse_m.unwrap_or(f64::NAN),
        r.motmetrics.num_false_positives,
        r.motmetrics.num_misses,
        r.motmetrics.num_fragmentations,
        t.summary.tracks,
        t.summary.gap_links,
        t.id_switch_candidates.len(),
        scene.closest_pair_m,
        scene.close_pair_frames,
        scene.max_speed_m_per_s,
    )
}

fn assert_targets(name: &str, scene: &Scene, r: &EvalReport, t: &TrackingResult) {
    let text = describe(name, scene, r, t);
    println!("{text}");
    assert!(r.identity.idf1 >= 0.95, "{text}");
    assert!(r.hota.HOTA >= 0.85, "{text}");
    assert!(r.paper.id_switches_per_minute <= 0.5, "{text}");
    assert!(r.paper.pct_tracked_over_60s >= 95.0, "{text}");
    assert!(r.rmse_m.unwrap() <= 0.02, "{text}");
}

#[test]
fn twenty_birds_for_90_seconds_meet_the_targets_and_greedy_baseline_does_worse() {
    let scene = make_scene(7, 90.0, 20, DEFAULT_DEGRADATION);
    // The scene is not trivial: birds fly fast and come close.
    assert!(scene.max_speed_m_per_s > 5.0 && scene.max_speed_m_per_s < 6.5, "{}", scene.max_speed_m_per_s);
    assert!(
        scene.close_pair_frames > 100 && scene.closest_pair_m < 0.08,
        "{} {}",
        scene.close_pair_frames,
        scene.closest_pair_m
    );
    let config = TrackingConfig::default();
    let (result, report) = track_and_evaluate(&scene, &config);
    assert_targets("hungarian", &scene, &report, &result);

    let greedy = TrackingConfig { assignment: AssignmentMethod::Greedy, ..config };
    let (g_result, g_report) = track_and_evaluate(&scene, &greedy);
    let text = describe("greedy", &scene, &g_report, &g_result);
    println!("{text}");
    assert!(g_report.paper.id_switches > report.paper.id_switches, "{text}");
    assert!(g_report.identity.idf1 < report.identity.idf1, "{text}");
    assert!(g_report.hota.AssA < report.hota.AssA, "{text}");
}

/// The 5-minute scene of the targets. Run with
/// `cargo test --test tests track::five_minute -- --ignored --nocapture`.
#[test]
#[ignore = "about a minute in a debug build; run on demand"]
fn five_minute_scene_meets_the_targets() {
    let scene = make_scene(11, 300.0, 20, DEFAULT_DEGRADATION);
    let (result, report) = track_and_evaluate(&scene, &TrackingConfig::default());
    assert_targets("hungarian 5 min", &scene, &report, &result);
    let greedy = TrackingConfig { assignment: AssignmentMethod::Greedy, ..TrackingConfig::default() };
    let (g_result, g_report) = track_and_evaluate(&scene, &greedy);
    println!("{}", describe("greedy 5 min", &scene, &g_report, &g_result));
}

#[test]
#[ignore]
fn scratch_variants() {
    let scene = make_scene(7, 90.0, 20, DEFAULT_DEGRADATION);
    let base = TrackingConfig::default();
    let variants = [
        ("default", base.clone()),
        ("q2000", TrackingConfig { jerk_psd_m2_per_s5: 2000.0, ..base.clone() }),
        ("no gap closing", TrackingConfig { gap_close_max_secs: 0.0, ..base.clone() }),
    ];
    for (name, cfg) in variants.into_iter().filter(|_| std::env::var("SCRATCH_DEGRADED").is_ok()) {
        let (r, e) = track_and_evaluate(&scene, &cfg);
        println!("{}", describe(name, &scene, &e, &r));
        println!("  {:?}", r.summary.counts);
    }
    let clean = Degradation {
        p_miss: 0.0,
        p_single_view: 0.0,
        p_occlusion: 0.0,
        p_seen_when_occluded: 0.0,
        false_3d_per_frame: 0.0,
        false_single_per_frame: 0.0,
        ..DEFAULT_DEGRADATION
    };
    let scene = make_scene(7, 90.0, 20, clean);
    let d = DEFAULT_DEGRADATION;
    let only = [
        ("all", d),
        (
            "occl+fp3d",
            Degradation {
                p_occlusion: d.p_occlusion,
                p_seen_when_occluded: d.p_seen_when_occluded,
                false_3d_per_frame: d.false_3d_per_frame,
                ..clean
            },
        ),
        (
            "occl+fp2d",
            Degradation {
                p_occlusion: d.p_occlusion,
                p_seen_when_occluded: d.p_seen_when_occluded,
                false_single_per_frame: d.false_single_per_frame,
                ..clean
            },
        ),
        (
            "occl+miss",
            Degradation {
                p_occlusion: d.p_occlusion,
                p_seen_when_occluded: d.p_seen_when_occluded,
                p_miss: d.p_miss,
                ..clean
            },
        ),
        (
            "occl+single",
            Degradation {
                p_occlusion: d.p_occlusion,
                p_seen_when_occluded: d.p_seen_when_occluded,
                p_single_view: d.p_single_view,
                ..clean
            },
        ),
    ];
    for (name, deg) in only {
        let scene = make_scene(7, 90.0, 20, deg);
        let (r, e) = track_and_evaluate(&scene, &base);
        println!("{}", describe(name, &scene, &e, &r));
    }
    for q in [] {
        let (r, e) = track_and_evaluate(
            &scene,
            &TrackingConfig { gap_close_max_secs: 0.0, jerk_psd_m2_per_s5: q, ..base.clone() },
        );
        println!("{}", describe(&format!("clean q{q}"), &scene, &e, &r));
    }
}

#[test]
#[ignore]
fn scratch_single_bird() {
    let clean = Degradation {
        p_miss: 0.0,
        p_single_view: 0.0,
        p_occlusion: 0.0,
        p_seen_when_occluded: 0.0,
        false_3d_per_frame: 0.0,
        false_single_per_frame: 0.0,
        ..DEFAULT_DEGRADATION
    };
    for seed in 1..4 {
        let scene = make_scene(seed, 60.0, 1, clean);
        let cfg = TrackingConfig { gap_close_max_secs: 0.0, ..TrackingConfig::default() };
        let mut tracker = Tracker::new(&cfg, FPS, scene.cameras.clone()).unwrap();
        for (f, obs) in scene.frames.iter().enumerate() {
            let before = tracker.live_tracks();
            tracker.step(obs).unwrap();
            if tracker.live_tracks() != before || f < 2 {
                let p = &scene.positions[0];
                let v = if f > 0 { (p[f] - p[f - 1]).norm() * FPS } else { 0.0 };
                let a = if f > 1 { ((p[f] - p[f - 1]) - (p[f - 1] - p[f - 2])).norm() * FPS * FPS } else { 0.0 };
                println!(
                    "seed {seed} frame {f}: live {} -> {}  speed {v:.2} acc {a:.2}",
                    before,
                    tracker.live_tracks()
                );
            }
        }
        let r = tracker.finish();
        println!("seed {seed}: tracks {}", r.summary.tracks);
    }
}

#[test]
#[ignore]
fn scratch_clean_losses() {
    let clean = Degradation {
        p_miss: 0.0,
        p_single_view: 0.0,
        p_occlusion: 0.0,
        p_seen_when_occluded: 0.0,
        false_3d_per_frame: 0.0,
        false_single_per_frame: 0.0,
        ..DEFAULT_DEGRADATION
    };
    let scene = make_scene(7, 90.0, 20, clean);
    let cfg = TrackingConfig { gap_close_max_secs: 0.0, ..TrackingConfig::default() };
    let mut tracker = Tracker::new(&cfg, FPS, scene.cameras.clone()).unwrap();
    for (f, obs) in scene.frames.iter().enumerate() {
        let before = tracker.live_tracks();
        tracker.step(obs).unwrap();
        if tracker.live_tracks() > before && f > 0 {
            // Which bird was reborn? The one closest to the observation nobody took: print all birds' kinematics near others.
            for b in 0..20 {
                let p = &scene.positions[b];
                let v = (p[f] - p[f - 1]).norm() * FPS;
                let a = ((p[f] - p[f - 1]) - (p[f - 1] - p[f - 2])).norm() * FPS * FPS;
                let nearest = (0..20)
                    .filter(|&o| o != b)
                    .map(|o| (scene.positions[o][f] - p[f]).norm())
                    .fold(f64::INFINITY, f64::min);
                if a > 10.0 || nearest < 0.15 {
                    println!("frame {f}: bird {b} speed {v:.2} acc {a:.1} nearest {nearest:.3}");
                }
            }
        }
    }
}

#[test]
#[ignore]
fn scratch_kf() {
    use aviary::track::kalman::{Kalman3d, MotionModel};
    let clean = Degradation {
        p_miss: 0.0,
        p_single_view: 0.0,
        p_occlusion: 0.0,
        p_seen_when_occluded: 0.0,
        false_3d_per_frame: 0.0,
        false_single_per_frame: 0.0,
        ..DEFAULT_DEGRADATION
    };
    let scene = make_scene(1, 60.0, 1, clean);
    let cfg = TrackingConfig::default();
    let model = MotionModel::new(1.0 / FPS, cfg.jerk_psd_m2_per_s5);
    let obs: Vec<Point3<f64>> = scene.frames.iter().map(|f| f.birds[0].position_m).collect();
    let mut kf = Kalman3d::new(
        &obs[0],
        cfg.position_std_m,
        cfg.initial_velocity_std_m_per_s,
        cfg.initial_acceleration_std_m_per_s2,
    );
    let mut worst = (0.0, 0);
    for f in 1..obs.len() {
        kf.predict(&model);
        let inn = kf.innovation_3d(&obs[f], cfg.position_std_m).unwrap();
        if inn.mahalanobis_sq > worst.0 {
            worst = (inn.mahalanobis_sq, f);
        }
        if inn.mahalanobis_sq > 10.0 {
            let p = &scene.positions[0];
            let a = ((p[f] - p[f - 1]) - (p[f - 1] - p[f - 2])).norm() * FPS * FPS;
            println!(
                "frame {f}: d2 {:.1} dist {:.3} acc {a:.1} kf acc {:.1} std_pos {:.4}",
                inn.mahalanobis_sq,
                inn.distance,
                kf.acceleration().norm(),
                kf.position_covariance().trace().sqrt()
            );
        }
        kf.update_3d(&obs[f], cfg.position_std_m);
    }
    println!("worst {worst:?}");
}

#[test]
#[ignore]
fn scratch_switches() {
    let d = DEFAULT_DEGRADATION;
    let clean = Degradation {
        p_miss: 0.0,
        p_single_view: 0.0,
        p_occlusion: 0.0,
        p_seen_when_occluded: 0.0,
        false_3d_per_frame: 0.0,
        false_single_per_frame: 0.0,
        ..DEFAULT_DEGRADATION
    };
    let deg = Degradation {
        p_occlusion: d.p_occlusion,
        p_seen_when_occluded: d.p_seen_when_occluded,
        p_miss: d.p_miss,
        ..clean
    };
    let scene = make_scene(7, 90.0, 20, deg);
    let result = track_frames(&TrackingConfig::default(), FPS, scene.cameras.clone(), &scene.frames).unwrap();
    let dir = tempdir();
    let run = RunLayout::new(dir.path());
    result.write(&run).unwrap();
    let pred = read_trajectories(&run.trajectories).unwrap();
    let gt = ground_truth(&scene);
    let frames = aviary::eval::point_distance_frames(&gt, &pred, 0.1);
    let mut acc = aviary::eval::MotAccumulator::new();
    for f in &frames {
        acc.update(f);
    }
    for e in acc.events().iter().filter(|e| e.kind == MotEventKind::Switch) {
        let b = (e.gt_id.unwrap() - 1) as usize;
        let f = e.frame as usize;
        let occl: String = (f.saturating_sub(45)..f + 5)
            .map(|k| if scene.occluded[b][k.min(scene.occluded[b].len() - 1)] { 'o' } else { '.' })
            .collect();
        let p = &scene.positions[b];
        let v = (p[f] - p[f - 1]).norm() * FPS;
        let nearest =
            (0..20).filter(|&o| o != b).map(|o| (scene.positions[o][f] - p[f]).norm()).fold(f64::INFINITY, f64::min);
        println!(
            "switch frame {f} bird {} -> track {:?} speed {v:.2} nearest {nearest:.2} occl {occl}",
            b + 1,
            e.pred_id
        );
    }
    for l in &result.links {
        println!("link {:?}", l);
    }
}
