//! CLEAR-MOT (Bernardin & Stiefelhagen 2008) in two conventions: py-motmetrics 1.4.0's event
//! accumulator ([`MotAccumulator`], with its identity metrics) and TrackEval's CLEAR
//! ([`trackeval_clear`]). See the module doc of [`crate::eval`] for where they differ.

use super::identity::{id_measures, IdCounts, IdentityMetrics};
use super::{DistanceFrame, SimilaritySequence};
use crate::track::assignment::{min_cost_assignment, CostMatrix};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

/// motmetrics' event types (without its RAW bookkeeping events).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum MotEventKind {
    Match,
    Switch,
    Miss,
    #[serde(rename = "FP")]
    FalsePositive,
    Transfer,
    Ascend,
    Migrate,
}

/// One event, in motmetrics' order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotEvent {
    pub frame: i64,
    pub kind: MotEventKind,
    pub gt_id: Option<u64>,
    pub pred_id: Option<u64>,
    pub distance: Option<f64>,
}

/// py-motmetrics' `MOTAccumulator.update` with `max_switch_time = ∞`.
#[derive(Debug, Clone, Default)]
pub struct MotAccumulator {
    /// Current correspondence gt → prediction.
    m: HashMap<u64, u64>,
    /// Reverse: prediction → gt.
    res_m: HashMap<u64, u64>,
    last_match: HashMap<u64, i64>,
    hyp_history: HashMap<u64, i64>,
    events: Vec<MotEvent>,
    frames: u64,
    id_counts: IdCounts,
}

/// Every metric of motmetrics' default set (names as motmetrics prints them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotMetrics {
    pub num_frames: u64,
    pub num_matches: u64,
    pub num_switches: u64,
    pub num_transfer: u64,
    pub num_ascend: u64,
    pub num_migrate: u64,
    pub num_false_positives: u64,
    pub num_misses: u64,
    pub num_detections: u64,
    pub num_objects: u64,
    pub num_predictions: u64,
    pub num_unique_objects: u64,
    pub mostly_tracked: u64,
    pub partially_tracked: u64,
    pub mostly_lost: u64,
    pub num_fragmentations: u64,
    /// Mean distance of the matches (NaN without any).
    pub motp: f64,
    /// 1 − (misses + switches + false positives) / objects (−∞ with objects = 0 and errors).
    pub mota: f64,
    pub precision: f64,
    pub recall: f64,
    pub idfp: f64,
    pub idfn: f64,
    pub idtp: f64,
    pub idp: f64,
    pub idr: f64,
    pub idf1: f64,
}

impl MotMetrics {
    /// Every metric by motmetrics' name (JSON writes NaN and ±∞ as null; this keeps them).
    pub fn named(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("num_frames", self.num_frames as f64),
            ("num_matches", self.num_matches as f64),
            ("num_switches", self.num_switches as f64),
            ("num_transfer", self.num_transfer as f64),
            ("num_ascend", self.num_ascend as f64),
            ("num_migrate", self.num_migrate as f64),
            ("num_false_positives", self.num_false_positives as f64),
            ("num_misses", self.num_misses as f64),
            ("num_detections", self.num_detections as f64),
            ("num_objects", self.num_objects as f64),
            ("num_predictions", self.num_predictions as f64),
            ("num_unique_objects", self.num_unique_objects as f64),
            ("mostly_tracked", self.mostly_tracked as f64),
            ("partially_tracked", self.partially_tracked as f64),
            ("mostly_lost", self.mostly_lost as f64),
            ("num_fragmentations", self.num_fragmentations as f64),
            ("motp", self.motp),
            ("mota", self.mota),
            ("precision", self.precision),
            ("recall", self.recall),
            ("idfp", self.idfp),
            ("idfn", self.idfn),
            ("idtp", self.idtp),
            ("idp", self.idp),
            ("idr", self.idr),
            ("idf1", self.idf1),
        ]
    }

    /// One metric by motmetrics' name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.named().into_iter().find(|(n, _)| *n == name).map(|(_, v)| v)
    }
}

/// numpy's true_divide: x/0 is ±∞, 0/0 is NaN (motmetrics' `quiet_divide`).
fn quiet_divide(a: f64, b: f64) -> f64 {
    a / b
}

