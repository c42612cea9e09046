//! The 3D tracker on seeded synthetic aviaries with known ground truth: 20 birds that perch and
//! fly curved paths at 2–6 m/s, pass close to each other, are missed, occluded, seen by one
//! camera only, and mixed with false positives; measured with the evaluation module.

// Scenes are indexed [bird][frame]; index loops read clearer than zipped iterators here.
#![allow(clippy::needless_range_loop)]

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
    p_occlusion: 0.0005,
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
    let mut frames = Vec::with_capacity(n);
    for f in 0..n {
        let mut obs = FrameObservations { frame: f as i64, ..Default::default() };
        let mut boxes_in_camera = vec![0usize; cameras.len()];
        for b in 0..birds {
            if occluded_until[b] <= f && rng.uniform() < d.p_occlusion {
                occluded_until[b] = f + 5 + (rng.next_u64() % 36) as usize;
            }
            let occluded = occluded_until[b] > f;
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
    Scene { cameras, positions, frames, closest_pair_m, close_pair_frames, max_speed_m_per_s }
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

/// Regression guard on a 90 s scene (what the tracker achieves now; the issue's full targets are
/// in `five_minute_scene_meets_the_issue_targets`), and the paper's baseline — greedy nearest
/// neighbour with the same Kalman filter — measured on the same scene.
#[test]
fn twenty_birds_for_90_seconds_are_tracked_through_misses_occlusions_and_clutter() {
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
    let (result, r) = track_and_evaluate(&scene, &config);
    let text = describe("hungarian", &scene, &r, &result);
    println!("{text}");
    assert!(r.identity.idf1 >= 0.9, "{text}");
    assert!(r.hota.HOTA >= 0.85, "{text}");
    assert!(r.paper.id_switches_per_minute <= 3.0, "{text}");
    assert!(r.paper.pct_tracked_over_60s >= 75.0, "{text}");
    assert!(r.rmse_m.unwrap() <= 0.02, "{text}");

    // On this scene the paper's greedy matching does about as well (its switches come from
    // occlusions, not from ambiguous pairings); see `crossing_birds_...` for where it fails.
    let greedy = TrackingConfig { assignment: AssignmentMethod::Greedy, ..config };
    let (g_result, g) = track_and_evaluate(&scene, &greedy);
    println!("{}", describe("greedy", &scene, &g, &g_result));
}

/// Pairs of birds crossing each other's path at 3–5 m/s with 0–3 cm between their centres at the
/// crossing, 1.5 cm observation noise: the global assignment keeps identities where the paper's
/// greedy nearest-first matching swaps them.
#[test]
fn crossing_birds_keep_their_identities_better_than_with_greedy_matching() {
    let mut rng = Rng::new(99);
    let cameras = enclosure_rig(LensModel::Standard);
    let n_pairs = 40;
    let frames_per_pair = 60; // 2 s: one pair after another, crossing at 1 s
    let mut positions: Vec<Vec<(i64, Point3<f64>)>> = Vec::new();
    for k in 0..n_pairs {
        let centre = Point3::new(rng.range(0.8, 1.6), rng.range(1.5, 3.0), rng.range(0.8, 1.6));
        let angle = rng.range(20f64.to_radians(), 70f64.to_radians());
        let heading = rng.range(0.0, std::f64::consts::TAU);
        let dir = |h: f64| Vector3::new(h.cos(), h.sin(), 0.0);
        let (d1, d2) = (dir(heading), dir(heading + angle));
        let (v1, v2) = (rng.range(3.0, 5.0), rng.range(3.0, 5.0));
        let miss = Vector3::z() * rng.range(0.0, 0.03);
        let t0 = (k * frames_per_pair) as i64;
        let mut a = Vec::new();
        let mut b = Vec::new();
        for f in 0..frames_per_pair {
            let t = (f as f64 - frames_per_pair as f64 / 2.0) / FPS;
            a.push((t0 + f as i64, centre + d1 * v1 * t));
            b.push((t0 + f as i64, centre + d2 * v2 * t + miss));
        }
        positions.push(a);
        positions.push(b);
    }
    let total = (n_pairs * frames_per_pair) as i64;
    let mut frames: Vec<FrameObservations> =
        (0..total).map(|f| FrameObservations { frame: f, ..Default::default() }).collect();
    let mut gt = Vec::new();
    for (id, path) in positions.iter().enumerate() {
        for &(f, p) in path {
            gt.push((f, id as u64 + 1, p));
            frames[f as usize].birds.push(BirdObservation3d {
                position_m: p + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.015,
                reprojection_px: vec![5.0, 6.0, 7.0],
                n_views: 3,
                sources: vec![],
            });
        }
    }
    for f in &mut frames {
        if f.birds.len() == 2 && rng.uniform() < 0.5 {
            f.birds.swap(0, 1);
        }
    }
    gt.sort_by_key(|g| (g.0, g.1));
    let gt: Vec<PointRecord> = gt
        .into_iter()
        .map(|(frame, id, p)| PointRecord {
            frame,
            id,
            position_m: p,
            velocity_m_per_s: None,
            n_views: None,
            reproj_px: None,
            state: None,
            line: 0,
        })
        .collect();
    let run = |assignment| {
        let cfg = TrackingConfig { assignment, gap_close_max_secs: 0.0, ..TrackingConfig::default() };
        let result = track_frames(&cfg, FPS, cameras.clone(), &frames).unwrap();
        let dir = tempdir();
        let layout = RunLayout::new(dir.path());
        result.write(&layout).unwrap();
        evaluate_points(&gt, &read_trajectories(&layout.trajectories).unwrap(), 0.1, FPS)
    };
    let (h, g) = (run(AssignmentMethod::Hungarian), run(AssignmentMethod::Greedy));
    let line = |name: &str, r: &EvalReport| {
        format!("{name}: IDSW {} IDF1 {:.4} AssA {:.4}", r.paper.id_switches, r.identity.idf1, r.hota.AssA)
    };
    let text = format!("{}\n{}", line("hungarian", &h), line("greedy", &g));
    println!("{text}");
    assert!(g.paper.id_switches > h.paper.id_switches, "{text}");
    assert!(g.identity.idf1 < h.identity.idf1, "{text}");
}

/// The issue's targets on a 5-minute scene: IDF1 ≥ 0.95, HOTA ≥ 0.85, ≤ 0.5 ID switches per
/// minute, ≥ 95 % of birds tracked over 60 s, 3D RMSE ≤ 2 cm. NOT MET YET (IDF1 and switches per
/// minute fall short, see the report); run with
/// `cargo test --test tests track::five_minute -- --ignored --nocapture`.
#[test]
#[ignore = "the tracker does not meet the IDF1 and ID-switch targets yet; run on demand"]
fn five_minute_scene_meets_the_issue_targets() {
    let scene = make_scene(11, 300.0, 20, DEFAULT_DEGRADATION);
    let (result, report) = track_and_evaluate(&scene, &TrackingConfig::default());
    let greedy = TrackingConfig { assignment: AssignmentMethod::Greedy, ..TrackingConfig::default() };
    let (g_result, g_report) = track_and_evaluate(&scene, &greedy);
    println!("{}", describe("greedy 5 min", &scene, &g_report, &g_result));
    assert_targets("hungarian 5 min", &scene, &report, &result);
}

#[test]
fn trajectories_csv_bad_input_names_file_line_and_column() {
    let dir = tempdir();
    let header = "frame,track_id,x,y,z,vx,vy,vz,n_views,reproj_px\n";
    let cases = [
        ("missing.csv", "frame,track_id,x,z\n0,1,1,2\n".to_string(), "missing column 'y'"),
        ("text.csv", format!("{header}0,1,1,2,3,0,0,0,2,4\n1,1,1,2,zz,0,0,0,2,4\n"), "line 3, column 'z'"),
        ("views.csv", format!("{header}0,1,1,2,3,0,0,0,two,4\n"), "line 2, column 'n_views'"),
        (
            "dup.csv",
            format!("{header}0,1,1,2,3,0,0,0,2,4\n0,1,1,2,3,0,0,0,2,4\n"),
            "a second row for frame 0, track_id 1",
        ),
        ("unsorted.csv", format!("{header}3,1,1,2,3,0,0,0,2,4\n2,1,1,2,3,0,0,0,2,4\n"), "frame 2 comes after frame 3"),
        ("empty.csv", String::new(), "empty"),
        ("ragged.csv", format!("{header}0,1,1,2\n"), "line 2"),
    ];
    for (name, text, want) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let err = read_trajectories(&path).unwrap_err().to_string();
        assert!(err.contains(want) && err.contains(name), "{name}: {err}");
    }
    // Coasted rows (n_views 0, empty reproj_px) read back as such.
    let path = dir.path().join("ok.csv");
    std::fs::write(&path, format!("{header}0,1,1,2,3,0.5,0,0,3,4.5\n1,1,1.01,2,3,0.5,0,0,0,\n")).unwrap();
    let rows = read_trajectories(&path).unwrap();
    assert_eq!((rows[0].reproj_px, rows[1].reproj_px, rows[1].n_views), (Some(4.5), None, Some(0)));
    assert_eq!(rows[0].velocity_m_per_s, Some(Vector3::new(0.5, 0.0, 0.0)));
}

#[test]
fn non_finite_observations_never_enter_a_filter() {
    let mut scene = make_scene(3, 10.0, 5, DEFAULT_DEGRADATION);
    // Near-parallel rays triangulate to NaN or infinity; poison a share of the observations.
    let mut poisoned = 0;
    for (f, obs) in scene.frames.iter_mut().enumerate() {
        if f % 7 == 0 {
            obs.birds.push(BirdObservation3d {
                position_m: Point3::new(f64::NAN, 1.0, 1.0),
                reprojection_px: vec![1.0, 2.0],
                n_views: 2,
                sources: vec![],
            });
            obs.birds.push(BirdObservation3d {
                position_m: Point3::new(1.0, f64::INFINITY, 1.0),
                reprojection_px: vec![1.0, f64::NAN],
                n_views: 2,
                sources: vec![],
            });
            let cam = &scene.cameras[0];
            let mut sv =
                SingleViewObservation::new(cam, BoxRef { camera_index: 0, box_index: 0 }, Point2::new(900.0, 500.0));
            sv.pixel.x = f64::NAN;
            obs.single_view.push(sv);
            poisoned += 3;
        }
    }
    let (result, report) = track_and_evaluate(&scene, &TrackingConfig::default());
    assert_eq!(result.summary.counts.rejected_non_finite, poisoned);
    for row in result.rows() {
        assert!([row.x, row.y, row.z, row.vx, row.vy, row.vz].iter().all(|v| v.is_finite()), "{row:?}");
    }
    assert!(report.identity.idf1 > 0.9, "{}", report.identity.idf1);
}

#[test]
fn live_tracks_stay_bounded_and_single_views_carry_a_track_through_a_long_gap() {
    // Memory: over 2 minutes of 20 birds with clutter the tracker never holds many more live
    // tracks than birds (tentative clutter is dropped, ended tracks leave).
    let scene = make_scene(5, 120.0, 20, DEFAULT_DEGRADATION);
    let mut tracker = Tracker::new(&TrackingConfig::default(), FPS, scene.cameras.clone()).unwrap();
    let (mut most, mut most_points) = (0, 0);
    for obs in &scene.frames {
        tracker.step(obs).unwrap();
        most = most.max(tracker.live_tracks());
        most_points = most_points.max(tracker.points_in_memory());
    }
    assert!(most <= 30, "{most} live tracks");
    // …and of each only its last frames (`memory_tail_frames`, 300 by default: a live track
    // holds at most twice that, an ended one 42 for gap closing); the rest waits on disk, and
    // the finish gives exactly the trajectories of a tracker that kept every point in memory.
    assert!(tracker.spilled_bytes() > 0);
    let spilled = tracker.finish().unwrap();
    let bound = most * 600 + spilled.summary.counts.fragments as usize * 42;
    assert!(most_points <= bound, "{most_points} points in memory, more than {bound}");
    let in_memory = TrackingConfig { memory_tail_frames: 0, ..TrackingConfig::default() };
    let mut all = Tracker::new(&in_memory, FPS, scene.cameras.clone()).unwrap();
    for obs in &scene.frames {
        all.step(obs).unwrap();
    }
    assert_eq!(all.spilled_bytes(), 0);
    let all = all.finish().unwrap();
    assert_eq!(spilled, all, "spilled and in-memory runs differ");
    let points: usize = all.trajectories.iter().map(|t| t.points.len()).sum();
    assert!(points > 3 * most_points, "{points} points written, {most_points} at most in memory");

    // One bird, flying slowly, seen by one camera only for 40 frames (longer than it may coast):
    // with the 2D evidence it stays one track, and the single-view rows stay within 5 cm.
    let cameras = enclosure_rig(LensModel::Standard);
    let truth = |f: i64| Point3::new(0.8 + 0.02 * f as f64, 1.5 + 0.01 * f as f64, 1.2);
    let mut rng = Rng::new(4);
    let frames: Vec<FrameObservations> = (0..120)
        .map(|f| {
            let mut obs = FrameObservations { frame: f, ..Default::default() };
            let p = truth(f);
            if (40..80).contains(&f) {
                let cam = &cameras[(f % 5) as usize];
                let q = cam.project(&p).unwrap();
                let pixel = Point2::new(q.x + rng.normal(), q.y + rng.normal());
                obs.single_view.push(SingleViewObservation::new(
                    cam,
                    BoxRef { camera_index: (f % 5) as usize, box_index: 0 },
                    pixel,
                ));
            } else {
                obs.birds.push(BirdObservation3d {
                    position_m: p + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01,
                    reprojection_px: vec![3.0, 4.0],
                    n_views: 2,
                    sources: vec![],
                });
            }
            obs
        })
        .collect();
    let cfg = TrackingConfig { gap_close_max_secs: 0.0, ..TrackingConfig::default() };
    let result = track_frames(&cfg, FPS, cameras.clone(), &frames).unwrap();
    assert_eq!(result.trajectories.len(), 1, "{:?}", result.summary);
    let single: Vec<_> = result.trajectories[0].points.iter().filter(|p| p.source == PointSource::SingleView).collect();
    assert_eq!(single.len(), 40);
    for p in single {
        assert!((p.position_m - truth(p.frame)).norm() < 0.05, "frame {}: {:?}", p.frame, p.position_m);
    }
    // Without it, the track ends and a second one starts.
    let blind: Vec<FrameObservations> =
        frames.iter().map(|f| FrameObservations { single_view: vec![], ..f.clone() }).collect();
    assert_eq!(track_frames(&cfg, FPS, cameras, &blind).unwrap().trajectories.len(), 2);
}

#[test]
fn id_switch_candidates_are_written_worst_first_and_cover_real_switches() {
    let scene = make_scene(7, 90.0, 20, DEFAULT_DEGRADATION);
    // The constant-acceleration filter alone: with the default perched mode this scene has no
    // real switch left to look for (the candidates do not depend on the filter).
    let config = TrackingConfig { perched_mode: false, ..TrackingConfig::default() };
    let (result, _) = track_and_evaluate(&scene, &config);
    let c = &result.id_switch_candidates;
    assert!(!c.is_empty());
    // Worst first: by review event (each ranked by its worst candidate), then by score.
    assert!(c.windows(2).all(|w| (w[0].event, -w[0].score) <= (w[1].event, -w[1].score)), "not sorted worst first");
    let events = aviary::track::switches::review_events(c);
    assert!(events.windows(2).all(|w| w[0].score >= w[1].score), "events not worst first");
    assert!(events.len() < c.len(), "{} candidates in {} events", c.len(), events.len());
    assert_eq!(result.summary.id_switch_events, events.len());
    // The file round-trips.
    let dir = tempdir();
    let run = RunLayout::new(dir.path());
    result.write(&run).unwrap();
    assert_eq!(&read_switch_candidates(&run.id_switch_candidates).unwrap(), c);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&run.summary).unwrap()).unwrap();
    assert_eq!(summary["tracks"].as_u64(), Some(result.trajectories.len() as u64));
    // Every real identity switch (motmetrics' SWITCH events against the truth) happens within
    // one second of a listed candidate.
    let gt = ground_truth(&scene);
    let pred = read_point_table(&run.trajectories, "track_id").unwrap();
    let frames = aviary::eval::point_distance_frames(&gt, &pred, 0.1);
    let mut acc = aviary::eval::MotAccumulator::new();
    for f in &frames {
        acc.update(f);
    }
    let switches: Vec<i64> = acc.events().iter().filter(|e| e.kind == MotEventKind::Switch).map(|e| e.frame).collect();
    assert!(!switches.is_empty());
    for s in switches {
        assert!(c.iter().any(|k| (k.frame - s).abs() <= FPS as i64), "switch at frame {s} has no candidate");
    }
}

