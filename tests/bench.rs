//! The performance means keep results: SIFT on padded crops agrees with SIFT on the whole masked
//! frame, BGR crops converted one by one equal a converted frame, the read-ahead decoder yields
//! the very frames of the inline reader, and the benchmark's report adds up (no timings asserted).

use crate::common::{repo, shared, Rng};
use aviary::bench::{BenchOptions, ReaderMode};
use aviary::config::FeatureConfig;
use aviary::detect::Detection;
use aviary::features::{mask, FeatureExtractor};
use aviary::pipeline::FrameReader;
use aviary::project::Project;
use opencv::core::{KeyPoint, Mat, MatTraitConst, MatTraitConstManual, Vector};
use opencv::features2d::SIFT;
use opencv::prelude::*;

fn real_frame() -> Mat {
    let path = shared().join("data/real-encl4/first-frames/GoPro3_frame_0000.jpg");
    let img = opencv::imgcodecs::imread(&path, opencv::imgcodecs::IMREAD_COLOR).unwrap();
    assert!(!img.empty(), "{} missing", path.display());
    img
}

/// Seeded, non-overlapping boxes of bird size (40–90 px) spread over the frame.
fn boxes(seed: u64, n: usize) -> Vec<Detection> {
    let mut rng = Rng::new(seed);
    let mut out: Vec<Detection> = Vec::new();
    while out.len() < n {
        let (w, h) = (rng.range(40.0, 90.0), rng.range(40.0, 90.0));
        let (x, y) = (rng.range(60.0, 1800.0 - w), rng.range(60.0, 1000.0 - h));
        // Keep crops (box + padding) apart so a whole-frame keypoint belongs to one box only.
        if out.iter().any(|b| x < b.xmax + 60.0 && b.xmin < x + w + 60.0 && y < b.ymax + 60.0 && b.ymin < y + h + 60.0)
        {
            continue;
        }
        out.push(Detection { xmin: x, ymin: y, xmax: x + w, ymax: y + h, confidence: 0.9 });
    }
    out
}

