//! Frames where identities may have been swapped, for a person to review worst first.
//!
//! Kinds and scores (higher is more suspicious):
//! - `close_approach`: two tracks come within `switch_close_distance_m` (one candidate per
//!   encounter, at the frame of closest approach). Score: 1 − d_min / `switch_close_distance_m`
//!   (0…1), + 0.5 when either track was coasting or bridged during the encounter.
//! - `crossing`: an encounter after which the tracks are on the other side of each other (the
//!   separation vector at its end points against the one at its start). Score: 1 + the
//!   close-approach score.
//! - `speed_jump`: a track moves faster than `max_plausible_speed_m_per_s` between two
//!   consecutive rows. Score: 1 + speed / `max_plausible_speed_m_per_s`.
//! - `gap_link`: gap closing joined two fragments here. Score: the link's Mahalanobis² divided by
//!   its gate (0…1), + 0.5 per second of gap.
//! - `track_start` / `track_end`: a track begins after the first frame of the run or ends before
//!   its last — where one bird's identity may have passed to another track. Score 0.5, + 0.5 when
//!   another track ends (for a start) or starts (for an end) within one second.
//! - `reacquired`: a track is triangulated again after at least `switch_weak_evidence_frames`
//!   consecutive rows on at most one view (coasted, bridged or single-view): while the evidence
//!   was that weak it may have drifted onto another bird, or another bird may be what it took up.
//!   At the first triangulated row after the stretch. Score: 0.1 per row of the stretch, at most
//!   1.5.
//! - `vote_relink`: the identity vote (`tracking.identity_vote`, [`super::vote`]) gave a piece of
//!   a track another identity than the run had: at the piece's first frame, the trajectory that
//!   now holds it and the one that holds what the run had continued into. Score: 2 − the share
//!   of the twelve voices that asked for the link (1…2; 2 for a piece joined by the fallback
//!   pairing, which no pass voted for).
//!
//! **Review events.** One identity change usually raises several candidates: a close approach
//! and a crossing of the same two tracks, the `reacquired` of one of them a few frames later, a
//! speed jump on three consecutive rows. [`group_into_events`] puts candidates that concern the
//! same tracks within `switch_event_window_frames` of each other into one *event* (in frame
//! order, a candidate joins an event whose last candidate is at most that many frames earlier
//! and that shares a track with it, unless both name two tracks and the pairs differ). An event
//! scores as its worst candidate; events are numbered worst first (`event` column, 1 = worst) and
//! the app's review steps through events, not rows. Candidates read from a run written before
//! events existed have event 0: each is then an event of its own.

use super::gap_closing::GapLink;
use super::{PointSource, Trajectory};
use crate::config::TrackingConfig;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SwitchKind {
    CloseApproach,
    Crossing,
    SpeedJump,
    GapLink,
    TrackStart,
    TrackEnd,
    Reacquired,
    VoteRelink,
}

impl SwitchKind {
    /// Every kind, in the order the module documentation lists them.
    pub const ALL: [SwitchKind; 8] = [
        SwitchKind::CloseApproach,
        SwitchKind::Crossing,
        SwitchKind::SpeedJump,
        SwitchKind::GapLink,
        SwitchKind::TrackStart,
        SwitchKind::TrackEnd,
        SwitchKind::Reacquired,
        SwitchKind::VoteRelink,
    ];

    /// What a candidate of this kind means, in a sentence (the review's help).
    pub fn description(self) -> &'static str {
        match self {
            SwitchKind::CloseApproach => "two tracks came within tracking.switch_close_distance_m: they may have exchanged birds",
            SwitchKind::Crossing => "two tracks came close and left on the other side of each other",
            SwitchKind::SpeedJump => "a track moved faster between two rows than tracking.max_plausible_speed_m_per_s",
            SwitchKind::GapLink => "gap closing joined two track fragments across a gap here",
            SwitchKind::TrackStart => "a track begins after the run's first frame: it may carry a bird another track lost",
            SwitchKind::TrackEnd => "a track ends before the run's last frame: its bird may go on in another track",
            SwitchKind::Reacquired => {
                "a track is triangulated again after rows on at most one view: it may have drifted onto another bird"
            }
            SwitchKind::VoteRelink => {
                "the identity vote gave this piece of a track another identity than the run had (score: 2 − the share of the 12 voices, run and passes, for it)"
            }
        }
    }

    /// The kind as `id_switch_candidates.csv` writes it.
    pub fn name(self) -> &'static str {
        match self {
            SwitchKind::CloseApproach => "close_approach",
            SwitchKind::Crossing => "crossing",
            SwitchKind::SpeedJump => "speed_jump",
            SwitchKind::GapLink => "gap_link",
            SwitchKind::TrackStart => "track_start",
            SwitchKind::TrackEnd => "track_end",
            SwitchKind::Reacquired => "reacquired",
            SwitchKind::VoteRelink => "vote_relink",
        }
    }
}