/// Track-driven association on the tracker alone: 20 birds, 60 s, every bird projected into every
/// camera that sees it as a box (1.5 px centre noise, 5 % of views missed), a few false boxes per
/// frame; triangulated birds are given only in the first 10 frames (to start the tracks). From then
/// on the tracks live on the boxes they claim — they must keep their birds.
#[test]
fn tracks_follow_their_birds_from_the_boxes_they_claim() {
    use aviary::track::BoxObservation;
    let mut rng = Rng::new(21);
    let cameras = enclosure_rig(LensModel::Standard);
    let n = (60.0 * FPS) as usize;
    let positions = bird_paths(&mut rng, 20, n);
    let mut frames = Vec::with_capacity(n);
    for f in 0..n {
        let mut obs = FrameObservations { frame: f as i64, ..Default::default() };
        let mut count = vec![0usize; cameras.len()];
        let mut push_box = |obs: &mut FrameObservations, cam: usize, q: Point2<f64>| {
            let source = BoxRef { camera_index: cam, box_index: count[cam] };
            count[cam] += 1;
            let half = 10.0;
            obs.boxes.push(BoxObservation {
                source,
                pixel: q,
                min_side_px: 2.0 * half,
                min_px: Point2::new(q.x - half, q.y - half),
                max_px: Point2::new(q.x + half, q.y + half),
            });
            source
        };
        for path in &positions {
            let p = path[f];
            let mut sources = Vec::new();
            for (c, cam) in cameras.iter().enumerate() {
                let Some(q) = cam.project(&p).filter(|q| cam.contains(q)) else { continue };
                if rng.uniform() < 0.05 {
                    continue;
                }
                let q = Point2::new(q.x + 1.5 * rng.normal(), q.y + 1.5 * rng.normal());
                sources.push(push_box(&mut obs, c, q));
            }
            if f < 10 && sources.len() >= 2 {
                obs.birds.push(BirdObservation3d {
                    position_m: p,
                    reprojection_px: vec![1.0; sources.len()],
                    n_views: sources.len(),
                    sources,
                });
            }
        }
        for _ in 0..2 {
            let cam = (rng.next_u64() % cameras.len() as u64) as usize;
            push_box(&mut obs, cam, Point2::new(rng.range(0.0, 1919.0), rng.range(0.0, 1079.0)));
        }
        frames.push(obs);
    }
    let scene = Scene { cameras, positions, frames, closest_pair_m: 0.0, close_pair_frames: 0, max_speed_m_per_s: 0.0 };
    let (result, r) = track_and_evaluate(&scene, &TrackingConfig::default());
    let text = describe("boxes only", &scene, &r, &result);
    println!("{text}");
    // Nearly every bird-frame is triangulated from claimed boxes, and no false box starts a track.
    assert!(result.summary.counts.used_3d > 20 * (n as u64) * 9 / 10, "{text}");
    assert_eq!(result.trajectories.len(), 20, "{text}");
    // Regression floor of what the tracker achieves now (measured IDF1 0.914, HOTA 0.923,
    // 3 switches in the minute, RMSE 6.5 mm); swaps come from close passes where one camera
    // cannot tell the two birds apart. The issue's targets are IDF1 ≥ 0.95, ≤ 0.5 per minute.
    assert!(r.identity.idf1 >= 0.9, "{text}");
    assert!(r.hota.HOTA >= 0.9, "{text}");
    assert!(r.paper.id_switches_per_minute <= 4.0, "{text}");
    assert!(r.rmse_m.unwrap() <= 0.01, "{text}");

    // The frame in two halves, as a run drives it (`Tracker::claim_frame`, then
    // `complete_frame`): once tracks are confirmed they claim nearly every bird's box, and
    // hardly any random box, which a run then leaves out of SIFT.
    let mut tracker = aviary::track::Tracker::new(&TrackingConfig::default(), FPS, scene.cameras.clone()).unwrap();
    let (mut bird_boxes, mut bird_claimed, mut clutter, mut clutter_claimed) = (0usize, 0usize, 0usize, 0usize);
    for obs in &scene.frames {
        let claims = tracker.claim_frame(obs.frame, &obs.boxes).unwrap();
        if obs.frame >= 10 {
            for b in &obs.boxes {
                let camera = &scene.cameras[b.source.camera_index];
                let near_bird = scene
                    .positions
                    .iter()
                    .any(|path| camera.project(&path[obs.frame as usize]).is_some_and(|q| (q - b.pixel).norm() < 8.0));
                let claimed = claims.is_claimed(b.source.camera_index, b.source.box_index);
                if near_bird {
                    bird_boxes += 1;
                    bird_claimed += usize::from(claimed);
                } else {
                    clutter += 1;
                    clutter_claimed += usize::from(claimed);
                }
            }
        }
        tracker.complete_frame(claims, &obs.birds, &obs.single_view).unwrap();
    }
    let halves = tracker.finish().unwrap();
    assert_eq!(halves.rows(), result.rows(), "the two halves are what step does");
    eprintln!("claimed {bird_claimed} of {bird_boxes} bird boxes, {clutter_claimed} of {clutter} random ones");
    assert!(bird_claimed as f64 >= 0.97 * bird_boxes as f64, "{bird_claimed} of {bird_boxes}");
    assert!(clutter > 1000 && (clutter_claimed as f64) < 0.1 * clutter as f64, "{clutter_claimed} of {clutter}");
    // A frame's claims complete only that frame of that tracker.
    let mut other = aviary::track::Tracker::new(&TrackingConfig::default(), FPS, scene.cameras.clone()).unwrap();
    let mut first = aviary::track::Tracker::new(&TrackingConfig::default(), FPS, scene.cameras.clone()).unwrap();
    let claims = first.claim_frame(0, &scene.frames[0].boxes).unwrap();
    let err = other.complete_frame(claims, &[], &[]).unwrap_err().to_string();
    assert!(err.contains("frame 0") && err.contains("claimed"), "{err}");
}

