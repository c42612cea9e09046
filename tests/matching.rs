//! Cross-view matching: each stage against known truth (synthetic geometry, a real frame warped by
//! a known homography), and bad input.

use crate::common::{enclosure_rig, repo, tempdir, Rng};
use aviary::config::{FeatureConfig, MatchingConfig, SiftInput};
use aviary::detect::Detection;
use aviary::features::FeatureExtractor;
use aviary::geometry::LensModel;
use aviary::matching::assign::max_assignment;
use aviary::matching::associate;
use aviary::matching::pair::{vote, Epipolar};
use aviary::matching::stats::pair_stats;
use aviary::matching::{BoxCorrespondence, MatchFate, PairContext, PairMatches, ViewMatch};
use nalgebra::Point3;
use opencv::core::{Mat, MatTraitConst, Size};

#[test]
fn assignment_maximises_the_total_not_first_come() {
    // Greedy would take (0,0)=5 first and be left with (1,1)=0; the optimum is 4+4.
    let scores = vec![vec![5, 4], vec![4, 0]];
    let mut a = max_assignment(&scores);
    a.sort();
    assert_eq!(a, vec![(0, 1), (1, 0)]);
    // Rectangular in both directions, zero scores are not assignments.
    assert_eq!(max_assignment(&[vec![0, 0, 3]]), vec![(0, 2)]);
    let mut t = max_assignment(&[vec![1], vec![7], vec![0]]);
    t.sort();
    assert_eq!(t, vec![(1, 0)]);
}

fn vm(box_a: usize, box_b: usize, fate: MatchFate) -> ViewMatch {
    ViewMatch {
        keypoint_a: 0,
        keypoint_b: 0,
        box_a,
        box_b,
        a_px: [0.0; 2],
        b_px: [0.0; 2],
        descriptor_distance: 100.0,
        ratio: 0.5,
        sampson_px: None,
        fate,
    }
}

#[test]
fn votes_count_only_kept_matches() {
    let matches = vec![
        vm(0, 1, MatchFate::Kept),
        vm(0, 1, MatchFate::Kept),
        vm(0, 0, MatchFate::RejectedLandmark),
        vm(0, 0, MatchFate::RejectedLandmark),
        vm(0, 0, MatchFate::RejectedLandmark),
        vm(1, 0, MatchFate::Kept),
    ];
    let any = |_: usize, _: usize| true;
    let c = vote(&matches, 2, 2, 1, &any);
    assert_eq!(
        c,
        vec![BoxCorrespondence { box_a: 0, box_b: 1, votes: 2 }, BoxCorrespondence { box_a: 1, box_b: 0, votes: 1 }]
    );
    assert_eq!(vote(&matches, 2, 2, 2, &any).len(), 1, "min_votes filters weak pairs");
    // A geometrically implausible pair gets no votes, so the assignment picks the other.
    let not_01 = |a: usize, b: usize| !(a == 0 && b == 1);
    let c = vote(&matches, 2, 2, 1, &not_01);
    assert_eq!(c, vec![BoxCorrespondence { box_a: 1, box_b: 0, votes: 1 }]);
}

fn pm(a: usize, b: usize, corr: &[(usize, usize, usize)]) -> PairMatches {
    PairMatches {
        camera_a: a,
        camera_b: b,
        matches: Vec::new(),
        correspondences: corr.iter().map(|&(x, y, v)| BoxCorrespondence { box_a: x, box_b: y, votes: v }).collect(),
    }
}

#[test]
fn association_joins_views_and_never_puts_two_boxes_of_one_camera_together() {
    // Bird 0: cam0 box0, cam1 box0, cam2 box1. A weak wrong edge cam2 box0 — cam1 box0.
    let pairs = vec![pm(0, 1, &[(0, 0, 9)]), pm(1, 2, &[(0, 1, 7), (1, 0, 5)]), pm(0, 2, &[(0, 1, 8)])];
    let obs = associate(&pairs, &[1, 2, 2]);
    assert_eq!(obs.len(), 2);
    assert_eq!(obs[0].views, vec![(0, 0), (1, 0), (2, 1)]);
    assert_eq!(obs[1].views, vec![(1, 1), (2, 0)]);
    // A conflicting chain: cam0 box0 ~ cam1 box0 ~ cam2 box0 ~ cam0 box1 — the weakest link breaks.
    let pairs = vec![pm(0, 1, &[(0, 0, 9)]), pm(1, 2, &[(0, 0, 8)]), pm(0, 2, &[(1, 0, 2)])];
    let obs = associate(&pairs, &[2, 1, 1]);
    assert_eq!(obs.len(), 1);
    assert_eq!(obs[0].views, vec![(0, 0), (1, 0), (2, 0)]);
}

