//! Offline encounter resolution: where two tracks come close, the forward tracker decides who is
//! who from the frames up to then; offline, the frames after the encounter are known too, so
//! each encounter is decided again with both sides.
//!
//! An *encounter* is a run of frames (gaps of up to `encounter_merge_gap_frames` bridged) where
//! two tracks are within `encounter_distance_m`. Around it, each track has a *before* window
//! (its triangulated points in the `encounter_window_frames` frames before the run) and an
//! *after* window (those after the run). For a pairing of a before window with an after window
//! the cost is the negative log likelihood of the after window given the before window under
//! the tracker's own motion model (the perched + constant-acceleration IMM, [`ImmFilter`]): a
//! filter runs over the before points, predicts through the encounter and scores every after
//! point by its predictive likelihood before taking it; the same is done backwards in time
//! (the model is time-symmetric), and the two sums are added. "Keep" pairs each track's windows
//! with its own, "swap" pairs them across; when keep costs more than swap by over
//! `encounter_swap_margin`, the two tracks exchange everything after the frame of closest
//! approach. Encounters are decided in time order, each on the identities the earlier ones left.
//!
//! Windows use triangulated points only (a single-view point is uncertain along its ray, a
//! coasted or bridged one is no observation). An encounter is left alone when either track lacks
//! `ENCOUNTER_MIN_POINTS` points in either window (it starts or ends inside).

use super::imm::{ImmFilter, ModeModels};
use super::{point_at, PointSource, TrackPoint, Trajectory};
use crate::config::TrackingConfig;
use serde::{Deserialize, Serialize};

/// Fewest triangulated points a window needs to decide an encounter.
pub const ENCOUNTER_MIN_POINTS: usize = 3;

/// One encounter and what was decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EncounterDecision {
    /// The frame of closest approach (a swap exchanges the frames after it).
    pub frame: i64,
    /// First and last frame of the run within `encounter_distance_m`.
    pub first_frame: i64,
    pub last_frame: i64,
    /// Indices of the two trajectories in the slice given to [`resolve_encounters`].
    pub track_a: usize,
    pub track_b: usize,
    /// Closest distance, metres.
    pub min_distance_m: f64,
    /// Negative log likelihoods (×2) of keeping and of swapping the identities.
    pub keep_cost: f64,
    pub swap_cost: f64,
    pub swapped: bool,
}

/// An encounter found on the trajectories as the tracker left them.
#[derive(Debug, Clone)]
struct Encounter {
    closest_frame: i64,
    first_frame: i64,
    last_frame: i64,
    a: usize,
    b: usize,
    min_distance_m: f64,
}

/// Every encounter of every pair, in order of closest approach.
fn find_encounters(trajectories: &[Trajectory], distance_m: f64, merge_gap_frames: i64) -> Vec<Encounter> {
    let mut out = Vec::new();
    for a in 0..trajectories.len() {
        for b in a + 1..trajectories.len() {
            let (ta, tb) = (&trajectories[a], &trajectories[b]);
            let (Some(fa), Some(fb)) = (ta.points.first(), tb.points.first()) else { continue };
            let first = fa.frame.max(fb.frame);
            let last = ta.last_frame().min(tb.last_frame());
            let mut current: Option<Encounter> = None;
            for frame in first..=last {
                let (Some(pa), Some(pb)) = (point_at(&ta.points, frame), point_at(&tb.points, frame)) else { continue };
                let d = (pa.position_m - pb.position_m).norm();
                if d >= distance_m {
                    continue;
                }
                match current.as_mut() {
                    Some(e) if frame - e.last_frame <= merge_gap_frames + 1 => {
                        e.last_frame = frame;
                        if d < e.min_distance_m {
                            e.min_distance_m = d;
                            e.closest_frame = frame;
                        }
                    }
                    _ => {
                        out.extend(current.take());
                        current = Some(Encounter {
                            closest_frame: frame,
                            first_frame: frame,
                            last_frame: frame,
                            a,
                            b,
                            min_distance_m: d,
                        });
                    }
                }
            }
            out.extend(current);
        }
    }
    out.sort_by_key(|e| (e.closest_frame, e.a, e.b));
    out
}

/// The triangulated points of `t` from `first` to `last` (inclusive).
fn window(t: &Trajectory, first: i64, last: i64) -> Vec<&TrackPoint> {
    t.points.iter().filter(|p| p.frame >= first && p.frame <= last && p.source == PointSource::Triangulated).collect()
}

/// The motion model and noise a hypothesis is scored with.
struct Scorer<'a> {
    cfg: &'a TrackingConfig,
    models: ModeModels,
    decay: f64,
}