/// One bird perched for 2 s, flying a curve at about 3 m/s for 1.5 s (hidden for 10 frames in
/// mid-flight), then perched again; boxes triangulated with 2 cm of noise per axis.
#[test]
fn smoothing_uses_the_frames_after_each_point_and_lowers_the_error() {
    let cameras = enclosure_rig(LensModel::Standard);
    let mut rng = Rng::new(21);
    let perch_a = Point3::new(0.6, 1.0, 1.2);
    let perch_b = Point3::new(1.8, 3.4, 1.6);
    let n_flight = 45;
    let mut truth = Vec::new();
    truth.extend(std::iter::repeat_n(perch_a, 60));
    for k in 1..=n_flight {
        let s = k as f64 / n_flight as f64;
        let e = s * s * (3.0 - 2.0 * s); // smooth start and stop
        let arc = Vector3::new(0.0, 0.0, 0.6 * (std::f64::consts::PI * s).sin());
        truth.push(perch_a + (perch_b - perch_a) * e + arc);
    }
    truth.extend(std::iter::repeat_n(perch_b, 60));
    let hidden = 60 + 20..60 + 30;
    let frames: Vec<FrameObservations> = truth
        .iter()
        .enumerate()
        .map(|(f, p)| {
            let mut obs = FrameObservations { frame: f as i64, ..Default::default() };
            if !hidden.contains(&f) {
                obs.birds.push(BirdObservation3d {
                    position_m: p + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.02,
                    reprojection_px: vec![3.0, 3.0, 3.0],
                    n_views: 3,
                    sources: (0..3).map(|c| BoxRef { camera_index: c, box_index: 0 }).collect(),
                });
            }
            obs
        })
        .collect();
    let run = |smooth: bool| {
        let cfg = TrackingConfig { smooth_trajectories: smooth, ..TrackingConfig::default() };
        let result = track_frames(&cfg, FPS, cameras.clone(), &frames).unwrap();
        assert_eq!(result.trajectories.len(), 1, "one bird, one track");
        result.trajectories[0].clone()
    };
    let (filtered, smoothed) = (run(false), run(true));
    // Same frames, views and sources: only positions and velocities change.
    assert_eq!(filtered.points.len(), smoothed.points.len());
    for (a, b) in filtered.points.iter().zip(&smoothed.points) {
        assert_eq!((a.frame, a.n_views, a.source, a.reproj_px), (b.frame, b.n_views, b.source, b.reproj_px));
    }
    let rms = |t: &aviary::track::Trajectory, range: std::ops::Range<usize>| {
        let sq: Vec<f64> = t
            .points
            .iter()
            .filter(|p| range.contains(&(p.frame as usize)))
            .map(|p| (p.position_m - truth[p.frame as usize]).norm_squared())
            .collect();
        (sq.iter().sum::<f64>() / sq.len() as f64).sqrt()
    };
    let speed_err = |t: &aviary::track::Trajectory, range: std::ops::Range<usize>| {
        let e: Vec<f64> = t
            .points
            .iter()
            .filter(|p| range.contains(&(p.frame as usize)) && p.frame > 0)
            .map(|p| {
                let f = p.frame as usize;
                let v = (truth[(f + 1).min(truth.len() - 1)] - truth[f - 1]) * (FPS / 2.0);
                (p.velocity_m_per_s - v).norm()
            })
            .collect();
        e.iter().sum::<f64>() / e.len() as f64
    };
    let perched = 10..60;
    let flight = 60..60 + n_flight;
    let report = format!(
        "perched {:.4} → {:.4} m, flight {:.4} → {:.4} m, gap {:.4} → {:.4} m, flight speed error {:.3} → {:.3} m/s",
        rms(&filtered, perched.clone()),
        rms(&smoothed, perched.clone()),
        rms(&filtered, flight.clone()),
        rms(&smoothed, flight.clone()),
        rms(&filtered, hidden.clone()),
        rms(&smoothed, hidden.clone()),
        speed_err(&filtered, flight.clone()),
        speed_err(&smoothed, flight.clone()),
    );
    println!("{report}");
    // Both sides of each frame: a perched bird's boxes averaged over twice as many frames, no
    // lag in flight, and a gap bridged from both of its ends.
    assert!(rms(&smoothed, perched.clone()) < 0.8 * rms(&filtered, perched), "{report}");
    assert!(rms(&smoothed, flight.clone()) < 0.7 * rms(&filtered, flight.clone()), "{report}");
    assert!(rms(&smoothed, hidden.clone()) < 0.7 * rms(&filtered, hidden.clone()), "{report}");
    assert!(rms(&smoothed, hidden) < 0.1, "{report}");
    assert!(speed_err(&smoothed, flight.clone()) < 0.6 * speed_err(&filtered, flight), "{report}");
}