/// One row of `id_switch_candidates.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdSwitchCandidate {
    pub frame: i64,
    pub track_a: u64,
    /// The other track of a two-track event.
    pub track_b: Option<u64>,
    pub kind: SwitchKind,
    pub score: f64,
    /// The review event the candidate belongs to (1 = the worst event; 0: not grouped, a run
    /// written before events existed).
    #[serde(default)]
    pub event: u64,
}

struct Encounter {
    start_separation: Vector3<f64>,
    last_separation: Vector3<f64>,
    min_distance: f64,
    min_frame: i64,
    uncertain: bool,
    last_frame: i64,
}

/// Every candidate, worst first (ties: earlier frame first).
pub fn find_candidates(
    trajectories: &[Trajectory],
    links: &[GapLink],
    cfg: &TrackingConfig,
    fps: f64,
) -> Vec<IdSwitchCandidate> {
    let mut out = Vec::new();
    let close = cfg.switch_close_distance_m;

    // Points by frame.
    let mut by_frame: BTreeMap<i64, Vec<(u64, &super::TrackPoint)>> = BTreeMap::new();
    for t in trajectories {
        for p in &t.points {
            by_frame.entry(p.frame).or_default().push((t.track_id, p));
        }
    }
    let mut open: HashMap<(u64, u64), Encounter> = HashMap::new();
    let emit = |(a, b): (u64, u64), e: &Encounter, out: &mut Vec<IdSwitchCandidate>| {
        let proximity = (1.0 - e.min_distance / close).clamp(0.0, 1.0) + if e.uncertain { 0.5 } else { 0.0 };
        let crossed = e.start_separation.dot(&e.last_separation) < 0.0;
        out.push(IdSwitchCandidate {
            frame: e.min_frame,
            track_a: a,
            track_b: Some(b),
            kind: if crossed { SwitchKind::Crossing } else { SwitchKind::CloseApproach },
            score: if crossed { 1.0 + proximity } else { proximity },
            event: 0,
        });
    };
    for (&frame, points) in &by_frame {
        for i in 0..points.len() {
            for j in i + 1..points.len() {
                let (mut a, mut pa) = points[i];
                let (mut b, mut pb) = points[j];
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                    std::mem::swap(&mut pa, &mut pb);
                }
                let sep = pb.position_m - pa.position_m;
                let d = sep.norm();
                if d >= close {
                    continue;
                }
                let uncertain = |p: &super::TrackPoint| matches!(p.source, PointSource::Coasted | PointSource::Bridged);
                let e = open.entry((a, b)).or_insert(Encounter {
                    start_separation: sep,
                    last_separation: sep,
                    min_distance: d,
                    min_frame: frame,
                    uncertain: false,
                    last_frame: frame,
                });
                e.last_separation = sep;
                e.last_frame = frame;
                e.uncertain |= uncertain(pa) || uncertain(pb);
                if d < e.min_distance {
                    e.min_distance = d;
                    e.min_frame = frame;
                }
            }
        }
        let ended: Vec<(u64, u64)> = open.iter().filter(|(_, e)| e.last_frame < frame).map(|(k, _)| *k).collect();
        for k in ended {
            if let Some(e) = open.remove(&k) {
                emit(k, &e, &mut out);
            }
        }
    }
    let mut rest: Vec<_> = open.into_iter().collect();
    rest.sort_by_key(|(k, _)| *k);
    for (k, e) in rest {
        emit(k, &e, &mut out);
    }

    for t in trajectories {
        for w in t.points.windows(2) {
            let dt = (w[1].frame - w[0].frame) as f64 / fps;
            let speed = (w[1].position_m - w[0].position_m).norm() / dt;
            if speed > cfg.max_plausible_speed_m_per_s {
                out.push(IdSwitchCandidate {
                    frame: w[1].frame,
                    track_a: t.track_id,
                    track_b: None,
                    kind: SwitchKind::SpeedJump,
                    score: 1.0 + speed / cfg.max_plausible_speed_m_per_s,
                    event: 0,
                });
            }
        }
    }
    let weak_min = cfg.switch_weak_evidence_frames as usize;
    if weak_min > 0 {
        for t in trajectories {
            let mut weak = 0usize;
            for p in &t.points {
                if p.n_views <= 1 {
                    weak += 1;
                    continue;
                }
                if weak >= weak_min && p.source == PointSource::Triangulated {
                    out.push(IdSwitchCandidate {
                        frame: p.frame,
                        track_a: t.track_id,
                        track_b: None,
                        kind: SwitchKind::Reacquired,
                        score: (0.1 * weak as f64).min(1.5),
                        event: 0,
                    });
                }
                weak = 0;
            }
        }
    }
    for l in links {
        out.push(IdSwitchCandidate {
            frame: l.start_frame,
            track_a: l.track_id,
            track_b: None,
            kind: SwitchKind::GapLink,
            score: (l.mahalanobis_sq / cfg.gap_close_gate_chi2).clamp(0.0, 1.0) + 0.5 * l.gap_secs,
            event: 0,
        });
    }
    let first = trajectories.iter().map(|t| t.first_frame()).min().unwrap_or(0);
    let last = trajectories.iter().map(|t| t.last_frame()).max().unwrap_or(0);
    let second = fps.round() as i64;
    for t in trajectories {
        if t.first_frame() > first {
            let near = trajectories.iter().any(|o| {
                o.track_id != t.track_id && (o.last_frame() - t.first_frame()).abs() <= second && o.last_frame() < last
            });
            out.push(IdSwitchCandidate {
                frame: t.first_frame(),
                track_a: t.track_id,
                track_b: None,
                kind: SwitchKind::TrackStart,
                score: if near { 1.0 } else { 0.5 },
                event: 0,
            });
        }
        if t.last_frame() < last {
            let near = trajectories.iter().any(|o| {
                o.track_id != t.track_id
                    && (o.first_frame() - t.last_frame()).abs() <= second
                    && o.first_frame() > first
            });
            out.push(IdSwitchCandidate {
                frame: t.last_frame(),
                track_a: t.track_id,
                track_b: None,
                kind: SwitchKind::TrackEnd,
                score: if near { 1.0 } else { 0.5 },
                event: 0,
            });
        }
    }
    sort_worst_first(&mut out);
    out
}

