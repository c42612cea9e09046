//! The performance means keep results: SIFT on padded crops agrees with SIFT on the whole masked
//! frame, BGR crops converted one by one equal a converted frame, the read-ahead decoder yields
//! the very frames of the inline reader, matching from one distance matrix equals OpenCV's
//! `BFMatcher` both ways, half-resolution SIFT of large crops keeps coarse keypoints and correct
//! matches, and the benchmark's report adds up (no timings asserted).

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

fn sift_of(config: &FeatureConfig) -> opencv::core::Ptr<SIFT> {
    SIFT::create(
        0,
        config.sift_octave_layers,
        config.sift_contrast_threshold,
        config.sift_edge_threshold,
        config.sift_sigma,
    )
    .unwrap()
}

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
    let mut sift = sift_of(&config);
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
    use aviary::video::PipelineDecoding;
    let mut project = Project::open(&repo().join("projects/encl4")).unwrap();
    aviary::bench::select_cameras(&mut project, &["GoPro3".into(), "GoPro4".into()]).unwrap();
    // An offset on one camera: its frames start later in the file.
    project.spec.cameras[1].frame_offset = 2;
    for (decoding, channels) in [(PipelineDecoding::Grey, 1), (PipelineDecoding::OpencvBgr, 3)] {
        let mut inline = FrameReader::open_with(&project, decoding).unwrap();
        let range = 3..9;
        let mut ahead = FrameReader::open_with(&project, decoding).unwrap().prefetch(range.clone(), 2);
        for f in range.clone() {
            let a = inline.read(f).unwrap();
            let b = ahead.read(f).unwrap();
            assert_eq!(a.len(), 2);
            for (x, y) in a.iter().zip(&b) {
                let (x, y) = (x.as_ref().unwrap(), y.as_ref().unwrap());
                assert_eq!(x.channels(), channels, "{decoding:?}");
                assert_eq!(x.data_bytes().unwrap(), y.data_bytes().unwrap(), "frame {f}, {decoding:?}");
            }
            // Buffers handed back are decoded into again: the next frames must still be exact.
            ahead.recycle(b);
        }
        // Out of order or past the end: a clear error, no hang.
        let err = ahead.read(3).unwrap_err().to_string();
        assert!(err.contains("asked for frame 3"), "{err}");
    }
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
        decoding: aviary::video::PipelineDecoding::Grey,
        full_only: false,
        sift_claimed_boxes: false,
        sift_unpairable_boxes: false,
    };
    let r = aviary::bench::run(project, &options).unwrap();
    assert_eq!(r.decoding, aviary::video::PipelineDecoding::Grey);
    assert_eq!(r.cameras, ["GoPro3", "GoPro4"]);
    assert_eq!(r.frames, [0, 3]);
    assert_eq!(r.pairs, 1);
    assert!(!r.tracking, "encl4 has no calibration: tracking is left out");
    assert!(r.warnings.iter().any(|w| w.contains("tracking")), "{:?}", r.warnings);
    // Without tracks nothing is claimed: SIFT described every box of the full run.
    assert!(r.matching.boxes > 0);
    assert_eq!(r.matching.described_boxes, r.matching.boxes);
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