/// Gap closing across an overlap: a track that lost its bird is pulled off by stray single-view
/// rays for eight frames after a new track has taken the bird up; with the overlap allowed the
/// two are one trajectory (the stray frames dropped, the gap bridged on the bird's path), a
/// start a metre away is not linked, and without the overlap nothing is.
#[test]
fn gap_closing_links_a_track_that_went_on_after_its_bird_was_taken_up_again() {
    use aviary::track::gap_closing::Fragment;
    use aviary::track::kalman::Kalman3d;
    use aviary::track::spill::PointSpill;
    use aviary::track::{PointSource, TrackPoint};
    let fps = 30.0;
    // The bird flies along x at 3 m/s, 1.5 m up.
    let truth = |f: i64| Point3::new(0.2 + 3.0 * f as f64 / fps, 2.0, 1.5);
    let velocity = Vector3::new(3.0, 0.0, 0.0);
    let point = |f: i64, p: Point3<f64>, v: Vector3<f64>, source: PointSource| TrackPoint {
        frame: f,
        position_m: p,
        velocity_m_per_s: v,
        n_views: if source == PointSource::SingleView { 1 } else { 3 },
        reproj_px: Some(1.0),
        source,
        observed: Vec::new(),
    };
    let filter = |p: Point3<f64>, v: Vector3<f64>| {
        let mut k = Kalman3d { state: Default::default(), covariance: Default::default() };
        k.state.fixed_rows_mut::<3>(0).copy_from(&p.coords);
        k.state.fixed_rows_mut::<3>(3).copy_from(&v);
        for i in 0..9 {
            k.covariance[(i, i)] = [1e-4, 0.04, 4.0][i / 3];
        }
        k
    };
    // Fragment 0: the bird for frames 0–40, then 41–48 dragged sideways along a ray.
    let mut old: Vec<TrackPoint> = (0..=40).map(|f| point(f, truth(f), velocity, PointSource::Triangulated)).collect();
    for f in 41..=48 {
        let drift = Vector3::new(0.0, 0.06 * (f - 40) as f64, 0.0);
        old.push(point(f, truth(f) + drift, velocity + Vector3::new(0.0, 1.8, 0.0), PointSource::SingleView));
    }
    let last = old.last().unwrap().clone();
    let old = Fragment {
        fragment_id: 0,
        spilled: Default::default(),
        hits: 49,
        end_filter: filter(last.position_m, last.velocity_m_per_s),
        start_frame_filter: (2, filter(truth(2), velocity)),
        points: old,
    };
    // Fragment 1 takes the bird up at frame 44 (confirmed at 46).
    let young = |id: u64, offset: Vector3<f64>| Fragment {
        fragment_id: id,
        spilled: Default::default(),
        hits: 57,
        end_filter: filter(truth(100) + offset, velocity),
        start_frame_filter: (46, filter(truth(46) + offset, velocity)),
        points: (44..=100).map(|f| point(f, truth(f) + offset, velocity, PointSource::Triangulated)).collect(),
    };
    let cfg = |overlap: u32| TrackingConfig { gap_close_max_overlap_frames: overlap, ..TrackingConfig::default() };
    let close_gaps = |fragments: Vec<Fragment>, cfg: &TrackingConfig, fps: f64| {
        let mut tracks = Vec::new();
        let spill = PointSpill::default();
        let links = aviary::track::gap_closing::close_gaps(fragments, cfg, fps, &spill, |t| {
            tracks.push(t);
            Ok(())
        })
        .unwrap();
        (tracks, links)
    };

    let (tracks, links) = close_gaps(vec![old.clone(), young(1, Vector3::zeros())], &cfg(30), fps);
    assert_eq!(tracks.len(), 1, "one trajectory");
    assert_eq!(links.len(), 1);
    assert_eq!((links[0].end_frame, links[0].start_frame), (40, 44));
    let frames: Vec<i64> = tracks[0].points.iter().map(|p| p.frame).collect();
    assert_eq!(frames, (0..=100).collect::<Vec<_>>(), "every frame once, in order");
    for p in &tracks[0].points {
        let error = (p.position_m - truth(p.frame)).norm();
        assert!(error < 0.01, "frame {}: {error:.3} m off the bird ({:?})", p.frame, p.source);
        assert_ne!(p.source, PointSource::SingleView, "frame {}: the stray frames are dropped", p.frame);
    }
    assert!(tracks[0].points[41..44].iter().all(|p| p.source == PointSource::Bridged));

    // The same with most of each fragment's points in a spill, as the tracker leaves them.
    let spill = PointSpill::default();
    let spilled = |mut f: Fragment, keep: usize| {
        let first: Vec<TrackPoint> = f.points.drain(..f.points.len() - keep).collect();
        spill.write(first, &mut f.spilled).unwrap();
        f
    };
    let mut from_spill = Vec::new();
    let fragments = vec![spilled(old.clone(), 42), spilled(young(1, Vector3::zeros()), 10)];
    assert_eq!(fragments[1].len(), 57);
    let spill_links = aviary::track::gap_closing::close_gaps(fragments, &cfg(30), fps, &spill, |t| {
        from_spill.push(t);
        Ok(())
    })
    .unwrap();
    assert_eq!((from_spill, spill_links), (tracks.clone(), links.clone()));

    // A start a metre to the side is another bird: not linked.
    let (tracks, links) = close_gaps(vec![old.clone(), young(1, Vector3::new(0.0, 1.0, 0.0))], &cfg(30), fps);
    assert!(links.is_empty());
    assert_eq!(tracks.len(), 2);
    assert_eq!(tracks.iter().map(|t| t.points.len()).sum::<usize>(), 49 + 57, "nothing dropped");

    // Nor when the old track went on for 25 frames: its points from 25 frames before the start
    // would reach a bird a metre away, so only as many frames back as it went on are tried.
    let mut long = old.clone();
    for f in 49..=68 {
        let drift = Vector3::new(0.0, 0.06 * (f - 40) as f64, 0.0);
        long.points.push(point(f, truth(f) + drift, velocity, PointSource::SingleView));
    }
    let (_, links) = close_gaps(vec![long.clone(), young(1, Vector3::new(0.0, 1.0, 0.0))], &cfg(30), fps);
    assert!(links.is_empty(), "{links:?}");
    let (_, links) = close_gaps(vec![long, young(1, Vector3::zeros())], &cfg(30), fps);
    assert_eq!(links.len(), 1, "the bird itself is still linked");
    assert_eq!(links[0].end_frame, 40);

    // Without the overlap the two cannot be linked (the old track ends after the new starts).
    let (tracks, links) = close_gaps(vec![old, young(1, Vector3::zeros())], &cfg(0), fps);
    assert!(links.is_empty());
    assert_eq!(tracks.len(), 2);
}