/// Sorts candidates by event (worst first), then decreasing score, then frame, then tracks; with
/// every event 0 (not grouped), by score alone.
pub fn sort_worst_first(c: &mut [IdSwitchCandidate]) {
    c.sort_by(|x, y| {
        x.event
            .cmp(&y.event)
            .then(y.score.total_cmp(&x.score))
            .then(x.frame.cmp(&y.frame))
            .then(x.track_a.cmp(&y.track_a))
            .then(x.track_b.cmp(&y.track_b))
    });
}

/// Groups candidates into review events (see the module docs), numbers the events worst first
/// and sorts the candidates by event. `window_frames` 0 makes every candidate an event of its own.
pub fn group_into_events(candidates: &mut [IdSwitchCandidate], window_frames: u32) {
    struct Open {
        tracks: Vec<u64>,
        last_frame: i64,
        members: Vec<usize>,
        /// The worst member (highest score; the earliest of equal scores), which ranks the event.
        head: usize,
    }
    let window = window_frames as i64;
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by_key(|&i| (candidates[i].frame, candidates[i].track_a, candidates[i].track_b));
    let mut events: Vec<Open> = Vec::new();
    for i in order {
        let c = &candidates[i];
        let tracks: Vec<u64> = [Some(c.track_a), c.track_b].into_iter().flatten().collect();
        let joins = |e: &Open| {
            window > 0
                && c.frame - e.last_frame <= window
                && tracks.iter().any(|t| e.tracks.contains(t))
                && (tracks.len() == 1 || e.tracks.len() == 1 || tracks.iter().all(|t| e.tracks.contains(t)))
        };
        // The most recent event it can join (the others are older or unrelated).
        match events.iter_mut().rev().find(|e| joins(e)) {
            Some(e) => {
                e.last_frame = c.frame;
                for t in tracks {
                    if !e.tracks.contains(&t) {
                        e.tracks.push(t);
                    }
                }
                e.members.push(i);
                // Members come in frame order: a later one leads only with a higher score.
                if c.score.total_cmp(&candidates[e.head].score).is_gt() {
                    e.head = i;
                }
            }
            None => events.push(Open { tracks, last_frame: c.frame, members: vec![i], head: i }),
        }
    }
    // The worst candidate of each event decides its rank.
    let mut ranked: Vec<(usize, &Open)> = events.iter().map(|e| (e.head, e)).collect();
    ranked.sort_by(|(a, _), (b, _)| {
        let (x, y) = (&candidates[*a], &candidates[*b]);
        y.score
            .total_cmp(&x.score)
            .then(x.frame.cmp(&y.frame))
            .then(x.track_a.cmp(&y.track_a))
            .then(x.track_b.cmp(&y.track_b))
    });
    let numbers: Vec<(usize, u64)> = ranked
        .iter()
        .enumerate()
        .flat_map(|(rank, (_, e))| e.members.iter().map(move |&m| (m, rank as u64 + 1)))
        .collect();
    for (m, n) in numbers {
        candidates[m].event = n;
    }
    sort_worst_first(candidates);
}