#[test]
fn sampson_distance_is_zero_for_true_correspondences_and_large_for_others() {
    let rig = enclosure_rig(LensModel::Fisheye);
    let epi = Epipolar::new(&rig[0], &rig[3]).unwrap();
    let mut rng = Rng::new(11);
    let mut wrong_big = 0;
    let mut n = 0;
    for _ in 0..200 {
        let p = Point3::new(rng.range(0.3, 2.1), rng.range(0.5, 4.0), rng.range(0.2, 2.0));
        let q = Point3::new(rng.range(0.3, 2.1), rng.range(0.5, 4.0), rng.range(0.2, 2.0));
        let (Some(a), Some(b), Some(bq)) = (rig[0].project(&p), rig[3].project(&p), rig[3].project(&q)) else {
            continue;
        };
        if !(rig[0].contains(&a) && rig[3].contains(&b) && rig[3].contains(&bq)) {
            continue;
        }
        n += 1;
        assert!(epi.sampson_px([a.x, a.y], [b.x, b.y]) < 1e-6);
        wrong_big += (epi.sampson_px([a.x, a.y], [bq.x, bq.y]) > 4.0) as usize;
    }
    assert!(n > 50);
    assert!(wrong_big as f64 > 0.85 * n as f64, "only {wrong_big}/{n} wrong pairs are far from the epipolar line");
}

/// A real frame and the same frame warped by a known homography, with boxes on textured spots.
fn warped_pair() -> (Mat, Mat, Vec<Detection>, Vec<Detection>, nalgebra::Matrix3<f64>) {
    let img = opencv::imgcodecs::imread(
        repo().join("../shared/data/real-encl4/first-frames/GoPro3_frame_0000.jpg"),
        opencv::imgcodecs::IMREAD_COLOR,
    )
    .unwrap();
    let h = nalgebra::Matrix3::new(0.97, 0.04, 25.0, -0.03, 1.01, 12.0, 1.5e-5, -1.0e-5, 1.0);
    let hm = Mat::from_slice_2d(&[
        [h[(0, 0)], h[(0, 1)], h[(0, 2)]],
        [h[(1, 0)], h[(1, 1)], h[(1, 2)]],
        [h[(2, 0)], h[(2, 1)], h[(2, 2)]],
    ])
    .unwrap();
    let mut warped = Mat::default();
    opencv::imgproc::warp_perspective_def(&img, &mut warped, &hm, Size::new(img.cols(), img.rows())).unwrap();
    let map = |x: f64, y: f64| {
        let v = h * nalgebra::Vector3::new(x, y, 1.0);
        (v.x / v.z, v.y / v.z)
    };
    let mut boxes_a = Vec::new();
    let mut boxes_b = Vec::new();
    let mut rng = Rng::new(5);
    while boxes_a.len() < 20 {
        let (x, y) = (rng.range(150.0, 1650.0), rng.range(150.0, 850.0));
        let a = Detection { xmin: x, ymin: y, xmax: x + 60.0, ymax: y + 50.0, confidence: 0.9 };
        if boxes_a.iter().any(|b: &Detection| (b.xmin - x).abs() < 70.0 && (b.ymin - y).abs() < 60.0) {
            continue;
        }
        let corners = [map(a.xmin, a.ymin), map(a.xmax, a.ymin), map(a.xmin, a.ymax), map(a.xmax, a.ymax)];
        let b = Detection {
            xmin: corners.iter().map(|c| c.0).fold(f64::INFINITY, f64::min),
            ymin: corners.iter().map(|c| c.1).fold(f64::INFINITY, f64::min),
            xmax: corners.iter().map(|c| c.0).fold(f64::NEG_INFINITY, f64::max),
            ymax: corners.iter().map(|c| c.1).fold(f64::NEG_INFINITY, f64::max),
            confidence: 0.9,
        };
        boxes_a.push(a);
        boxes_b.push(b);
    }
    (img, warped, boxes_a, boxes_b, h)
}