impl MotAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one frame (frames in increasing order).
    pub fn update(&mut self, f: &DistanceFrame) {
        self.frames += 1;
        let (no, nh) = (f.gt_ids.len(), f.pred_ids.len());
        // Identity counts come from every pair that may match (motmetrics' RAW events).
        for (i, &o) in f.gt_ids.iter().enumerate() {
            *self.id_counts.gt_frames.entry(o).or_default() += 1;
            for (j, &h) in f.pred_ids.iter().enumerate() {
                if f.distance(i, j).is_some() {
                    *self.id_counts.pair_frames.entry((o, h)).or_default() += 1;
                }
            }
        }
        for &h in &f.pred_ids {
            *self.id_counts.pred_frames.entry(h).or_default() += 1;
        }
        let mut o_masked = vec![false; no];
        let mut h_masked = vec![false; nh];
        let frame = f.frame;
        if no > 0 && nh > 0 {
            // 1. Keep previous correspondences that are still valid.
            for (i, &o) in f.gt_ids.iter().enumerate() {
                let Some(&hprev) = self.m.get(&o) else { continue };
                let Some(j) = (0..nh).find(|&j| !h_masked[j] && f.pred_ids[j] == hprev) else { continue };
                if let Some(d) = f.distance(i, j) {
                    o_masked[i] = true;
                    h_masked[j] = true;
                    self.push(frame, MotEventKind::Match, Some(o), Some(hprev), Some(d));
                    self.last_match.insert(o, frame);
                    self.hyp_history.insert(hprev, frame);
                }
            }
            // 2. Minimum-distance assignment of the rest.
            let costs =
                CostMatrix::from_fn(no, nh, |i, j| if o_masked[i] || h_masked[j] { None } else { f.distance(i, j) });
            for p in min_cost_assignment(&costs) {
                let (o, h, d) = (f.gt_ids[p.row], f.pred_ids[p.col], p.cost);
                let is_switch = self.m.get(&o).is_some_and(|&prev| prev != h);
                if is_switch && !self.hyp_history.contains_key(&h) {
                    self.push(frame, MotEventKind::Ascend, Some(o), Some(h), Some(d));
                }
                let is_transfer = self.res_m.get(&h).is_some_and(|&prev| prev != o);
                if is_transfer {
                    if !self.last_match.contains_key(&o) {
                        self.push(frame, MotEventKind::Migrate, Some(o), Some(h), Some(d));
                    }
                    self.push(frame, MotEventKind::Transfer, Some(o), Some(h), Some(d));
                }
                self.hyp_history.insert(h, frame);
                self.last_match.insert(o, frame);
                let kind = if is_switch { MotEventKind::Switch } else { MotEventKind::Match };
                self.push(frame, kind, Some(o), Some(h), Some(d));
                o_masked[p.row] = true;
                h_masked[p.col] = true;
                self.m.insert(o, h);
                self.res_m.insert(h, o);
            }
        }
        for i in (0..no).filter(|&i| !o_masked[i]) {
            self.push(frame, MotEventKind::Miss, Some(f.gt_ids[i]), None, None);
        }
        for j in (0..nh).filter(|&j| !h_masked[j]) {
            self.push(frame, MotEventKind::FalsePositive, None, Some(f.pred_ids[j]), None);
        }
    }

    fn push(
        &mut self,
        frame: i64,
        kind: MotEventKind,
        gt_id: Option<u64>,
        pred_id: Option<u64>,
        distance: Option<f64>,
    ) {
        self.events.push(MotEvent { frame, kind, gt_id, pred_id, distance });
    }

    /// The events so far, in motmetrics' order.
    pub fn events(&self) -> &[MotEvent] {
        &self.events
    }

    /// Distances of the matches (MATCH and SWITCH events).
    pub fn matched_distances(&self) -> impl Iterator<Item = f64> + '_ {
        self.events
            .iter()
            .filter(|e| matches!(e.kind, MotEventKind::Match | MotEventKind::Switch))
            .filter_map(|e| e.distance)
    }

    /// motmetrics' metrics over everything accumulated.
    pub fn metrics(&self) -> MotMetrics {
        use MotEventKind as K;
        let count = |k: K| self.events.iter().filter(|e| e.kind == k).count() as u64;
        let (num_matches, num_switches, num_misses, num_fp) =
            (count(K::Match), count(K::Switch), count(K::Miss), count(K::FalsePositive));
        let core = |e: &&MotEvent| matches!(e.kind, K::Match | K::Switch | K::Miss | K::FalsePositive);
        // Per object: appearances, tracked appearances, fragmentation.
        #[derive(Default)]
        struct Obj {
            frequency: u64,
            tracked: u64,
            seen_tracked: bool,
            in_miss_run: bool,
            fragments: u64,
        }
        let mut objects: BTreeMap<u64, Obj> = BTreeMap::new();
        let mut num_predictions = 0;
        let mut distance_sum = 0.0;
        for e in self.events.iter().filter(core) {
            if e.pred_id.is_some() {
                num_predictions += 1;
            }
            if let Some(d) = e.distance {
                distance_sum += d;
            }
            let Some(o) = e.gt_id else { continue };
            let obj = objects.entry(o).or_default();
            obj.frequency += 1;
            if e.kind == K::Miss {
                if obj.seen_tracked {
                    obj.in_miss_run = true;
                }
            } else {
                obj.tracked += 1;
                if obj.in_miss_run {
                    obj.fragments += 1;
                }
                obj.in_miss_run = false;
                obj.seen_tracked = true;
            }
        }
        let ratios: Vec<f64> = objects.values().map(|o| o.tracked as f64 / o.frequency as f64).collect();
        let num_objects: u64 = objects.values().map(|o| o.frequency).sum();
        let num_detections = num_matches + num_switches;
        let ids = id_measures(&self.id_counts);
        let (idtp, idfp, idfn) = (ids.idtp as f64, ids.idfp as f64, ids.idfn as f64);
        MotMetrics {
            num_frames: self.frames,
            num_matches,
            num_switches,
            num_transfer: count(K::Transfer),
            num_ascend: count(K::Ascend),
            num_migrate: count(K::Migrate),
            num_false_positives: num_fp,
            num_misses,
            num_detections,
            num_objects,
            num_predictions,
            num_unique_objects: objects.len() as u64,
            mostly_tracked: ratios.iter().filter(|&&r| r >= 0.8).count() as u64,
            partially_tracked: ratios.iter().filter(|&&r| (0.2..0.8).contains(&r)).count() as u64,
            mostly_lost: ratios.iter().filter(|&&r| r < 0.2).count() as u64,
            num_fragmentations: objects.values().map(|o| o.fragments).sum(),
            motp: quiet_divide(distance_sum, num_detections as f64),
            mota: 1.0 - quiet_divide((num_misses + num_switches + num_fp) as f64, num_objects as f64),
            precision: quiet_divide(num_detections as f64, (num_fp + num_detections) as f64),
            recall: quiet_divide(num_detections as f64, num_objects as f64),
            idfp,
            idfn,
            idtp,
            idp: quiet_divide(idtp, idtp + idfp),
            idr: quiet_divide(idtp, idtp + idfn),
            idf1: quiet_divide(2.0 * idtp, (num_objects + num_predictions) as f64),
        }
    }

    /// Per gt id, the (frame, matched prediction) of every appearance, `None` when missed.
    pub fn gt_histories(&self) -> BTreeMap<u64, Vec<(i64, Option<u64>)>> {
        let mut out: BTreeMap<u64, Vec<(i64, Option<u64>)>> = BTreeMap::new();
        for e in &self.events {
            let Some(o) = e.gt_id else { continue };
            match e.kind {
                MotEventKind::Match | MotEventKind::Switch => out.entry(o).or_default().push((e.frame, e.pred_id)),
                MotEventKind::Miss => out.entry(o).or_default().push((e.frame, None)),
                _ => {}
            }
        }
        out
    }

    /// Identity metrics of what was accumulated, in motmetrics' convention.
    pub fn identity(&self) -> IdentityMetrics {
        let m = self.metrics();
        IdentityMetrics {
            idtp: m.idtp as u64,
            idfp: m.idfp as u64,
            idfn: m.idfn as u64,
            idp: m.idp,
            idr: m.idr,
            idf1: m.idf1,
        }
    }
}