/// The matcher's result from one distance matrix equals OpenCV's `BFMatcher` run both ways (the
/// earlier implementation), ties included: view B repeats some of view A's descriptors exactly.
#[test]
fn one_distance_matrix_matches_exactly_as_bfmatcher_both_ways() {
    use aviary::matching::knn::{match_descriptors, RawMatch};
    use opencv::core::{DMatch, NORM_L2};
    use opencv::features2d::BFMatcher;
    let img = real_frame();
    let mut ex = FeatureExtractor::new(&FeatureConfig::default()).unwrap();
    let a = ex.extract(&img, &boxes(3, 20)).unwrap().descriptors;
    let other = ex.extract(&img, &boxes(4, 20)).unwrap().descriptors;
    let mut rows = Vector::<Mat>::new();
    rows.push(other);
    rows.push(a.row_range(&opencv::core::Range::new(0, 25).unwrap()).unwrap().try_clone().unwrap());
    rows.push(a.row_range(&opencv::core::Range::new(0, 5).unwrap()).unwrap().try_clone().unwrap());
    let mut b = Mat::default();
    opencv::core::vconcat(&rows, &mut b).unwrap();
    assert!(a.rows() > 200 && b.rows() > 200, "{} {}", a.rows(), b.rows());
    let best_two = |q: &Mat, t: &Mat| -> Vec<Option<(usize, f64, f64)>> {
        let m = BFMatcher::new(NORM_L2, false).unwrap();
        let mut knn = Vector::<Vector<DMatch>>::new();
        m.knn_train_match_def(q, t, &mut knn, 2).unwrap();
        let mut out = vec![None; q.rows() as usize];
        for k in knn.iter().filter(|k| !k.is_empty()) {
            let f = k.get(0).unwrap();
            let s = if k.len() > 1 { k.get(1).unwrap().distance as f64 } else { f64::INFINITY };
            out[f.query_idx as usize] = Some((f.train_idx as usize, f.distance as f64, s));
        }
        out
    };
    for (ratio, cross) in [(0.8, true), (0.8, false), (0.95, true)] {
        let fwd = best_two(&a, &b);
        let back = best_two(&b, &a);
        let mut reference = Vec::new();
        for (ia, m) in fwd.iter().enumerate() {
            let Some((ib, d1, d2)) = *m else { continue };
            let r = if d2.is_finite() && d2 > 0.0 { d1 / d2 } else { 1.0 };
            if !(if d2.is_finite() { r < ratio } else { cross }) {
                continue;
            }
            if cross && back[ib].map(|x| x.0) != Some(ia) {
                continue;
            }
            reference.push(RawMatch { a: ia, b: ib, distance: d1, ratio: r });
        }
        let ours = match_descriptors(&a, &b, ratio, cross).unwrap();
        assert!(reference.len() > 20, "{} reference matches", reference.len());
        assert_eq!(ours, reference, "ratio {ratio} cross-check {cross}");
    }
    // A single candidate: no ratio, kept only under cross-check.
    let one = b.row(0).unwrap().try_clone().unwrap();
    assert_eq!(match_descriptors(&one, &one, 0.8, true).unwrap().len(), 1);
    assert!(match_descriptors(&one, &one, 0.8, false).unwrap().is_empty());
}

/// Large crops given to SIFT at half resolution (`sift_full_resolution_max_px`): keypoints map
/// back onto full-resolution keypoints of the same scale, stay inside their boxes, and a warped
/// copy of the frame is still matched box to box by the known homography.
#[test]
fn large_crops_at_half_resolution_keep_coarse_keypoints_and_matches() {
    use aviary::matching::{MatchFate, PairContext};
    let img = real_frame();
    let h = [[0.97, 0.04, 25.0], [-0.03, 1.01, 12.0], [1.5e-5, -1.0e-5, 1.0]];
    let hm = Mat::from_slice_2d(&h).unwrap();
    let mut warped = Mat::default();
    opencv::imgproc::warp_perspective_def(&img, &mut warped, &hm, img.size().unwrap()).unwrap();
    let map = |x: f64, y: f64| {
        let w = h[2][0] * x + h[2][1] * y + h[2][2];
        ((h[0][0] * x + h[0][1] * y + h[0][2]) / w, (h[1][0] * x + h[1][1] * y + h[1][2]) / w)
    };
    // Six 200 × 200 boxes (crops 232 px: over the 160 px limit) and their images.
    let boxes_a: Vec<Detection> = (0..6)
        .map(|i| {
            let (x, y) = (120.0 + 280.0 * i as f64, 200.0 + 300.0 * (i % 2) as f64);
            Detection { xmin: x, ymin: y, xmax: x + 200.0, ymax: y + 200.0, confidence: 0.9 }
        })
        .collect();
    let boxes_b: Vec<Detection> = boxes_a
        .iter()
        .map(|a| {
            let c = [map(a.xmin, a.ymin), map(a.xmax, a.ymin), map(a.xmin, a.ymax), map(a.xmax, a.ymax)];
            Detection {
                xmin: c.iter().map(|p| p.0).fold(f64::INFINITY, f64::min),
                ymin: c.iter().map(|p| p.1).fold(f64::INFINITY, f64::min),
                xmax: c.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max),
                ymax: c.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max),
                confidence: 0.9,
            }
        })
        .collect();
    let full_cfg = FeatureConfig::default();
    assert_eq!(full_cfg.sift_full_resolution_max_px, 0, "full resolution is the default");
    let half_cfg = FeatureConfig { sift_full_resolution_max_px: 160, ..FeatureConfig::default() };
    let full = FeatureExtractor::new(&full_cfg).unwrap().extract(&img, &boxes_a).unwrap();
    let mut half_ex = FeatureExtractor::new(&half_cfg).unwrap();
    let half = half_ex.extract(&img, &boxes_a).unwrap();
    assert!(half.keypoints.len() > 50, "{} half-resolution keypoints", half.keypoints.len());
    assert!(half.keypoints.len() < full.keypoints.len(), "the finest scales are not sought");
    let mut mapped = 0;
    for k in &half.keypoints {
        let b = boxes_a[k.box_index];
        assert!(k.x_px >= b.xmin - 2.0 && k.x_px <= b.xmax + 2.0 && k.y_px >= b.ymin - 2.0 && k.y_px <= b.ymax + 2.0);
        let near = full.keypoints.iter().any(|f| {
            (f.x_px - k.x_px).hypot(f.y_px - k.y_px) <= 0.1 * k.size_px.max(10.0)
                && (f.size_px / k.size_px - 1.0).abs() < 0.25
        });
        mapped += usize::from(near);
    }
    let mapped_share = mapped as f64 / half.keypoints.len() as f64;
    eprintln!("full {} half {} mapped {mapped_share:.3}", full.keypoints.len(), half.keypoints.len());
    assert!(mapped_share >= 0.6, "only {mapped_share:.3} of half-resolution keypoints have a full-resolution twin");
    // Matching the warped copy: correct box pairs by the homography.
    let half_b = half_ex.extract(&warped, &boxes_b).unwrap();
    let config = aviary::config::MatchingConfig { landmark_rule: false, epipolar_rule: false, ..Default::default() };
    let ctx = PairContext::new(0, 1, &[], &[], (1920, 1080), (1920, 1080), None, &config).unwrap();
    let pm = ctx.match_frame(&half, &half_b, &boxes_a, &boxes_b, &config).unwrap();
    let kept: Vec<_> = pm.matches.iter().filter(|m| m.fate == MatchFate::Kept).collect();
    let correct = kept.iter().filter(|m| m.box_a == m.box_b).count();
    eprintln!("kept {} correct {correct} correspondences {:?}", kept.len(), pm.correspondences);
    assert!(kept.len() >= 30, "{} kept matches", kept.len());
    assert!(correct as f64 >= 0.95 * kept.len() as f64, "{correct} of {} kept matches correct", kept.len());
    assert!(pm.correspondences.iter().filter(|c| c.box_a == c.box_b).count() >= 5, "{:?}", pm.correspondences);
    assert!(pm.correspondences.iter().all(|c| c.box_a == c.box_b), "{:?}", pm.correspondences);
}