#[test]
fn sift_matching_with_the_landmark_rule_on_a_real_textured_frame() {
    let (img, warped, boxes_a, mut boxes_b, h) = warped_pair();
    // Shuffle view B's boxes so box indices differ between views (truth: permutation).
    boxes_b.reverse();
    let truth_b = |j: usize| boxes_b.len() - 1 - j;
    let mut ex = FeatureExtractor::new(&FeatureConfig::default()).unwrap();
    let fa = ex.extract(&FeatureExtractor::grey(&img).unwrap(), &boxes_a).unwrap();
    let fb = ex.extract(&FeatureExtractor::grey(&warped).unwrap(), &boxes_b).unwrap();
    assert!(fa.keypoints.len() > 100, "{} keypoints", fa.keypoints.len());
    assert_eq!(fa.descriptors.rows() as usize, fa.keypoints.len());
    // Every keypoint lies inside its own box.
    for k in &fa.keypoints {
        let b = boxes_a[k.box_index];
        assert!(k.x_px >= b.xmin - 1.0 && k.x_px <= b.xmax + 1.0 && k.y_px >= b.ymin - 1.0 && k.y_px <= b.ymax + 1.0);
    }
    // Landmarks: a grid in A and its image in B.
    let mut la = Vec::new();
    let mut lb = Vec::new();
    for i in 0..6 {
        for j in 0..4 {
            let (x, y) = (160.0 + 320.0 * i as f64, 130.0 + 270.0 * j as f64);
            let v = h * nalgebra::Vector3::new(x, y, 1.0);
            la.push((format!("lm{i}{j}"), x, y));
            lb.push((format!("lm{i}{j}"), v.x / v.z, v.y / v.z));
        }
    }
    let bird = |cam: usize, b: usize| Some(vec![if cam == 0 { b as u32 } else { truth_b(b) as u32 }]);
    let no_rule = MatchingConfig { landmark_rule: false, epipolar_rule: false, ..Default::default() };
    let ctx = PairContext::new(0, 1, &la, &lb, (1920, 1080), (1920, 1080), None, &no_rule).unwrap();
    let plain = pair_stats(&ctx.match_frame(&fa, &fb, &boxes_a, &boxes_b, &no_rule).unwrap(), &bird);
    let with_rule = MatchingConfig { epipolar_rule: false, ..Default::default() };
    let ctx = PairContext::new(0, 1, &la, &lb, (1920, 1080), (1920, 1080), None, &with_rule).unwrap();
    assert!(ctx.voronoi_a.is_some());
    let pm = ctx.match_frame(&fa, &fb, &boxes_a, &boxes_b, &with_rule).unwrap();
    let ruled = pair_stats(&pm, &bird);
    assert!(plain.initial > 50);
    assert!(ruled.precision().unwrap() >= plain.precision().unwrap(), "{ruled:?} vs {plain:?}");
    assert!(ruled.precision().unwrap() > 0.97, "precision {:?}", ruled.precision());
    assert!(ruled.recall().unwrap() > 0.8, "recall {:?}", ruled.recall());
    assert!(ruled.box_precision().unwrap() > 0.99, "box precision {:?}", ruled.box_precision());
    let boxes_with_keypoints = (0..boxes_a.len()).filter(|i| fa.keypoints.iter().any(|k| k.box_index == *i)).count();
    eprintln!("{ruled:?} plain {plain:?} boxes with keypoints {boxes_with_keypoints}");
    assert!(
        ruled.box_correspondences as f64 >= 0.8 * boxes_with_keypoints as f64,
        "{} correspondences for {boxes_with_keypoints} textured boxes",
        ruled.box_correspondences
    );
    // The paper's variant: SIFT on the mask image itself runs and tags keypoints the same way.
    let mut paper =
        FeatureExtractor::new(&FeatureConfig { sift_input: SiftInput::MaskImage, ..Default::default() }).unwrap();
    let fm = paper.extract(&FeatureExtractor::grey(&img).unwrap(), &boxes_a).unwrap();
    assert!(fm.keypoints.iter().all(|k| k.box_index < boxes_a.len()));
}

/// Birds as boxes in a calibrated rig: (boxes per camera, truth per camera).
fn rig_scene(seed: u64, birds: usize) -> (Vec<aviary::geometry::Camera>, Vec<Vec<Detection>>, Vec<Vec<u32>>) {
    let rig = enclosure_rig(LensModel::Standard);
    let mut rng = Rng::new(seed);
    let points: Vec<Point3<f64>> =
        (0..birds).map(|_| Point3::new(rng.range(0.3, 2.1), rng.range(0.4, 4.1), rng.range(0.2, 2.2))).collect();
    let mut boxes = vec![Vec::new(); rig.len()];
    let mut truth = vec![Vec::new(); rig.len()];
    for (c, cam) in rig.iter().enumerate() {
        for (i, p) in points.iter().enumerate() {
            let Some(q) = cam.project(p).filter(|q| cam.contains(q)) else { continue };
            let half = 9000.0 / cam.point_in_camera(p).z / 100.0;
            let (jx, jy) = (rng.normal() * 0.5, rng.normal() * 0.5);
            boxes[c].push(Detection {
                xmin: q.x - half + jx,
                ymin: q.y - half + jy,
                xmax: q.x + half + jx,
                ymax: q.y + half + jy,
                confidence: 0.9,
            });
            truth[c].push(i as u32);
        }
    }
    (rig, boxes, truth)
}

