//! A simulated bird detector: turns the ground-truth visible boxes of one camera frame into what a
//! trained detector (YOLO in the paper) reports — misses that grow with occlusion, jittered box
//! edges, merged boxes for birds that overlap, and false positives — with a truth link saying
//! which bird (or none) each reported box is. Rates are in [`DetectorSimConfig`].

use super::config::DetectorSimConfig;
use super::rng::Rng;

/// A ground-truth visible box of one bird.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthBox {
    pub bird_id: usize,
    pub box_px: [f64; 4],
    pub visible_fraction: f64,
}

/// One simulated detection.
#[derive(Debug, Clone, PartialEq)]
pub struct SimDetection {
    pub box_px: [f64; 4],
    pub confidence: f64,
    /// The birds this box covers: one, two for a merged box, none for a false positive.
    pub bird_ids: Vec<usize>,
}

/// Intersection over union of two boxes.
pub fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: &[f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Simulates the detector on one camera frame. `scale` is the image width ÷ 1920 (pixel sizes
/// in the config are for 1080p).
pub fn detect(
    truth: &[TruthBox],
    cfg: &DetectorSimConfig,
    size: (u32, u32),
    scale: f64,
    rng: &mut Rng,
) -> Vec<SimDetection> {
    let min_side = cfg.min_box_px * scale;
    let eligible: Vec<&TruthBox> = truth
        .iter()
        .filter(|t| {
            t.visible_fraction >= cfg.min_visible_fraction
                && (t.box_px[2] - t.box_px[0]).min(t.box_px[3] - t.box_px[1]) >= min_side
        })
        .collect();
    // Merges: overlapping pairs, greedily in order.
    let mut used = vec![false; eligible.len()];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for i in 0..eligible.len() {
        if used[i] {
            continue;
        }
        let mut group = vec![i];
        used[i] = true;
        for j in i + 1..eligible.len() {
            if !used[j]
                && iou(&eligible[i].box_px, &eligible[j].box_px) >= cfg.merge_iou
                && rng.chance(cfg.merge_probability)
            {
                group.push(j);
                used[j] = true;
                break;
            }
        }
        groups.push(group);
    }
    let (w, h) = (size.0 as f64, size.1 as f64);
    let clip = |b: [f64; 4]| [b[0].max(-0.5), b[1].max(-0.5), b[2].min(w - 0.5), b[3].min(h - 0.5)];
    let mut out = Vec::new();
    for group in groups {
        let members: Vec<&TruthBox> = group.iter().map(|&i| eligible[i]).collect();
        let vis = members.iter().map(|t| t.visible_fraction).fold(0.0, f64::max);
        let p_miss = (cfg.miss_rate + cfg.miss_rate_occluded * (1.0 - vis)).clamp(0.0, 1.0);
        if rng.chance(p_miss) {
            continue;
        }
        let mut b = members[0].box_px;
        for t in &members[1..] {
            b = [b[0].min(t.box_px[0]), b[1].min(t.box_px[1]), b[2].max(t.box_px[2]), b[3].max(t.box_px[3])];
        }
        let (bw, bh) = (b[2] - b[0], b[3] - b[1]);
        let jx = |rng: &mut Rng| rng.normal() * (cfg.jitter_fraction * bw + cfg.jitter_px * scale.max(0.25));
        let jy = |rng: &mut Rng| rng.normal() * (cfg.jitter_fraction * bh + cfg.jitter_px * scale.max(0.25));
        let mut j = [b[0] + jx(rng), b[1] + jy(rng), b[2] + jx(rng), b[3] + jy(rng)];
        if j[2] - j[0] < 1.0 {
            j[2] = j[0] + 1.0;
        }
        if j[3] - j[1] < 1.0 {
            j[3] = j[1] + 1.0;
        }
        let confidence = (0.45 + 0.5 * vis + 0.08 * rng.normal()).clamp(0.05, 0.99);
        out.push(SimDetection { box_px: clip(j), confidence, bird_ids: members.iter().map(|t| t.bird_id).collect() });
    }
    for _ in 0..rng.poisson(cfg.false_positives_per_frame) {
        let side = rng.range(10.0, 50.0) * scale;
        let aspect = rng.range(0.7, 1.4);
        let (bw, bh) = (side * aspect, side / aspect);
        let x0 = rng.range(0.0, (w - bw).max(1.0));
        let y0 = rng.range(0.0, (h - bh).max(1.0));
        out.push(SimDetection {
            box_px: clip([x0, y0, x0 + bw, y0 + bh]),
            confidence: rng.range(0.25, 0.6),
            bird_ids: Vec::new(),
        });
    }
    out
}