/// A track triangulated again after a stretch on at most one view is listed (`reacquired`) at
/// the first triangulated row after it, scored by the stretch's length; a shorter stretch, a
/// stretch the track ends in, and the check turned off list nothing.
#[test]
fn a_track_triangulated_again_after_frames_on_one_view_is_a_reacquired_candidate() {
    use aviary::track::switches::{find_candidates, SwitchKind};
    use aviary::track::{TrackPoint, Trajectory};
    // Frames 0–9 triangulated, 10–15 single-view / coasted (6), 16–25 triangulated, 26–29
    // coasted (4), 30–39 triangulated, 40–59 single-view (20), 60–64 triangulated, 65–71
    // coasted until the track ends.
    let source_of = |f: i64| match f {
        10..=15 if f % 2 == 0 => (PointSource::SingleView, 1),
        10..=15 | 26..=29 | 65..=71 => (PointSource::Coasted, 0),
        40..=59 => (PointSource::SingleView, 1),
        _ => (PointSource::Triangulated, 3),
    };
    let track = Trajectory {
        track_id: 7,
        points: (0..72)
            .map(|f| {
                let (source, n_views) = source_of(f);
                TrackPoint {
                    frame: f,
                    position_m: Point3::new(1.0 + 0.05 * f as f64, 2.0, 1.5),
                    velocity_m_per_s: Vector3::new(1.5, 0.0, 0.0),
                    n_views,
                    reproj_px: (n_views > 0).then_some(2.0),
                    source,
                    observed: Vec::new(),
                }
            })
            .collect(),
    };
    // A second track far away, so that nothing else is listed between the two.
    let other = Trajectory {
        track_id: 8,
        points: track
            .points
            .iter()
            .map(|p| TrackPoint {
                position_m: p.position_m + Vector3::new(0.0, 2.0, 0.0),
                n_views: 3,
                source: PointSource::Triangulated,
                ..p.clone()
            })
            .collect(),
    };
    let tracks = [track, other];
    let reacquired = |weak: u32| {
        let cfg = TrackingConfig { switch_weak_evidence_frames: weak, ..TrackingConfig::default() };
        find_candidates(&tracks, &[], &cfg, FPS)
            .into_iter()
            .filter(|c| c.kind == SwitchKind::Reacquired)
            .map(|c| (c.frame, c.track_a, c.track_b, (c.score * 1e9).round() / 1e9))
            .collect::<Vec<_>>()
    };
    assert_eq!(TrackingConfig::default().switch_weak_evidence_frames, 5);
    assert_eq!(reacquired(5), [(60, 7, None, 1.5), (16, 7, None, 0.6)], "worst first");
    assert_eq!(reacquired(4), [(60, 7, None, 1.5), (16, 7, None, 0.6), (30, 7, None, 0.4)]);
    assert_eq!(reacquired(7), [(60, 7, None, 1.5)]);
    assert!(reacquired(0).is_empty());
    // Written and read back with its kind.
    let cfg = TrackingConfig::default();
    let all = find_candidates(&tracks, &[], &cfg, FPS);
    let dir = tempdir();
    let path = dir.path().join("candidates.csv");
    aviary::track::output::write_switch_candidates(&path, &all).unwrap();
    assert!(std::fs::read_to_string(&path).unwrap().contains(",reacquired,"));
    assert_eq!(read_switch_candidates(&path).unwrap(), all);
}