/// Every SIFT keypoint (frame pixels and size) of each box's padded crop of `img`, no mask.
fn crop_keypoints(img: &Mat, boxes: &[Detection], config: &FeatureConfig) -> Vec<(f64, f64, f64)> {
    let grey = FeatureExtractor::grey(img).unwrap();
    let mut sift = sift_of(config);
    let mut out = Vec::new();
    for b in boxes {
        let Some(r) = mask::box_rect(b, grey.cols(), grey.rows()) else { continue };
        let pad = config.crop_padding_px;
        let (x0, y0) = ((r.x - pad).max(0), (r.y - pad).max(0));
        let (x1, y1) = ((r.x + r.width + pad).min(grey.cols()), (r.y + r.height + pad).min(grey.rows()));
        let crop = Mat::roi(&grey, opencv::core::Rect::new(x0, y0, x1 - x0, y1 - y0)).unwrap().try_clone().unwrap();
        let mut kps = Vector::<KeyPoint>::new();
        sift.detect(&crop, &mut kps, &Mat::default()).unwrap();
        out.extend(kps.iter().map(|k| (k.pt().x as f64 + x0 as f64, k.pt().y as f64 + y0 as f64, k.size() as f64)));
    }
    out
}

/// Every keypoint of a reusing frame is a SIFT keypoint of the earlier frame's crops (`earlier`),
/// inside its box now, and about as many as the first frame had are found.
fn assert_reused_from(
    earlier: &[(f64, f64, f64)],
    first: &aviary::features::FrameFeatures,
    now: &aviary::features::FrameFeatures,
    boxes: &[Detection],
) {
    for k in &now.keypoints {
        let twin = earlier
            .iter()
            .any(|e| (e.0 - k.x_px).abs() < 1e-3 && (e.1 - k.y_px).abs() < 1e-3 && (e.2 - k.size_px).abs() < 1e-4);
        assert!(twin, "reused keypoint {k:?} is not a keypoint of the earlier crops");
        // The box's pixels (floor..ceil), whose centres lie at integer coordinates.
        let b = &boxes[k.box_index];
        let inside = |v: f64, lo: f64, hi: f64| v >= lo.floor() - 0.5 && v <= hi.ceil() - 0.5;
        assert!(inside(k.x_px, b.xmin, b.xmax) && inside(k.y_px, b.ymin, b.ymax), "{k:?} outside its box {b:?}");
    }
    let (a, b) = (now.keypoints.len(), first.keypoints.len());
    assert!(a * 10 >= b * 7 && a * 10 <= b * 13, "{a} keypoints now, {b} in the first frame");
    assert_eq!(now.descriptors.rows() as usize, a);
}