#[test]
fn box_centre_fast_path_associates_birds_across_five_views() {
    let (rig, boxes, truth) = rig_scene(21, 12);
    let cfg = MatchingConfig { landmark_rule: false, box_centre_association: true, ..Default::default() };
    let mut pairs = Vec::new();
    for a in 0..rig.len() {
        for b in a + 1..rig.len() {
            let ctx =
                PairContext::new(a, b, &[], &[], (1920, 1080), (1920, 1080), Some((&rig[a], &rig[b])), &cfg).unwrap();
            pairs.push(ctx.associate_centres(&boxes[a], &boxes[b], &cfg));
        }
    }
    let counts: Vec<usize> = boxes.iter().map(|b| b.len()).collect();
    let obs = associate(&pairs, &counts);
    let correct =
        obs.iter().filter(|o| o.views.iter().all(|(c, b)| truth[*c][*b] == truth[o.views[0].0][o.views[0].1])).count();
    assert!(obs.len() >= 10, "{} observations", obs.len());
    assert!(correct as f64 >= 0.8 * obs.len() as f64, "{correct}/{} correct", obs.len());
}

#[test]
fn bad_input_falls_back_with_warnings_or_clear_errors() {
    let rig = enclosure_rig(LensModel::Standard);
    let cfg = MatchingConfig::default();
    let two = vec![("a".to_string(), 10.0, 10.0), ("b".to_string(), 500.0, 500.0)];
    // Too few common landmarks and no calibration: both rules fall back, with reasons.
    let ctx = PairContext::new(0, 1, &two, &two, (1920, 1080), (1920, 1080), None, &cfg).unwrap();
    assert!(ctx.voronoi_a.is_none() && ctx.epipolar.is_none());
    assert_eq!(ctx.warnings.len(), 2, "{:?}", ctx.warnings);
    // A landmark name present in one view only is left out of that pair's diagrams.
    let three_a = vec![
        ("a".to_string(), 10.0, 10.0),
        ("b".to_string(), 500.0, 500.0),
        ("c".to_string(), 900.0, 100.0),
        ("only_a".to_string(), 5.0, 900.0),
    ];
    let three_b = vec![("a".to_string(), 20.0, 10.0), ("b".to_string(), 510.0, 500.0), ("c".to_string(), 910.0, 100.0)];
    let ctx =
        PairContext::new(0, 1, &three_a, &three_b, (1920, 1080), (1920, 1080), Some((&rig[0], &rig[1])), &cfg).unwrap();
    assert_eq!(ctx.voronoi_a.as_ref().unwrap().cells().len(), 3);
    // Landmarks outside the image are an explicit error.
    let outside =
        vec![("a".to_string(), 10.0, 10.0), ("b".to_string(), 5000.0, 500.0), ("c".to_string(), 900.0, 100.0)];
    let err =
        PairContext::new(0, 1, &outside, &outside, (1920, 1080), (1920, 1080), None, &cfg).err().unwrap().to_string();
    assert!(err.contains("outside"), "{err}");
    // Boxes outside the image and frames without detections give no features, not a panic.
    let mut ex = FeatureExtractor::new(&FeatureConfig::default()).unwrap();
    let grey =
        Mat::new_rows_cols_with_default(480, 640, opencv::core::CV_8UC1, opencv::core::Scalar::all(90.0)).unwrap();
    let out = Detection { xmin: 700.0, ymin: 10.0, xmax: 760.0, ymax: 60.0, confidence: 1.0 };
    assert!(ex.extract(&grey, &[out]).unwrap().keypoints.is_empty());
    assert!(ex.extract(&grey, &[]).unwrap().keypoints.is_empty());
    let _ = tempdir();
}

/// A rendered synthetic aviary (20 look-alike birds, 5 cameras) shared by the tests below.
fn synthetic_project() -> &'static std::path::PathBuf {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = crate::common::fixture_dir("matching-synth");
        let cfg = aviary::synth::SynthConfig { seed: 7, birds: 20, duration_secs: 0.3, ..Default::default() };
        crate::common::generate_quick(&dir, cfg);
        dir
    })
}

fn run_matching(project: &aviary::project::Project) -> aviary::matching::RunMatchStats {
    use aviary::pipeline::{FrameReader, Pipeline, StatsAccumulator};
    let mut pipeline = Pipeline::new(project, None).unwrap();
    let mut reader = FrameReader::open(project).unwrap();
    let mut acc = StatsAccumulator::default();
    for f in 0..reader.frame_count() {
        let images = if pipeline.needs_images() { reader.read(f).unwrap() } else { Vec::new() };
        let r = pipeline.process(f, &images).unwrap();
        acc.add(&pipeline, &r);
    }
    acc.finish(&pipeline)
}