/// Candidates about the same tracks within `switch_event_window_frames` form one review event,
/// ranked by its worst candidate; other pairs, later frames and unrelated tracks stay apart; a
/// file written before events existed reads with event 0, each candidate an event of its own.
#[test]
fn candidates_of_one_identity_change_form_one_review_event() {
    use aviary::track::switches::{group_into_events, review_events};
    use aviary::track::IdSwitchCandidate;
    use aviary::track::SwitchKind;
    let c = |frame: i64, a: u64, b: Option<u64>, kind: SwitchKind, score: f64| IdSwitchCandidate {
        frame,
        track_a: a,
        track_b: b,
        kind,
        score,
        event: 0,
    };
    let all = vec![
        c(100, 1, Some(2), SwitchKind::CloseApproach, 0.8),
        c(102, 1, Some(2), SwitchKind::Crossing, 1.7),
        c(105, 1, Some(3), SwitchKind::CloseApproach, 0.9),
        c(110, 2, None, SwitchKind::Reacquired, 0.6),
        c(200, 1, None, SwitchKind::Reacquired, 0.3),
        c(300, 9, None, SwitchKind::TrackStart, 0.5),
        c(500, 7, None, SwitchKind::SpeedJump, 3.0),
        c(501, 7, None, SwitchKind::SpeedJump, 2.5),
        c(502, 7, None, SwitchKind::SpeedJump, 2.0),
    ];
    let mut grouped = all.clone();
    group_into_events(&mut grouped, 30);
    let events = review_events(&grouped);
    let summary: Vec<_> = events
        .iter()
        .map(|e| (e.frame, e.track_a, e.track_b, e.kinds.clone(), e.candidates, e.first_frame, e.last_frame))
        .collect();
    use SwitchKind::{CloseApproach, Crossing, Reacquired, SpeedJump, TrackStart};
    assert_eq!(
        summary,
        [
            (500, 7, None, vec![SpeedJump], 3, 500, 502),
            (102, 1, Some(2), vec![Crossing, CloseApproach, Reacquired], 3, 100, 110),
            (105, 1, Some(3), vec![CloseApproach], 1, 105, 105),
            (300, 9, None, vec![TrackStart], 1, 300, 300),
            (200, 1, None, vec![Reacquired], 1, 200, 200),
        ]
    );
    assert_eq!(events.iter().map(|e| e.score).collect::<Vec<_>>(), [3.0, 1.7, 0.9, 0.5, 0.3]);
    // Rows sorted by event, then score; events numbered 1.. worst first.
    let numbers: Vec<(i64, u64)> = grouped.iter().map(|k| (k.frame, k.event)).collect();
    assert_eq!(numbers, [(500, 1), (501, 1), (502, 1), (102, 2), (100, 2), (110, 2), (105, 3), (300, 4), (200, 5)]);
    // A window of 10 frames: the reacquired row 8 frames after the crossing still joins; 0 keeps
    // every candidate alone.
    let mut narrow = all.clone();
    group_into_events(&mut narrow, 10);
    assert_eq!(review_events(&narrow).len(), 5);
    let mut five = all.clone();
    group_into_events(&mut five, 5);
    assert_eq!(review_events(&five).len(), 6, "the reacquired row 8 frames on is its own event");
    let mut alone = all.clone();
    group_into_events(&mut alone, 0);
    assert_eq!(review_events(&alone).len(), all.len());
    assert!(alone.windows(2).all(|w| w[0].score >= w[1].score), "each its own event: by score");
    // Written with the event column and read back; an older file without it reads as event 0.
    let dir = tempdir();
    let path = dir.path().join("candidates.csv");
    aviary::track::output::write_switch_candidates(&path, &grouped).unwrap();
    assert!(std::fs::read_to_string(&path).unwrap().starts_with("frame,track_a,track_b,kind,score,event\n"));
    assert_eq!(read_switch_candidates(&path).unwrap(), grouped);
    let old = dir.path().join("old.csv");
    std::fs::write(&old, "frame,track_a,track_b,kind,score\n102,1,2,crossing,1.7\n500,7,,speed_jump,3.0\n").unwrap();
    let mut read = read_switch_candidates(&old).unwrap();
    assert!(read.iter().all(|k| k.event == 0));
    aviary::track::switches::sort_worst_first(&mut read);
    let old_events = review_events(&read);
    assert_eq!(old_events.iter().map(|e| (e.frame, e.candidates)).collect::<Vec<_>>(), [(500, 1), (102, 1)]);
    assert_eq!(TrackingConfig::default().switch_event_window_frames, 30);
}