/// One review event as the app lists it: its worst candidate's frame and tracks, and what the
/// event's candidates say.
#[derive(Debug, Clone, PartialEq)]
pub struct ReviewEvent {
    /// The frame and tracks of the event's worst candidate (where the review jumps).
    pub frame: i64,
    pub track_a: u64,
    pub track_b: Option<u64>,
    pub score: f64,
    /// The kinds of the event's candidates, worst first, each once.
    pub kinds: Vec<SwitchKind>,
    /// How many candidates the event holds, and the frames they span.
    pub candidates: usize,
    pub first_frame: i64,
    pub last_frame: i64,
}

impl ReviewEvent {
    /// The name a reviewed mark keeps for the event.
    pub fn key(&self) -> crate::track::corrections::ReviewedEvent {
        crate::track::corrections::ReviewedEvent { frame: self.frame, track_a: self.track_a, track_b: self.track_b }
    }
}

/// The review events of candidates sorted by [`sort_worst_first`] (worst first); a candidate
/// with event 0 is an event of its own.
pub fn review_events(candidates: &[IdSwitchCandidate]) -> Vec<ReviewEvent> {
    let mut out: Vec<ReviewEvent> = Vec::new();
    let mut last_event = None;
    for c in candidates {
        let same = c.event != 0 && last_event == Some(c.event);
        last_event = Some(c.event);
        match out.last_mut() {
            Some(e) if same => {
                if !e.kinds.contains(&c.kind) {
                    e.kinds.push(c.kind);
                }
                e.candidates += 1;
                e.first_frame = e.first_frame.min(c.frame);
                e.last_frame = e.last_frame.max(c.frame);
            }
            _ => out.push(ReviewEvent {
                frame: c.frame,
                track_a: c.track_a,
                track_b: c.track_b,
                score: c.score,
                kinds: vec![c.kind],
                candidates: 1,
                first_frame: c.frame,
                last_frame: c.frame,
            }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::SwitchKind;

    #[test]
    fn every_kind_is_listed_once_and_named_as_the_csv_writes_it() {
        let names: Vec<&str> = SwitchKind::ALL.iter().map(|k| k.name()).collect();
        let mut unique = names.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "{names:?}");
        for kind in SwitchKind::ALL {
            assert_eq!(serde_json::to_string(&kind).unwrap(), format!("\"{}\"", kind.name()));
            assert!(!kind.description().is_empty());
        }
    }
}