/// Boxes SIFT leaves without a correspondence, paired by their centres after every SIFT
/// correspondence (`matching.centre_fill_in`), add correct cross-view birds without making the
/// association worse; the match statistics stay SIFT's own.
#[test]
fn centre_fill_in_adds_correct_birds_and_leaves_the_match_statistics_alone() {
    let mut project = aviary::project::Project::open(synthetic_project()).unwrap();
    project.spec.params.matching = MatchingConfig { centre_fill_in: false, ..MatchingConfig::default() };
    let sift_only = run_matching(&project);
    project.spec.params.matching.centre_fill_in = true;
    let filled = run_matching(&project);
    eprintln!("SIFT only: birds {:?}\nwith fill-in: birds {:?}", sift_only.birds, filled.birds);
    assert_eq!(filled.all_pairs.counts, sift_only.all_pairs.counts, "the match fates must not change");
    // Measured: SIFT alone 59 of 59 birds right, with fill-in 164 of 166.
    assert!(sift_only.birds.precision().unwrap() >= 0.99, "{:?}", sift_only.birds);
    assert!(filled.birds.precision().unwrap() >= 0.98, "{:?}", filled.birds);
    assert!(
        filled.birds.correct as f64 >= 2.0 * sift_only.birds.correct as f64,
        "fill-in found {} correct birds, SIFT alone {}",
        filled.birds.correct,
        sift_only.birds.correct
    );
    assert!(filled.birds.views > sift_only.birds.views);
}

#[test]
fn synthetic_aviary_meets_the_precision_and_recall_targets() {
    let mut project = aviary::project::Project::open(synthetic_project()).unwrap();
    // The rules' own figures: birds from SIFT correspondences only (the fill-in is tested above).
    project.spec.params.matching = MatchingConfig { centre_fill_in: false, ..MatchingConfig::default() };
    let both = run_matching(&project);
    let r = &both.all_pairs;
    eprintln!("both rules: {r:?}\nbirds {:?}", both.birds);
    assert!(r.counts.initial > 1000, "{} putative matches", r.counts.initial);
    assert!(r.precision.unwrap() >= 0.995, "match precision {:?}", r.precision);
    assert!(r.recall.unwrap() >= 0.6, "match recall {:?}", r.recall);
    assert!(both.birds.precision().unwrap() >= 0.99, "bird correspondences {:?}", both.birds);
    // Each rule alone keeps more wrong matches than both together; the paper's rule alone is
    // far from the target on look-alike birds.
    project.spec.params.matching.epipolar_rule = false;
    let landmark_only = run_matching(&project).all_pairs;
    project.spec.params.matching =
        MatchingConfig { landmark_rule: false, centre_fill_in: false, ..MatchingConfig::default() };
    let epipolar_only = run_matching(&project).all_pairs;
    eprintln!("landmark only: {landmark_only:?}\nepipolar only: {epipolar_only:?}");
    assert!(landmark_only.precision.unwrap() < r.precision.unwrap());
    assert!(epipolar_only.precision.unwrap() <= r.precision.unwrap());
}

#[test]
fn synthetic_aviary_fast_path_associates_birds_without_sift() {
    let mut project = aviary::project::Project::open(synthetic_project()).unwrap();
    project.spec.params.matching = MatchingConfig { box_centre_association: true, ..MatchingConfig::default() };
    let stats = run_matching(&project);
    eprintln!("fast path birds {:?}", stats.birds);
    assert!(stats.birds.observations > 100);
    // No target for the fast path: it must be clearly useful, and the SIFT path must beat it.
    assert!(stats.birds.precision().unwrap() >= 0.9, "fast path bird correspondences {:?}", stats.birds);
    project.spec.params.matching = MatchingConfig::default();
    let sift = run_matching(&project);
    assert!(sift.birds.precision().unwrap() > stats.birds.precision().unwrap());
}