/// TrackEval's CLEAR metrics (its `CLEAR` class with THRESHOLD 0.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct TrackEvalClear {
    pub MOTA: f64,
    /// Mean similarity of the matches (IoU for boxes).
    pub MOTP: f64,
    pub MODA: f64,
    pub CLR_Re: f64,
    pub CLR_Pr: f64,
    pub MTR: f64,
    pub PTR: f64,
    pub MLR: f64,
    pub sMOTA: f64,
    pub CLR_F1: f64,
    pub FP_per_frame: f64,
    pub MOTAL: f64,
    pub MOTP_sum: f64,
    pub CLR_TP: u64,
    pub CLR_FN: u64,
    pub CLR_FP: u64,
    pub IDSW: u64,
    /// Tracked ratio > 0.8.
    pub MT: u64,
    pub PT: u64,
    pub ML: u64,
    pub Frag: u64,
    pub CLR_Frames: u64,
}

const EPS: f64 = f64::EPSILON;

/// TrackEval's `CLEAR.eval_sequence` followed by its final fields (as `combine_sequences`
/// computes them, so an empty input gives the same numbers as a combined run).
pub fn trackeval_clear(seq: &SimilaritySequence) -> TrackEvalClear {
    let threshold = 0.5;
    let n_gt = seq.num_gt_ids;
    let (mut tp, mut fn_, mut fp, mut idsw, mut motp_sum) = (0u64, 0u64, 0u64, 0u64, 0.0f64);
    let mut gt_id_count = vec![0u64; n_gt];
    let mut gt_matched = vec![0u64; n_gt];
    let mut gt_frag = vec![0u64; n_gt];
    let mut prev_tracker: Vec<Option<usize>> = vec![None; n_gt];
    let mut prev_timestep: Vec<Option<usize>> = vec![None; n_gt];
    let (mut mt, mut pt, mut ml, mut frag) = (0u64, 0u64, 0u64, 0u64);
    let gt_dets = seq.num_gt_dets();
    let pred_dets = seq.num_pred_dets();
    if pred_dets == 0 {
        fn_ = gt_dets as u64;
        ml = n_gt as u64;
    } else if gt_dets == 0 {
        fp = pred_dets as u64;
    } else {
        for f in &seq.frames {
            let (ng, np) = (f.gt_ids.len(), f.pred_ids.len());
            if ng == 0 {
                fp += np as u64;
                continue;
            }
            if np == 0 {
                fn_ += ng as u64;
                for &g in &f.gt_ids {
                    gt_id_count[g] += 1;
                }
                continue;
            }
            let score = |i: usize, j: usize| {
                let s = f.similarity(i, j);
                if s < threshold - EPS {
                    0.0
                } else {
                    let same = prev_timestep[f.gt_ids[i]] == Some(f.pred_ids[j]);
                    1000.0 * if same { 1.0 } else { 0.0 } + s
                }
            };
            let costs = CostMatrix::from_fn(ng, np, |i, j| Some(-score(i, j)));
            let matches: Vec<(usize, usize)> =
                min_cost_assignment(&costs).into_iter().filter(|p| -p.cost > EPS).map(|p| (p.row, p.col)).collect();
            for &(i, j) in &matches {
                let (g, t) = (f.gt_ids[i], f.pred_ids[j]);
                if prev_tracker[g].is_some_and(|prev| prev != t) {
                    idsw += 1;
                }
            }
            for &g in &f.gt_ids {
                gt_id_count[g] += 1;
            }
            let not_previously: Vec<bool> = prev_timestep.iter().map(|p| p.is_none()).collect();
            for p in prev_timestep.iter_mut() {
                *p = None;
            }
            for &(i, j) in &matches {
                let (g, t) = (f.gt_ids[i], f.pred_ids[j]);
                gt_matched[g] += 1;
                prev_tracker[g] = Some(t);
                prev_timestep[g] = Some(t);
                motp_sum += f.similarity(i, j);
            }
            for g in 0..n_gt {
                if not_previously[g] && prev_timestep[g].is_some() {
                    gt_frag[g] += 1;
                }
            }
            tp += matches.len() as u64;
            fn_ += (ng - matches.len()) as u64;
            fp += (np - matches.len()) as u64;
        }
        for g in 0..n_gt {
            if gt_id_count[g] == 0 {
                continue;
            }
            let ratio = gt_matched[g] as f64 / gt_id_count[g] as f64;
            if ratio > 0.8 {
                mt += 1;
            } else if ratio >= 0.2 {
                pt += 1;
            }
        }
        ml = n_gt as u64 - mt - pt;
        frag = gt_frag.iter().filter(|&&c| c > 0).map(|c| c - 1).sum();
    }
    let frames = seq.frames.len() as u64;
    let (tpf, fnf, fpf, idswf) = (tp as f64, fn_ as f64, fp as f64, idsw as f64);
    let num_gt_ids = (mt + ml + pt) as f64;
    let safe_log_idsw = if idsw > 0 { idswf.log10() } else { idswf };
    TrackEvalClear {
        MOTA: (tpf - fpf - idswf) / (tpf + fnf).max(1.0),
        MOTP: motp_sum / tpf.max(1.0),
        MODA: (tpf - fpf) / (tpf + fnf).max(1.0),
        CLR_Re: tpf / (tpf + fnf).max(1.0),
        CLR_Pr: tpf / (tpf + fpf).max(1.0),
        MTR: mt as f64 / num_gt_ids.max(1.0),
        PTR: pt as f64 / num_gt_ids.max(1.0),
        MLR: ml as f64 / num_gt_ids.max(1.0),
        sMOTA: (motp_sum - fpf - idswf) / (tpf + fnf).max(1.0),
        CLR_F1: tpf / (tpf + 0.5 * fnf + 0.5 * fpf).max(1.0),
        FP_per_frame: fpf / (frames as f64).max(1.0),
        MOTAL: (tpf - fpf - safe_log_idsw) / (tpf + fnf).max(1.0),
        MOTP_sum: motp_sum,
        CLR_TP: tp,
        CLR_FN: fn_,
        CLR_FP: fp,
        IDSW: idsw,
        MT: mt,
        PT: pt,
        ML: ml,
        Frag: frag,
        CLR_Frames: frames,
    }
}