impl Scorer<'_> {
    /// Negative log likelihood (×2) of a sequence of points (increasing frames) under the motion
    /// model: a filter starts at the first point and scores every later one by its predictive
    /// likelihood before taking it; `None` when a point cannot be taken.
    fn sequence<'p>(&self, points: impl IntoIterator<Item = &'p TrackPoint>) -> Option<f64> {
        let cfg = self.cfg;
        let mut points = points.into_iter();
        let first = points.next()?;
        let mut filter = ImmFilter::new(
            &first.position_m,
            cfg.position_std_m,
            cfg.initial_velocity_std_m_per_s,
            cfg.initial_acceleration_std_m_per_s2,
            &self.models,
        );
        let mut frame = first.frame;
        let mut cost = 0.0;
        for p in points {
            let mut observed_last = true;
            while frame < p.frame {
                if !observed_last {
                    filter.damp_acceleration(self.decay);
                }
                filter.predict(&self.models);
                frame += 1;
                observed_last = false;
            }
            cost += filter.innovation_3d(&p.position_m, cfg.position_std_m)?.cost();
            if !filter.update_3d(&p.position_m, cfg.position_std_m) {
                return None;
            }
        }
        Some(cost)
    }
}

/// Most cut frames tried per encounter (spread evenly over it).
const MAX_CUTS: i64 = 60;

/// Exchanges everything after `frame` between trajectories `a` and `b`.
fn swap_after(trajectories: &mut [Trajectory], a: usize, b: usize, frame: i64) {
    let split = |t: &mut Trajectory| {
        let at = t.points.partition_point(|p| p.frame <= frame);
        t.points.split_off(at)
    };
    let tail_a = split(&mut trajectories[a]);
    let tail_b = split(&mut trajectories[b]);
    trajectories[a].points.extend(tail_b);
    trajectories[b].points.extend(tail_a);
}