/// Boxes left out as claimed (`Pipeline::process_unclaimed`, what a run does with the boxes its
/// tracks claimed) get no keypoints: the frame's SIFT matches are exactly those of the same frame
/// without those boxes, and the claimed boxes are still paired across views by their centres
/// (the centre fill-in), so the association sees every box.
#[test]
fn boxes_left_out_as_claimed_get_no_sift_and_are_still_paired_by_their_centres() {
    use aviary::pipeline::{FrameReader, Pipeline};
    let project = aviary::project::Project::open(synthetic_project()).unwrap();
    assert!(project.spec.params.matching.centre_fill_in);
    let frame = 2;
    let images = FrameReader::open(&project).unwrap().read(frame).unwrap();
    let mut pipeline = Pipeline::new(&project, None).unwrap();
    let all = pipeline.frame_boxes(frame);
    // A third of every camera's boxes, a different third in each camera.
    let claimed = |c: usize, b: usize| (b + c) % 3 == 0;
    let left_out = pipeline.process_unclaimed(frame, &images, Some(&claimed), None).unwrap();
    // The same frame with those boxes removed from the detections.
    let kept: Vec<Vec<usize>> =
        all.iter().enumerate().map(|(c, b)| (0..b.len()).filter(|&i| !claimed(c, i)).collect()).collect();
    let mut without = Pipeline::new(&project, None).unwrap();
    for (c, k) in kept.iter().enumerate() {
        let f = without.camera_frame(c, frame).unwrap();
        std::sync::Arc::make_mut(&mut without.detections[c]).frames.insert(f, k.iter().map(|&i| all[c][i]).collect());
    }
    let expected = without.process(frame, &images).unwrap();
    let n_kept: usize = kept.iter().map(Vec::len).sum();
    let n_all: usize = all.iter().map(Vec::len).sum();
    assert!(n_kept < n_all && n_kept > n_all / 2, "{n_kept} of {n_all}");
    assert_eq!(left_out.boxes, all, "the result keeps every box");
    assert_eq!(left_out.described_boxes, n_kept);
    assert_eq!(left_out.keypoints, expected.keypoints);
    let mut sift_matches = 0;
    for (got, want) in left_out.pairs.iter().zip(&expected.pairs) {
        let (a, b) = (&kept[got.camera_a], &kept[got.camera_b]);
        let renumbered: Vec<_> = want
            .matches
            .iter()
            .map(|m| aviary::matching::ViewMatch { box_a: a[m.box_a], box_b: b[m.box_b], ..*m })
            .collect();
        assert_eq!(got.matches, renumbered, "pair {},{}", got.camera_a, got.camera_b);
        sift_matches += got.matches.len();
        let voted = |p: &PairMatches, a: &dyn Fn(usize) -> usize, b: &dyn Fn(usize) -> usize| -> Vec<_> {
            p.correspondences.iter().filter(|c| c.votes > 0).map(|c| (a(c.box_a), b(c.box_b), c.votes)).collect()
        };
        assert_eq!(voted(got, &|i| i, &|i| i), voted(want, &|i| a[i], &|i| b[i]));
        let on_claimed = |ca: usize, a: usize, cb: usize, b: usize| claimed(ca, a) || claimed(cb, b);
        assert!(!got.matches.iter().any(|m| on_claimed(got.camera_a, m.box_a, got.camera_b, m.box_b)));
        assert!(!got.correspondences.iter().any(|c| on_claimed(got.camera_a, c.box_a, got.camera_b, c.box_b)));
    }
    // Not vacuous: SIFT found matches, and the claimed boxes, paired by their centres, joined
    // birds of several views.
    assert!(sift_matches > 20, "{sift_matches} SIFT matches");
    let with_claimed = left_out.birds.iter().filter(|b| b.views.iter().any(|&(c, i)| claimed(c, i))).count();
    assert!(with_claimed > 5, "{with_claimed} birds with a claimed view of {}", left_out.birds.len());
    // Nothing left out: the frame alone.
    let none = pipeline.process_unclaimed(frame, &images, None, None).unwrap();
    let alone = Pipeline::new(&project, None).unwrap().process(frame, &images).unwrap();
    assert_eq!((none.pairs, none.birds, none.described_boxes), (alone.pairs, alone.birds, n_all));
}