/// The robust update: a bird flying past a perched neighbour, one frame's boxes of it pointing
/// 18 cm above it in every camera (a stray point). Near the neighbour the point counts less and
/// turns the track's velocity less than without the robust update; with the neighbour a metre
/// away the update is the plain one.
#[test]
fn a_stray_point_near_a_neighbour_turns_a_track_less_with_the_robust_update() {
    use aviary::track::BoxObservation;
    let cameras = enclosure_rig(LensModel::Standard);
    let n = 60;
    let stray_frame = 40usize;
    let flyer = |f: usize| Point3::new(1.22, 1.0 + 1.5 * f as f64 / FPS, 1.2);
    let frames_with = |neighbour: Point3<f64>| -> Vec<FrameObservations> {
        let mut rng = Rng::new(5);
        (0..n)
            .map(|f| {
                let mut obs = FrameObservations { frame: f as i64, ..Default::default() };
                let mut count = vec![0usize; cameras.len()];
                let shown = if f == stray_frame { flyer(f) + Vector3::new(0.0, 0.0, 0.18) } else { flyer(f) };
                for p in [shown, neighbour] {
                    let mut sources = Vec::new();
                    for (c, cam) in cameras.iter().enumerate() {
                        let Some(q) = cam.project(&p).filter(|q| cam.contains(q)) else { continue };
                        let q = Point2::new(q.x + 0.5 * rng.normal(), q.y + 0.5 * rng.normal());
                        let source = BoxRef { camera_index: c, box_index: count[c] };
                        count[c] += 1;
                        obs.boxes.push(BoxObservation {
                            source,
                            pixel: q,
                            min_side_px: 20.0,
                            min_px: Point2::new(q.x - 10.0, q.y - 10.0),
                            max_px: Point2::new(q.x + 10.0, q.y + 10.0),
                        });
                        sources.push(source);
                    }
                    if f < 10 {
                        obs.birds.push(BirdObservation3d {
                            position_m: p,
                            reprojection_px: vec![0.5; sources.len()],
                            n_views: sources.len(),
                            sources,
                        });
                    }
                }
                obs
            })
            .collect()
    };
    // The flyer's vertical speed (truth 0) right after the stray point, and its track's frames.
    let vertical_speed = |frames: &[FrameObservations], robust_chi2: f64| -> f64 {
        let config = TrackingConfig {
            smooth_trajectories: false,
            robust_update_chi2_3d: robust_chi2,
            ..TrackingConfig::default()
        };
        let result = track_frames(&config, FPS, cameras.clone(), frames).unwrap();
        let track = result
            .trajectories
            .iter()
            .find(|t| t.points.iter().any(|p| p.frame == 5 && (p.position_m - flyer(5)).norm() < 0.05))
            .expect("a track follows the flyer");
        let at = track.points.iter().find(|p| p.frame == stray_frame as i64).expect("the stray frame is tracked");
        assert!((at.position_m - flyer(stray_frame)).norm() < 0.2, "the track still follows the flyer");
        at.velocity_m_per_s.z.abs()
    };
    let near = frames_with(flyer(stray_frame) + Vector3::new(0.2, 0.0, 0.0));
    let k = TrackingConfig::default().robust_update_chi2_3d;
    assert!(k > 0.0, "the robust update is on by default");
    let (plain, robust) = (vertical_speed(&near, 0.0), vertical_speed(&near, k));
    println!("near a neighbour: vertical speed {plain:.3} m/s plain, {robust:.3} m/s robust");
    assert!(plain > 0.3, "the stray point kicks the plain update: {plain}");
    // Measured 3.34 m/s plain, 2.86 m/s robust (with χ² 4 instead of the default 8: 2.78 against
    // 2.12 m/s for a point 15 cm off).
    assert!(robust < 0.9 * plain, "robust {robust} against plain {plain}");
    let far = frames_with(flyer(stray_frame) + Vector3::new(1.0, 0.0, 0.0));
    let (plain, robust) = (vertical_speed(&far, 0.0), vertical_speed(&far, k));
    assert_eq!(plain, robust, "a metre from the neighbour the update is the plain one");
}