/// Decides every encounter again with the frames on both sides and swaps identities where the
/// swap explains the motion better; returns every decision (in time order). Does nothing when
/// `encounter_distance_m` is 0.
pub fn resolve_encounters(trajectories: &mut [Trajectory], cfg: &TrackingConfig, fps: f64) -> Vec<EncounterDecision> {
    if cfg.encounter_distance_m <= 0.0 || trajectories.len() < 2 {
        return Vec::new();
    }
    let dt = 1.0 / fps;
    let scorer = Scorer {
        cfg,
        models: ModeModels::from_config(
            cfg,
            fps,
            if cfg.encounter_jerk_psd_m2_per_s5 > 0.0 {
                cfg.encounter_jerk_psd_m2_per_s5
            } else {
                cfg.jerk_psd_m2_per_s5
            },
        ),
        decay: (-dt / cfg.coast_acceleration_decay_secs).exp(),
    };
    let w = cfg.encounter_window_frames as i64;
    let mut encounters = find_encounters(trajectories, cfg.encounter_distance_m, cfg.encounter_merge_gap_frames as i64);
    let mut decisions = Vec::new();
    for k in 0..encounters.len() {
        let e = encounters[k].clone();
        let span = |t: usize| window(&trajectories[t], e.first_frame - w, e.last_frame + w);
        let (a, b) = (span(e.a), span(e.b));
        let enough = |pts: &[&TrackPoint]| {
            pts.iter().filter(|p| p.frame < e.first_frame).count() >= ENCOUNTER_MIN_POINTS
                && pts.iter().filter(|p| p.frame > e.last_frame).count() >= ENCOUNTER_MIN_POINTS
        };
        if !enough(&a) || !enough(&b) {
            continue;
        }
        let (Some(aa), Some(bb)) = (scorer.sequence(a.iter().copied()), scorer.sequence(b.iter().copied())) else {
            continue;
        };
        let keep_cost = aa + bb;
        // Swapping after `cut`: a's points up to it, then b's, and the other way round.
        let spliced = |x: &[&TrackPoint], y: &[&TrackPoint], cut: i64| {
            let head = x.iter().take_while(|p| p.frame <= cut).copied();
            let tail = y.iter().skip_while(|p| p.frame <= cut).copied();
            scorer.sequence(head.chain(tail))
        };
        let (first_cut, last_cut) = (e.first_frame - 1, e.last_frame);
        let step = ((last_cut - first_cut) / MAX_CUTS).max(1);
        let mut best: Option<(f64, i64)> = None;
        let mut cut = first_cut;
        while cut <= last_cut {
            if let (Some(ab), Some(ba)) = (spliced(&a, &b, cut), spliced(&b, &a, cut)) {
                if best.is_none_or(|(c, _)| ab + ba < c) {
                    best = Some((ab + ba, cut));
                }
            }
            cut += step;
        }
        let Some((swap_cost, best_cut)) = best else { continue };
        let e = Encounter { closest_frame: best_cut, ..e };
        let swapped = keep_cost - swap_cost > cfg.encounter_swap_margin;
        if swapped {
            swap_after(trajectories, e.a, e.b, e.closest_frame);
            for later in encounters[k + 1..].iter_mut().filter(|l| l.closest_frame > e.closest_frame) {
                for id in [&mut later.a, &mut later.b] {
                    if *id == e.a {
                        *id = e.b;
                    } else if *id == e.b {
                        *id = e.a;
                    }
                }
            }
        }
        decisions.push(EncounterDecision {
            frame: e.closest_frame,
            first_frame: e.first_frame,
            last_frame: e.last_frame,
            track_a: e.a,
            track_b: e.b,
            min_distance_m: e.min_distance_m,
            keep_cost,
            swap_cost,
            swapped,
        });
    }
    decisions
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::rng::Rng;
    use nalgebra::{Point3, Vector3};

    const FPS: f64 = 30.0;

    /// Bird A flies along x, bird B along y (5 cm higher), both at 3 m/s, crossing at frame 30;
    /// each point carries seeded noise of ±5 mm per axis.
    fn crossing_paths(rng: &mut Rng) -> [Vec<TrackPoint>; 2] {
        let point = |rng: &mut Rng, f: i64, p: Point3<f64>, v: Vector3<f64>| TrackPoint {
            frame: f,
            position_m: p + Vector3::new(rng.range(-0.005, 0.005), rng.range(-0.005, 0.005), rng.range(-0.005, 0.005)),
            velocity_m_per_s: v,
            n_views: 3,
            reproj_px: Some(1.0),
            source: PointSource::Triangulated,
            observed: Vec::new(),
        };
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for f in 0..60 {
            let s = 3.0 * (f - 30) as f64 / FPS;
            a.push(point(rng, f, Point3::new(1.0 + s, 2.0, 1.5), Vector3::new(3.0, 0.0, 0.0)));
            b.push(point(rng, f, Point3::new(1.0, 2.0 + s, 1.55), Vector3::new(0.0, 3.0, 0.0)));
        }
        [a, b]
    }

    fn config() -> TrackingConfig {
        TrackingConfig { encounter_distance_m: 0.3, encounter_swap_margin: 20.0, ..Default::default() }
    }

    /// Whether every point of `t` lies within 2 cm of the matching frame of `truth`.
    fn follows(t: &Trajectory, truth: &[TrackPoint]) -> bool {
        t.points.iter().all(|p| {
            truth.iter().find(|q| q.frame == p.frame).is_some_and(|q| (q.position_m - p.position_m).norm() < 0.02)
        })
    }

    #[test]
    fn tracks_swapped_at_a_crossing_get_their_birds_back() {
        let [a, b] = crossing_paths(&mut Rng::new(7));
        // The forward tracker swapped them at the crossing.
        let splice = |x: &[TrackPoint], y: &[TrackPoint]| Trajectory {
            track_id: 0,
            points: x.iter().filter(|p| p.frame <= 30).chain(y.iter().filter(|p| p.frame > 30)).cloned().collect(),
        };
        let mut tracks = vec![splice(&a, &b), splice(&b, &a)];
        assert!(!follows(&tracks[0], &a));
        let decisions = resolve_encounters(&mut tracks, &config(), FPS);
        assert_eq!(decisions.len(), 1, "{decisions:?}");
        assert!(decisions[0].swapped && decisions[0].keep_cost > decisions[0].swap_cost + 20.0, "{decisions:?}");
        assert!(follows(&tracks[0], &a) && follows(&tracks[1], &b), "{decisions:?}");
        assert_eq!(tracks[0].points.len(), 60);
    }

    #[test]
    fn a_true_crossing_is_left_alone() {
        let [a, b] = crossing_paths(&mut Rng::new(8));
        let mut tracks =
            vec![Trajectory { track_id: 0, points: a.clone() }, Trajectory { track_id: 1, points: b.clone() }];
        let decisions = resolve_encounters(&mut tracks, &config(), FPS);
        assert_eq!(decisions.len(), 1);
        assert!(!decisions[0].swapped && decisions[0].swap_cost > decisions[0].keep_cost + 20.0, "{decisions:?}");
        assert!(follows(&tracks[0], &a) && follows(&tracks[1], &b));
        // Disabled, nothing is looked at.
        let off = TrackingConfig { encounter_distance_m: 0.0, ..config() };
        assert!(resolve_encounters(&mut tracks, &off, FPS).is_empty());
    }
}