/// A box that no box of another view could pair with (`Pipeline::unpairable_boxes`: no centre
/// within `centre_max_sampson_px` of its epipolar lines in any pair) gets no SIFT in a run. Truth
/// is the synthetic detector's plus false boxes placed at random: most false boxes are
/// unpairable, a bird's box seen in other views rarely (a merged or cut box in the others).
/// Leaving them out loses no SIFT match between the other boxes (their descriptors only competed
/// in the ratio test), so every box pair keeps at least its votes.
#[test]
fn boxes_no_other_view_could_pair_with_get_no_sift_and_lose_no_match() {
    use aviary::pipeline::{FrameReader, Pipeline};
    let project = aviary::project::Project::open(synthetic_project()).unwrap();
    let config = project.spec.params.matching.clone();
    assert!(!config.sift_unpairable_boxes, "off by default");
    let mut reader = FrameReader::open(&project).unwrap();
    let mut pipeline = Pipeline::new(&project, None).unwrap();
    let (mut false_boxes, mut false_unpairable, mut seen_twice, mut seen_twice_unpairable) = (0, 0, 0, 0);
    let (mut kept_matches, mut skipped_boxes) = (0, 0);
    let mut rng = Rng::new(17);
    for frame in [1, 3, 5, 7] {
        let images = reader.read(frame).unwrap();
        // Two false detections per camera at random places (the truth file knows none of them).
        for c in 0..pipeline.camera_names.len() {
            let f = pipeline.camera_frame(c, frame).unwrap();
            let (x, y) = (rng.range(100.0, 1800.0), rng.range(100.0, 950.0));
            let fake = Detection { xmin: x, ymin: y, xmax: x + 40.0, ymax: y + 30.0, confidence: 0.5 };
            let (x, y) = (rng.range(100.0, 1800.0), rng.range(100.0, 950.0));
            let other = Detection { xmin: x, ymin: y, xmax: x + 30.0, ymax: y + 40.0, confidence: 0.5 };
            std::sync::Arc::make_mut(&mut pipeline.detections[c]).frames.entry(f).or_default().extend([fake, other]);
        }
        let boxes = pipeline.frame_boxes(frame);
        let unpairable = pipeline.unpairable_boxes(&boxes, &images);
        // The definition, box by box: no plausible partner in any pair.
        for (c, row) in unpairable.iter().enumerate() {
            assert_eq!(row.len(), boxes[c].len());
            for (b, &u) in row.iter().enumerate() {
                let partner = pipeline.pairs.iter().any(|p| {
                    let epi = p.epipolar.as_ref().unwrap();
                    let near = |a: &Detection, o: &Detection| {
                        epi.sampson_px(a.centre_px(), o.centre_px()) <= config.centre_max_sampson_px
                    };
                    (p.camera_a == c && boxes[p.camera_b].iter().any(|o| near(&boxes[c][b], o)))
                        || (p.camera_b == c && boxes[p.camera_a].iter().any(|o| near(o, &boxes[c][b])))
                });
                assert_eq!(u, !partner, "frame {frame} camera {c} box {b}");
                let birds = pipeline.truth_of(frame, c, b).unwrap();
                if birds.is_empty() {
                    false_boxes += 1;
                    false_unpairable += usize::from(u);
                }
                let in_other_views = |bird: u32| {
                    (0..boxes.len()).any(|o| {
                        o != c && (0..boxes[o].len()).any(|i| pipeline.truth_of(frame, o, i).unwrap().contains(&bird))
                    })
                };
                if birds.len() == 1 && in_other_views(birds[0]) {
                    seen_twice += 1;
                    seen_twice_unpairable += usize::from(u);
                }
            }
        }
        let skip = |c: usize, b: usize| unpairable[c][b];
        let left_out = pipeline.process_unclaimed(frame, &images, Some(&skip), None).unwrap();
        let all = pipeline.process(frame, &images).unwrap();
        let n_unpairable: usize = unpairable.iter().map(|r| r.iter().filter(|&&u| u).count()).sum();
        let n_all: usize = boxes.iter().map(Vec::len).sum();
        assert_eq!(left_out.described_boxes, n_all - n_unpairable);
        skipped_boxes += n_unpairable;
        for (got, want) in left_out.pairs.iter().zip(&all.pairs) {
            let (ca, cb) = (got.camera_a, got.camera_b);
            assert!(!got.matches.iter().any(|m| skip(ca, m.box_a) || skip(cb, m.box_b)), "no keypoint on them");
            // A match is its two keypoints (SIFT runs on each box's crop alone, so the pairable
            // boxes' keypoints are the same either way).
            let key = |m: &ViewMatch| (m.box_a, m.box_b, m.a_px.map(f64::to_bits), m.b_px.map(f64::to_bits));
            let found: std::collections::HashSet<_> = got.matches.iter().map(key).collect();
            for m in want.matches.iter().filter(|m| !skip(ca, m.box_a) && !skip(cb, m.box_b)) {
                assert!(found.contains(&key(m)), "frame {frame} pair {ca},{cb}: {m:?} lost");
                kept_matches += 1;
            }
            let votes = |p: &PairMatches| -> std::collections::HashMap<(usize, usize), usize> {
                let mut v = std::collections::HashMap::new();
                let passed = |f: MatchFate| matches!(f, MatchFate::Kept | MatchFate::RejectedCluster);
                for m in p.matches.iter().filter(|m| passed(m.fate)) {
                    *v.entry((m.box_a, m.box_b)).or_default() += 1;
                }
                v
            };
            let (v_got, v_want) = (votes(got), votes(want));
            for (pair, n) in v_want.iter().filter(|((a, b), _)| !skip(ca, *a) && !skip(cb, *b)) {
                assert!(v_got.get(pair).copied().unwrap_or(0) >= *n, "frame {frame} pair {ca},{cb} boxes {pair:?}");
            }
        }
    }
    eprintln!(
        "false boxes {false_unpairable} of {false_boxes} unpairable; birds seen in other views {seen_twice_unpairable} of {seen_twice}; \
         {skipped_boxes} boxes skipped, {kept_matches} matches between the others all found"
    );
    assert!(false_boxes >= 40 && skipped_boxes >= 20, "a scene with boxes to leave out");
    // With five cameras a false box often lies near some epipolar line by chance; still it is
    // far likelier to be unpairable than a bird's box.
    assert!(false_unpairable * 2 > false_boxes, "most false boxes cannot pair");
    assert!(false_unpairable * seen_twice > 10 * seen_twice_unpairable * false_boxes);
    assert!(seen_twice_unpairable * 20 < seen_twice, "birds seen by other cameras pair (merged or cut boxes aside)");
    assert!(kept_matches > 100);
}