/// Reuse of unchanged crops (`features.sift_reuse_max_mean_abs_diff`): a first frame gives exactly
/// SIFT under the mask; the same pixels again reuse every crop and give the same features; faint
/// noise or boxes that jittered within the margin reuse the keypoints that lie in the new masks;
/// brighter pixels or a box moved beyond the margin run SIFT again.
#[test]
fn unchanged_crops_reuse_keypoints_and_changed_ones_run_sift_again() {
    use opencv::core::{Scalar, CV_8UC3};
    let img = real_frame();
    let boxes = boxes(5, 10);
    let off = FeatureConfig { sift_reuse_max_mean_abs_diff: 0.0, ..Default::default() };
    let on = FeatureConfig { sift_reuse_max_mean_abs_diff: 2.0, ..Default::default() };
    let reference = FeatureExtractor::new(&off).unwrap().extract(&img, &boxes).unwrap();
    let mut ex = FeatureExtractor::new(&on).unwrap();
    let first = ex.extract(&img, &boxes).unwrap();
    // Boxes whose Canny fill is empty never reach SIFT.
    let n = first.computed_crops;
    assert!(n >= 6 && first.reused_crops == 0, "{n} crops computed, {} reused", first.reused_crops);
    assert!(first.keypoints.len() > 50, "{} keypoints", first.keypoints.len());
    assert!(first.keypoints == reference.keypoints, "reuse on must not change a first computation");
    assert_eq!(first.descriptors.data_bytes().unwrap(), reference.descriptors.data_bytes().unwrap());

    // The very same pixels: every crop reused, the same features.
    let again = ex.extract(&img, &boxes).unwrap();
    assert_eq!((again.computed_crops, again.reused_crops), (0, n));
    assert!(again.keypoints == first.keypoints);
    assert_eq!(again.descriptors.data_bytes().unwrap(), first.descriptors.data_bytes().unwrap());

    // Faint noise (each byte ±1 or 0, seeded): reused; the masks follow the new pixels.
    let mut rng = Rng::new(9);
    let mut noisy = img.clone();
    for b in noisy.data_bytes_mut().unwrap() {
        *b = (*b as i32 + (rng.next_u64() % 3) as i32 - 1).clamp(0, 255) as u8;
    }
    let second = ex.extract(&noisy, &boxes).unwrap();
    assert_eq!((second.computed_crops, second.reused_crops), (0, n));
    let earlier = crop_keypoints(&img, &boxes, &on);
    assert_reused_from(&earlier, &first, &second, &boxes);

    // Boxes jittered by up to 3 px: reused, the keypoints in the new boxes' masks.
    let jittered: Vec<Detection> = boxes
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let d = [(3.0, -2.0), (-3.0, 1.0), (2.0, 3.0), (-1.0, -3.0)][i % 4];
            Detection { xmin: b.xmin + d.0, xmax: b.xmax + d.0, ymin: b.ymin + d.1, ymax: b.ymax + d.1, ..*b }
        })
        .collect();
    let third = ex.extract(&img, &jittered).unwrap();
    assert_eq!((third.computed_crops, third.reused_crops), (0, n));
    assert_reused_from(&earlier, &first, &third, &jittered);

    // Ten grey levels brighter: every crop changed, SIFT again (and exactly what SIFT finds there).
    let lift = Mat::new_rows_cols_with_default(img.rows(), img.cols(), CV_8UC3, Scalar::all(10.0)).unwrap();
    let mut brighter = Mat::default();
    opencv::core::add_def(&img, &lift, &mut brighter).unwrap();
    let fourth = ex.extract(&brighter, &boxes).unwrap();
    assert_eq!((fourth.computed_crops, fourth.reused_crops), (n, 0));
    let fresh = FeatureExtractor::new(&off).unwrap().extract(&brighter, &boxes).unwrap();
    assert!(fourth.keypoints == fresh.keypoints);

    // A box moved by 20 px (beyond the 8 px margin) runs SIFT again; the others are reused.
    let mut moved = boxes.clone();
    let k = first.keypoints[0].box_index;
    moved[k].xmin += 20.0;
    moved[k].xmax += 20.0;
    let fifth = ex.extract(&brighter, &moved).unwrap();
    assert_eq!((fifth.computed_crops, fifth.reused_crops), (1, n - 1));
}