/// Measured with the default 16 px padding on this frame: 408 of 411 keypoints agree both ways
/// (position ≤ 0.5 px, size ±5 %, angle ±2°), 98 % of their descriptors are within 25 % (most
/// bit-identical) and every crop descriptor's nearest whole-frame descriptor is its twin.
#[test]
fn crop_sift_agrees_with_whole_frame_sift() {
    let img = real_frame();
    let grey = FeatureExtractor::grey(&img).unwrap();
    let boxes = boxes(3, 20);
    let config = FeatureConfig::default();
    // Reference: the paper's way — SIFT over the whole frame under the whole-frame mask.
    let full_mask = mask::frame_mask(&grey, &boxes, config.canny_low, config.canny_high).unwrap();
    let mut sift = SIFT::create(
        0,
        config.sift_octave_layers,
        config.sift_contrast_threshold,
        config.sift_edge_threshold,
        config.sift_sigma,
    )
    .unwrap();
    let mut whole_kps = Vector::<KeyPoint>::new();
    let mut whole_desc = Mat::default();
    sift.detect_and_compute(&grey, &full_mask, &mut whole_kps, &mut whole_desc, false).unwrap();
    let whole: Vec<KeyPoint> = whole_kps.to_vec();
    // Ours: SIFT on padded crops.
    let mut ex = FeatureExtractor::new(&config).unwrap();
    let crop = ex.extract(&grey, &boxes).unwrap();
    assert!(whole.len() > 200 && crop.keypoints.len() > 200, "{} whole, {} crop", whole.len(), crop.keypoints.len());
    let desc_row = |m: &Mat, i: usize| -> Vec<f32> { m.row(i as i32).unwrap().data_typed::<f32>().unwrap().to_vec() };
    // Each whole-frame keypoint: the nearest crop keypoint of similar scale.
    let whole_rows: Vec<Vec<f32>> = (0..whole.len()).map(|i| desc_row(&whole_desc, i)).collect();
    let l2 = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>().sqrt();
    let mut agreed = 0;
    let mut desc_close = 0;
    let mut nearest_is_counterpart = 0;
    let mut rel_dists = Vec::new();
    for (i, w) in whole.iter().enumerate() {
        let best = crop
            .keypoints
            .iter()
            .enumerate()
            .filter(|(_, k)| (k.size_px / w.size() as f64 - 1.0).abs() < 0.05)
            // SIFT gives a location one keypoint per dominant orientation: compare like with like.
            .filter(|(_, k)| {
                let d = (k.angle_deg - w.angle() as f64).rem_euclid(360.0);
                d.min(360.0 - d) < 2.0
            })
            .map(|(j, k)| (j, (k.x_px - w.pt().x as f64).hypot(k.y_px - w.pt().y as f64)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((j, d)) = best.filter(|b| b.1 <= 0.5) {
            agreed += 1;
            let _ = d;
            let b = desc_row(&crop.descriptors, j);
            let dist = l2(&whole_rows[i], &b);
            let norm: f32 = whole_rows[i].iter().map(|x| x * x).sum::<f32>().sqrt();
            rel_dists.push(dist / norm);
            desc_close += usize::from(dist <= 0.25 * norm);
            // Matching sees the same: the crop descriptor's nearest whole-frame descriptor is its own.
            let nearest =
                (0..whole_rows.len()).min_by(|&x, &y| l2(&whole_rows[x], &b).total_cmp(&l2(&whole_rows[y], &b)));
            nearest_is_counterpart += usize::from(nearest == Some(i));
        }
    }
    let recall = agreed as f64 / whole.len() as f64;
    let precision = agreed as f64 / crop.keypoints.len() as f64;
    let desc_share = desc_close as f64 / agreed.max(1) as f64;
    let nn_share = nearest_is_counterpart as f64 / agreed.max(1) as f64;
    rel_dists.sort_by(f32::total_cmp);
    let q = |p: f64| rel_dists[((rel_dists.len() - 1) as f64 * p) as usize];
    eprintln!(
        "whole {} crop {} agreed {agreed}: recall {recall:.3} precision {precision:.3}; descriptor distance / norm: \
         median {:.3} p90 {:.3} max {:.3}; within 25 % {desc_share:.3}; nearest is counterpart {nn_share:.3}",
        whole.len(),
        crop.keypoints.len(),
        q(0.5),
        q(0.9),
        q(1.0)
    );
    assert!(recall >= 0.97, "only {recall:.3} of whole-frame keypoints found on crops");
    assert!(precision >= 0.97, "only {precision:.3} of crop keypoints found on the whole frame");
    assert!(desc_share >= 0.95, "only {desc_share:.3} of agreeing keypoints have near-equal descriptors");
    assert!(nn_share >= 0.99, "only {nn_share:.3} of crop descriptors find their whole-frame twin first");
}

#[test]
fn bgr_crops_extract_exactly_what_a_grey_frame_does() {
    let img = real_frame();
    let boxes = boxes(8, 12);
    let mut ex = FeatureExtractor::new(&FeatureConfig::default()).unwrap();
    let from_grey = ex.extract(&FeatureExtractor::grey(&img).unwrap(), &boxes).unwrap();
    let from_bgr = ex.extract(&img, &boxes).unwrap();
    assert!(from_grey.keypoints.len() > 20, "{} keypoints", from_grey.keypoints.len());
    assert_eq!(from_grey.keypoints, from_bgr.keypoints);
    assert_eq!(from_grey.descriptors.data_bytes().unwrap(), from_bgr.descriptors.data_bytes().unwrap());
    // The timed variant finds the same and fills both stage clocks.
    let mut times = aviary::features::FeatureTimes::default();
    let timed = ex.extract_timed(&img, &boxes, Some(&mut times)).unwrap();
    assert_eq!(timed.keypoints, from_grey.keypoints);
    assert!(times.masking_secs > 0.0 && times.sift_secs > 0.0, "{times:?}");
}

#[test]
fn the_read_ahead_decoder_yields_the_inline_readers_frames() {
    let mut project = Project::open(&repo().join("projects/encl4")).unwrap();
    aviary::bench::select_cameras(&mut project, &["GoPro3".into(), "GoPro4".into()]).unwrap();
    // An offset on one camera: its frames start later in the file.
    project.spec.cameras[1].frame_offset = 2;
    let mut inline = FrameReader::open(&project).unwrap();
    let range = 3..9;
    let mut ahead = FrameReader::open(&project).unwrap().prefetch(range.clone(), 2);
    for f in range.clone() {
        let a = inline.read(f).unwrap();
        let b = ahead.read(f).unwrap();
        assert_eq!(a.len(), 2);
        for (x, y) in a.iter().zip(&b) {
            let (x, y) = (x.as_ref().unwrap(), y.as_ref().unwrap());
            assert_eq!(x.data_bytes().unwrap(), y.data_bytes().unwrap(), "frame {f}");
        }
        // Buffers handed back are decoded into again: the next frames must still be exact.
        ahead.recycle(b);
    }
    // Out of order or past the end: a clear error, no hang.
    let err = ahead.read(3).unwrap_err().to_string();
    assert!(err.contains("asked for frame 3"), "{err}");
    // Dropping a reader with frames still queued ends its threads.
    let mut early = FrameReader::open(&project).unwrap().prefetch(0..50, 2);
    early.read(0).unwrap();
    drop(early);
}

#[test]
fn the_benchmark_report_adds_up() {
    let project = Project::open(&repo().join("projects/encl4")).unwrap();
    let options = BenchOptions {
        start_frame: 0,
        frames: 3,
        cameras: Some(vec!["GoPro3".into(), "GoPro4".into()]),
        rss_every: 1,
        reader: ReaderMode::Prefetch,
        full_only: false,
    };
    let r = aviary::bench::run(project, &options).unwrap();
    assert_eq!(r.cameras, ["GoPro3", "GoPro4"]);
    assert_eq!(r.frames, [0, 3]);
    assert_eq!(r.pairs, 1);
    assert!(!r.tracking, "encl4 has no calibration: tracking is left out");
    assert!(r.warnings.iter().any(|w| w.contains("tracking")), "{:?}", r.warnings);
    for p in [&r.decode_only, &r.staged, &r.full] {
        assert_eq!((p.frames, p.camera_frames), (3, 6));
    }
    assert_eq!(r.stage_totals.frames, 3);
    assert_eq!(r.stage_totals.camera_frames, 6);
    assert_eq!(r.rss_curve.iter().map(|s| s.frame).collect::<Vec<_>>(), [0, 1, 2]);
    assert!(r.peak_rss_mib.unwrap() >= r.rss_curve.iter().map(|s| s.rss_mib).fold(0.0, f64::max));
    // Unknown cameras are refused by name.
    let project = Project::open(&repo().join("projects/encl4")).unwrap();
    let bad = BenchOptions { cameras: Some(vec!["GoPro9".into()]), ..options };
    let err = aviary::bench::run(project, &bad).unwrap_err().to_string();
    assert!(err.contains("GoPro9") && err.contains("GoPro3"), "{err}");
}