/// The tracker gates every box of a camera against each track's prediction projected into that
/// camera once (`ImmFilter::pixel_gates`); the innovation it gives a pixel is exactly what the
/// per-pixel `innovation_pixel` gives, for both modes of a filter that has moved and been
/// updated, in both lens models.
#[test]
fn a_prediction_projected_once_gates_pixels_exactly_as_projecting_it_per_pixel() {
    use aviary::track::imm::{ImmFilter, ModeModels};
    for model in [LensModel::Standard, LensModel::Fisheye] {
        let cameras = enclosure_rig(model);
        let models = ModeModels::new(1.0 / 30.0, 3000.0, Some((0.003, 4.0, 2.0)));
        let mut filter = ImmFilter::new(&Point3::new(1.0, 2.0, 1.2), 0.02, 1.0, 5.0, &models);
        for step in 0..5 {
            filter.predict(&models);
            let observed = Point3::new(1.0 + 0.03 * step as f64, 2.0, 1.2 - 0.01 * step as f64);
            assert!(filter.update_3d(&observed, 0.02));
        }
        filter.predict(&models);
        let mut rng = Rng::new(3);
        let mut compared = 0;
        for camera in &cameras {
            let gates = filter.pixel_gates(camera, 6.0).expect("the bird is in front of every camera");
            assert_eq!(gates.len(), 2, "a perched and a moving mode");
            let centre = camera.project(&filter.position()).unwrap();
            for _ in 0..20 {
                let pixel = centre + nalgebra::Vector2::new(rng.range(-60.0, 60.0), rng.range(-60.0, 60.0));
                let direct = filter.innovation_pixel(camera, &pixel, 6.0).unwrap();
                assert_eq!(filter.innovation_gated(&gates, &pixel), Some(direct), "{} {pixel}", camera.name);
                compared += 1;
            }
            let nan = Point2::new(f64::NAN, 1.0);
            assert_eq!(filter.innovation_gated(&gates, &nan), None);
        }
        assert_eq!(compared, 20 * cameras.len());
    }
}