/// A run runs SIFT only on the boxes its live tracks did not claim (`tracking.sift_claimed_boxes`
/// off, the default): few after the first frame, since a claimed box updates only its track. The
/// birds are followed as well as with SIFT on every box.
#[test]
fn a_run_describes_only_the_boxes_no_track_claimed_and_follows_the_birds_as_well() {
    use std::sync::atomic::AtomicBool;
    let dir = tempdir();
    let run_with = |sift_claimed: bool, sift_unpairable: bool, centre_fill_in: bool| {
        let mut project = aviary::project::Project::open(synthetic_project()).unwrap();
        assert!(!project.spec.params.tracking.sift_claimed_boxes, "off by default");
        project.spec.params.tracking.sift_claimed_boxes = sift_claimed;
        project.spec.params.matching.sift_unpairable_boxes = sift_unpairable;
        project.spec.params.matching.centre_fill_in = centre_fill_in;
        let out = dir.path().join(format!("run-{sift_claimed}-{sift_unpairable}-{centre_fill_in}"));
        let outcome =
            aviary::pipeline::run::run_engine(&project, None, Some(out.clone()), &mut |_| {}, &AtomicBool::new(false))
                .unwrap();
        let rows = aviary::track::read_trajectories(&aviary::project::layout::RunLayout::new(&out).trajectories);
        (outcome, rows.unwrap().len())
    };
    let run = |sift_claimed: bool| run_with(sift_claimed, true, true);
    let (every, every_rows) = run(true);
    let (unclaimed, unclaimed_rows) = run(false);
    // Without the centre fill-in nothing would pair a claimed box with the other views: SIFT
    // then describes every box but those no box of another view could pair with.
    let (no_fill_in, _) = run_with(false, false, false);
    let n = &no_fill_in.matching;
    assert_eq!(n.described_boxes + n.unpairable_boxes, n.boxes);
    assert!(n.unpairable_boxes > 0);
    // The default leaves those out as well, and the birds are followed the same.
    let (default, default_rows) = run_with(false, false, true);
    let d = &default.matching;
    assert!(d.unpairable_boxes > 0 && d.described_boxes + d.unpairable_boxes <= unclaimed.matching.described_boxes);
    let (e_unclaimed, e_default) = (unclaimed.evaluation.as_ref().unwrap(), default.evaluation.as_ref().unwrap());
    eprintln!(
        "unpairable left out: {} of {} boxes described, {} unpairable, {default_rows} rows (IDF1 {:.4}, MOTA {:.4})",
        d.described_boxes, d.boxes, d.unpairable_boxes, e_default.identity.idf1, e_default.motmetrics.mota
    );
    assert!(e_default.identity.idf1 >= e_unclaimed.identity.idf1 - 0.01);
    assert!(e_default.motmetrics.mota >= e_unclaimed.motmetrics.mota - 0.01);
    let m = (&every.matching, &unclaimed.matching);
    eprintln!(
        "SIFT on every box: {} of {} described, {} putative matches, {every_rows} rows; on unclaimed ones: {} of {}, {} matches, {unclaimed_rows} rows",
        m.0.described_boxes, m.0.boxes, m.0.all_pairs.counts.initial, m.1.described_boxes, m.1.boxes, m.1.all_pairs.counts.initial
    );
    assert_eq!(m.0.boxes, m.1.boxes);
    assert_eq!(m.0.described_boxes, m.0.boxes);
    // Frame 0 has no tracks yet: all of its boxes are described; later frames few.
    let frames = every.frames.len();
    assert!(frames >= 8, "{frames} frames");
    assert!(m.1.described_boxes >= m.1.boxes / frames, "frame 0 alone holds {} boxes", m.1.boxes / frames);
    assert!(m.1.described_boxes * 3 < m.1.boxes, "described {} of {}", m.1.described_boxes, m.1.boxes);
    assert!(m.1.all_pairs.counts.initial * 3 < m.0.all_pairs.counts.initial);
    let (e0, e1) = (every.evaluation.as_ref().unwrap(), unclaimed.evaluation.as_ref().unwrap());
    eprintln!(
        "IDF1 {:.4} / {:.4}, MOTA {:.4} / {:.4}, RMSE {:.4} / {:.4} m",
        e0.identity.idf1,
        e1.identity.idf1,
        e0.motmetrics.mota,
        e1.motmetrics.mota,
        e0.rmse_m.unwrap(),
        e1.rmse_m.unwrap()
    );
    assert!(e1.identity.idf1 >= e0.identity.idf1 - 0.01, "IDF1 {} vs {}", e1.identity.idf1, e0.identity.idf1);
    assert!(e1.motmetrics.mota >= e0.motmetrics.mota - 0.01);
    assert!(e1.rmse_m.unwrap() <= e0.rmse_m.unwrap() + 0.002);
    assert!(e1.identity.idf1 > 0.8, "{:?}", e1.identity);
}
