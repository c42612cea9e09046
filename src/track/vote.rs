//! Identity vote: the run's trajectories are relinked where most of several other tracking
//! passes over the same detections say a bird goes on.
//!
//! A tracker decides each close encounter of two birds once, from the frames before it; a pass
//! run backwards in time decides it from the frames after it, and passes with slightly
//! different settings decide it from slightly different points. They fail at different
//! encounters. With `tracking.identity_vote` a run tracks its detections again in
//! [`vote_variants`] (forwards and backwards, on box centres) and then:
//! 1. at every frame each reference point (the run's own trajectories) is paired with the
//!    nearest point of each voter within `identity_vote_match_m` (greedily, nearest first);
//! 2. each reference trajectory is cut into *tracklets* wherever the voters' track ids paired
//!    with it change;
//! 3. every tracklet's successor gets one vote from each voter — the next tracklet, starting
//!    within `identity_vote_window_frames` after it ends, that is paired with the same voter
//!    track — and one from the reference (its own next tracklet, which wins ties);
//! 4. links are taken greedily, most votes first, each tracklet with one successor and one
//!    predecessor (a link other than the reference's own only with at least
//!    `identity_vote_min_share` of all the votes, voters and reference; by default any); tracklets a relink left without a successor and a predecessor are paired
//!    nearest first within `identity_vote_fallback_m`; a relink that jumps over the rest of
//!    its own track (the same bird's tail, then another track of it) keeps that tail in
//!    between;
//! 5. chains of linked tracklets are the new trajectories (gaps bridged by cubic Hermite
//!    interpolation, as gap closing bridges them), and those with fewer than `min_track_hits`
//!    observations are dropped.
//!
//! Only identities change: every point written is one of the reference's. Each change is listed
//! for review as a `vote_relink` ID-switch candidate (score 2 − the share of the voices for it:
//! a relink few passes asked for ranks worst).

use super::gap_closing::GapLink;
use super::switches::{IdSwitchCandidate, SwitchKind};
use super::{PointSource, TrackPoint, Trajectory};
use crate::config::TrackingConfig;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// The run's points as the vote pairs them with each pass's: positions (as `f32`) in trajectory
/// order, and per frame the indices of the points at it. Built once; each pass is paired with it
/// as soon as it finishes ([`Self::pair`]), so only the paired ids are kept, not the passes'
/// points (4 bytes a point per pass).
#[derive(Debug, Clone, Default)]
pub struct VoteReference {
    positions: Vec<Point3<f32>>,
    first_frame: i64,
    frames: Vec<Vec<u32>>,
    match_m: f32,
}

/// One pass's vote on the run's points: per point of the reference (in trajectory order), 0 for
/// none or 1 + the index of the pass track paired with it within `identity_vote_match_m`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VoterLabels(Vec<u32>);

impl VoterLabels {
    fn get(&self, point: usize) -> u32 {
        self.0.get(point).copied().unwrap_or(0)
    }
}

/// Points per frame from a first frame: (index, position) at each frame.
type ByFrame<T> = (i64, Vec<Vec<(T, Point3<f32>)>>);

/// Per frame of `trajectories` (frames mapped by `frame_of`): (index, position) of each point in
/// trajectory order; the index is `index_of` (trajectory, point).
fn points_by_frame<T: Copy>(
    trajectories: &[Trajectory],
    frame_of: impl Fn(i64) -> i64,
    index_of: impl Fn(usize, usize) -> T,
) -> ByFrame<T> {
    let frames = trajectories.iter().flat_map(|t| t.points.iter().map(|p| frame_of(p.frame)));
    let (Some(lo), Some(hi)) = (frames.clone().min(), frames.max()) else { return (0, Vec::new()) };
    let mut out = vec![Vec::new(); (hi - lo + 1) as usize];
    for (ti, t) in trajectories.iter().enumerate() {
        for (pi, p) in t.points.iter().enumerate() {
            out[(frame_of(p.frame) - lo) as usize].push((index_of(ti, pi), p.position_m.cast::<f32>()));
        }
    }
    (lo, out)
}

impl VoteReference {
    /// The points of the run's `trajectories`, to be paired within `match_m` metres.
    pub fn new(trajectories: &[Trajectory], match_m: f64) -> Self {
        let offsets = point_offsets(trajectories);
        let (first_frame, by_frame) = points_by_frame(trajectories, |f| f, |ti, pi| (offsets[ti] + pi) as u32);
        let mut positions = vec![Point3::origin(); offsets.last().copied().unwrap_or(0)];
        let frames = by_frame
            .into_iter()
            .map(|here| {
                here.into_iter()
                    .map(|(g, q)| {
                        positions[g as usize] = q;
                        g
                    })
                    .collect()
            })
            .collect();
        Self { positions, first_frame, frames, match_m: match_m as f32 }
    }

    /// Pairs a pass's `trajectories` (frames mapped to the run's by `frame_of`, e.g. a backward
    /// pass's frames back) with the reference: at every frame, nearest first, each point with at
    /// most one.
    pub fn pair(&self, trajectories: &[Trajectory], frame_of: impl Fn(i64) -> i64) -> VoterLabels {
        let mut labels = vec![0u32; self.positions.len()];
        // Each pass track's label: 1 + its index among the distinct track ids.
        let mut ids: HashMap<u64, u32> = HashMap::new();
        let dense: Vec<u32> = trajectories
            .iter()
            .map(|t| {
                let next = ids.len() as u32 + 1;
                *ids.entry(t.track_id).or_insert(next)
            })
            .collect();
        let (lo, theirs_by_frame) = points_by_frame(trajectories, frame_of, |ti, _| dense[ti]);
        let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
        for (i, here) in self.frames.iter().enumerate() {
            let at = self.first_frame + i as i64 - lo;
            let Some(theirs) = usize::try_from(at).ok().and_then(|at| theirs_by_frame.get(at)) else { continue };
            pairs.clear();
            for (k, &g) in here.iter().enumerate() {
                let q = self.positions[g as usize];
                for (j, (_, p)) in theirs.iter().enumerate() {
                    let d = (p - q).norm();
                    if d <= self.match_m {
                        pairs.push((d, k, j));
                    }
                }
            }
            pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
            let (mut used_ref, mut used_voter) = (vec![false; here.len()], vec![false; theirs.len()]);
            for &(_, k, j) in &pairs {
                if used_ref[k] || used_voter[j] {
                    continue;
                }
                used_ref[k] = true;
                used_voter[j] = true;
                labels[here[k] as usize] = theirs[j].0;
            }
        }
        VoterLabels(labels)
    }
}

/// Where each trajectory's points begin in the flattened order (one more entry: the total).
fn point_offsets(trajectories: &[Trajectory]) -> Vec<usize> {
    let mut offsets = Vec::with_capacity(trajectories.len() + 1);
    offsets.push(0);
    for t in trajectories {
        offsets.push(offsets.last().copied().unwrap_or(0) + t.points.len());
    }
    offsets
}

/// What the vote did (`summary.json`, `tracking.vote`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VoteSummary {
    /// Voter passes.
    pub voters: usize,
    /// Tracklets the reference trajectories were cut into.
    pub tracklets: usize,
    /// Links that differ from the reference's own (its identity changes there).
    pub relinks: usize,
    /// Tracklets joined by the fallback pairing.
    pub fallback_links: usize,
    /// Tails of a track kept between a relinked tracklet and its new successor.
    pub kept_tails: usize,
    /// Trajectories dropped for having fewer than `min_track_hits` observations.
    pub dropped_short: usize,
}

/// A reference trajectory's frames `first..=last` in a new trajectory: (old track id, first, last).
type Piece = (u64, i64, i64);

#[derive(Debug, Clone)]
struct Tracklet {
    /// Index of its reference trajectory, and its first and last point there.
    traj: usize,
    first: usize,
    last: usize,
    /// The voters' labels paired with it ([`VoterLabels`]: 0 none).
    labels: Vec<u32>,
}

/// Relinks `reference` (trajectories with consecutive frames, as a run writes them) by the
/// votes of `voters` (each paired with `reference` by [`VoteReference::pair`]); `links` are the
/// gap links gap closing made on `reference`. See [`Relinked`].
pub fn relink(
    reference: Vec<Trajectory>,
    links: Vec<GapLink>,
    voters: &[VoterLabels],
    cfg: &TrackingConfig,
    fps: f64,
) -> Relinked {
    let window = cfg.identity_vote_window_frames as i64;
    // 1.–2. Tracklets: runs of equal voter labels along each reference trajectory.
    let offsets = point_offsets(&reference);
    let mut tracklets: Vec<Tracklet> = Vec::new();
    let mut own_next: HashMap<usize, usize> = HashMap::new();
    for (ti, t) in reference.iter().enumerate() {
        let mut previous: Option<usize> = None;
        for pi in 0..t.points.len() {
            let g = offsets[ti] + pi;
            let point_labels = voters.iter().map(|v| v.get(g));
            if let Some(c) = previous.filter(|&c| tracklets[c].labels.iter().copied().eq(point_labels.clone())) {
                tracklets[c].last = pi;
                continue;
            }
            tracklets.push(Tracklet { traj: ti, first: pi, last: pi, labels: point_labels.collect() });
            let id = tracklets.len() - 1;
            if let Some(c) = previous {
                own_next.insert(c, id);
            }
            previous = Some(id);
        }
    }
    let start = |i: usize, tl: &[Tracklet]| reference[tl[i].traj].points[tl[i].first].frame;
    let end = |i: usize, tl: &[Tracklet]| reference[tl[i].traj].points[tl[i].last].frame;
    // 3. Votes: (successor → count), the reference's own successor marked.
    let mut index: Vec<HashMap<u32, Vec<(i64, usize)>>> = vec![HashMap::new(); voters.len()];
    for (i, t) in tracklets.iter().enumerate() {
        for (r, &l) in t.labels.iter().enumerate() {
            if l != 0 {
                index[r].entry(l).or_default().push((start(i, &tracklets), i));
            }
        }
    }
    for per_voter in &mut index {
        per_voter.values_mut().for_each(|v| v.sort_unstable());
    }
    let mut votes: HashMap<(usize, usize), u32> = HashMap::new();
    for (i, t) in tracklets.iter().enumerate() {
        if let Some(&n) = own_next.get(&i) {
            *votes.entry((i, n)).or_default() += 1;
        }
        let e = end(i, &tracklets);
        for (r, l) in t.labels.iter().enumerate() {
            let Some(list) = (*l != 0).then(|| index[r].get(l)).flatten() else { continue };
            let at = list.partition_point(|&(s, _)| s <= e);
            let Some(&(s, mut v)) = list.get(at) else { continue };
            if s - e > window {
                continue;
            }
            // A later piece of the same trajectory: the reference's own way there.
            if tracklets[v].traj == t.traj {
                match own_next.get(&i) {
                    Some(&n) => v = n,
                    None => continue,
                }
            }
            *votes.entry((i, v)).or_default() += 1;
        }
    }
    // 4. Links, most votes first (the reference's own first among equals).
    let mut edges: Vec<(u32, bool, usize, usize)> =
        votes.iter().map(|(&(u, v), &c)| (c, own_next.get(&u) == Some(&v), u, v)).collect();
    edges.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(b.1.cmp(&a.1)).then(a.2.cmp(&b.2)).then(a.3.cmp(&b.3)));
    let mut succ: HashMap<usize, usize> = HashMap::new();
    let mut pred: HashMap<usize, usize> = HashMap::new();
    // A link other than the reference's own needs this many of all the voices (voters + run).
    let min_votes = (cfg.identity_vote_min_share * (voters.len() + 1) as f64).ceil() as u32;
    for (count, own, u, v) in edges {
        if succ.contains_key(&u) || pred.contains_key(&v) || (!own && count < min_votes) {
            continue;
        }
        succ.insert(u, v);
        pred.insert(v, u);
    }
    let mut summary = VoteSummary { voters: voters.len(), tracklets: tracklets.len(), ..VoteSummary::default() };
    // Fallback: tracklets a relink left without successor / predecessor, nearest first.
    let own_prev: HashMap<usize, usize> = own_next.iter().map(|(&u, &v)| (v, u)).collect();
    let mut free_u: Vec<usize> = own_next.keys().copied().filter(|u| !succ.contains_key(u)).collect();
    let mut free_v: Vec<usize> = own_prev.keys().copied().filter(|v| !pred.contains_key(v)).collect();
    free_u.sort_unstable();
    free_v.sort_unstable();
    let point = |i: usize, last: bool, tl: &[Tracklet]| {
        reference[tl[i].traj].points[if last { tl[i].last } else { tl[i].first }].position_m
    };
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for &u in &free_u {
        for &v in &free_v {
            let gap = start(v, &tracklets) - end(u, &tracklets);
            if gap > 0 && gap <= window {
                let d = (point(v, false, &tracklets) - point(u, true, &tracklets)).norm();
                if d <= cfg.identity_vote_fallback_m {
                    candidates.push((d, u, v));
                }
            }
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    for (_, u, v) in candidates {
        if succ.contains_key(&u) || pred.contains_key(&v) {
            continue;
        }
        succ.insert(u, v);
        pred.insert(v, u);
        summary.fallback_links += 1;
    }
    // A relink u → v (v on another trajectory) that left u's own next tracklet w without a
    // predecessor: w's chain goes between u and v when it starts before v (cut where v starts).
    let mut relinked: Vec<usize> = succ.keys().copied().collect();
    relinked.sort_unstable();
    for u in relinked {
        let v = succ[&u];
        let Some(&w) = own_next.get(&u) else { continue };
        if w == v || pred.contains_key(&w) || tracklets[v].traj == tracklets[u].traj {
            continue;
        }
        // Every link goes to a piece that starts after its source ends, so the chain ends.
        let (mut e, sv) = (w, start(v, &tracklets));
        let mut fits = start(w, &tracklets) < sv;
        while let Some(&n) = succ.get(&e) {
            e = n;
            fits &= start(n, &tracklets) < sv;
        }
        if !fits {
            continue;
        }
        // Cut e where v starts (a trajectory's points are consecutive frames; e starts before v).
        tracklets[e].last -= (end(e, &tracklets) - sv + 1).max(0) as usize;
        pred.remove(&v);
        succ.insert(u, w);
        pred.insert(w, u);
        succ.insert(e, v);
        pred.insert(v, e);
        // The link to v is the one voted for u (for review below).
        if let Some(&c) = votes.get(&(u, v)) {
            votes.insert((e, v), c);
        }
        summary.kept_tails += 1;
    }
    summary.relinks = succ.iter().filter(|(u, v)| own_next.get(u) != Some(v)).count();
    // 5. Chains → trajectories.
    let mut heads: Vec<usize> = (0..tracklets.len()).filter(|i| !pred.contains_key(i)).collect();
    heads.sort_by_key(|&i| (start(i, &tracklets), tracklets[i].traj));
    // Each new trajectory with its pieces.
    let mut out: Vec<(Trajectory, Vec<Piece>)> = Vec::new();
    for head in heads {
        let mut points: Vec<TrackPoint> = Vec::new();
        let mut pieces = Vec::new();
        let mut at = Some(head);
        while let Some(i) = at {
            let t = &tracklets[i];
            let piece = &reference[t.traj].points[t.first..=t.last];
            if let (Some(a), Some(b)) = (points.last(), piece.first()) {
                let bridge = bridge_points(a, b, fps);
                points.extend(bridge);
            }
            points.extend(piece.iter().cloned());
            pieces.push((reference[t.traj].track_id, start(i, &tracklets), end(i, &tracklets)));
            at = succ.get(&i).copied();
        }
        let trajectory = Trajectory { track_id: 0, points };
        if trajectory.hits() < cfg.min_track_hits as usize {
            summary.dropped_short += 1;
            continue;
        }
        out.push((trajectory, pieces));
    }
    out.sort_by_key(|(t, _)| (t.first_frame(), t.last_frame()));
    let mut holder: HashMap<u64, Vec<(i64, i64, u64)>> = HashMap::new();
    for (i, (t, pieces)) in out.iter_mut().enumerate() {
        t.track_id = i as u64 + 1;
        for &(old, a, b) in pieces.iter() {
            holder.entry(old).or_default().push((a, b, t.track_id));
        }
    }
    let new_id = |old: u64, frame: i64| {
        holder.get(&old)?.iter().find(|&&(a, b, _)| (a..=b).contains(&frame)).map(|&(_, _, id)| id)
    };
    let links = links
        .into_iter()
        .filter_map(|mut l| {
            let id = new_id(l.track_id, l.end_frame)?;
            (new_id(l.track_id, l.start_frame)? == id).then(|| {
                l.track_id = id;
                l
            })
        })
        .collect();
    // Every place the vote changed an identity, for review: the trajectory that now goes on into
    // the relinked piece, and the one that holds what the run had gone on into.
    let voices = voters.len() as f64 + 1.0;
    let old_id = |i: usize, tl: &[Tracklet]| reference[tl[i].traj].track_id;
    let mut candidates: Vec<IdSwitchCandidate> = succ
        .iter()
        .filter(|(u, v)| own_next.get(u) != Some(v))
        .filter_map(|(&u, &v)| {
            let frame = start(v, &tracklets);
            let track_a = new_id(old_id(v, &tracklets), frame)?;
            let track_b = own_next
                .get(&u)
                .and_then(|&w| new_id(old_id(w, &tracklets), start(w, &tracklets)))
                .filter(|&b| b != track_a);
            let share = votes.get(&(u, v)).copied().unwrap_or(0) as f64 / voices;
            Some(IdSwitchCandidate {
                frame,
                track_a,
                track_b,
                kind: SwitchKind::VoteRelink,
                score: 2.0 - share,
                event: 0,
            })
        })
        .collect();
    candidates.sort_by(|a, b| a.frame.cmp(&b.frame).then(a.track_a.cmp(&b.track_a)));
    Relinked { trajectories: out.into_iter().map(|(t, _)| t).collect(), links, summary, candidates }
}

/// What [`relink`] made.
#[derive(Debug, Clone)]
pub struct Relinked {
    /// The new trajectories, numbered 1, 2, … in order of first frame.
    pub trajectories: Vec<Trajectory>,
    /// The gap links whose two sides stayed in one trajectory, renumbered.
    pub links: Vec<GapLink>,
    pub summary: VoteSummary,
    /// One `vote_relink` candidate per identity the vote changed, in frame order (not grouped
    /// into events).
    pub candidates: Vec<IdSwitchCandidate>,
}

/// The points bridging the frames strictly between `a` and `b` (none when they are adjacent).
pub(super) fn bridge_points(a: &TrackPoint, b: &TrackPoint, fps: f64) -> Vec<TrackPoint> {
    let (f0, f1) = (a.frame, b.frame);
    let span_secs = (f1 - f0) as f64 / fps;
    (f0 + 1..f1)
        .map(|frame| {
            let u = (frame - f0) as f64 / (f1 - f0) as f64;
            let (position_m, velocity_m_per_s) = super::gap_closing::hermite(
                &a.position_m,
                &a.velocity_m_per_s,
                &b.position_m,
                &b.velocity_m_per_s,
                span_secs,
                u,
            );
            TrackPoint {
                frame,
                position_m,
                velocity_m_per_s,
                n_views: 0,
                reproj_px: None,
                source: PointSource::Bridged,
                observed: Vec::new(),
            }
        })
        .collect()
}

/// One voter pass of the identity vote: its settings and its direction in time.
#[derive(Debug, Clone, PartialEq)]
pub struct VoteVariant {
    /// What it changes, for messages.
    pub label: &'static str,
    /// Whether it tracks the frames last to first.
    pub backward: bool,
    pub params: crate::config::EngineConfig,
}

/// The identity vote's eleven passes for a run with `params`: the run's settings backwards in
/// time, and five small changes to them (`robust_update_chi2_3d` 4,
/// `triangulation.max_view_residual_px` 10, `pixel_std_px` 8, `jerk_psd_m2_per_s5` 2000,
/// `position_std_m` 0.025 — each within the noise of the defaults on its own, see README
/// *Tracking*) forwards and backwards; all on box centres
/// (`matching.box_centre_association`). The run itself is the twelfth voice. The changes were
/// chosen for failing at different encounters, not for being better.
pub fn vote_variants(params: &crate::config::EngineConfig) -> Vec<VoteVariant> {
    let mut base = params.clone();
    base.matching.box_centre_association = true;
    base.tracking.identity_vote = false;
    let changed = |f: &dyn Fn(&mut crate::config::EngineConfig)| {
        let mut p = base.clone();
        f(&mut p);
        p
    };
    let settings: [(&'static str, crate::config::EngineConfig); 6] = [
        ("defaults", base.clone()),
        ("robust_update_chi2_3d 4", changed(&|p| p.tracking.robust_update_chi2_3d = 4.0)),
        ("max_view_residual_px 10", changed(&|p| p.triangulation.max_view_residual_px = 10.0)),
        ("pixel_std_px 8", changed(&|p| p.tracking.pixel_std_px = 8.0)),
        ("jerk_psd_m2_per_s5 2000", changed(&|p| p.tracking.jerk_psd_m2_per_s5 = 2000.0)),
        ("position_std_m 0.025", changed(&|p| p.tracking.position_std_m = 0.025)),
    ];
    settings
        .into_iter()
        .flat_map(|(label, params)| {
            [false, true].map(|backward| VoteVariant { label, backward, params: params.clone() })
        })
        .filter(|v| v.backward || v.label != "defaults")
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// Bird A flies along x at 1 m/s, bird B the other way 0.2 m beside it; they pass at frame 50.
    fn bird(which: usize, frame: i64) -> Point3<f64> {
        let t = frame as f64 / 30.0;
        match which {
            0 => Point3::new(-1.6667 + t, 0.0, 1.0),
            _ => Point3::new(1.6667 - t, 0.2, 1.0),
        }
    }

    fn point(frame: i64, position_m: Point3<f64>) -> TrackPoint {
        TrackPoint {
            frame,
            position_m,
            velocity_m_per_s: Vector3::zeros(),
            n_views: 3,
            reproj_px: Some(1.0),
            source: PointSource::Triangulated,
            observed: Vec::new(),
        }
    }

    /// A trajectory following `birds[k]` over `frames[k]`, one after the other.
    fn trajectory(track_id: u64, pieces: &[(usize, std::ops::Range<i64>)]) -> Trajectory {
        let points = pieces.iter().flat_map(|(b, r)| r.clone().map(move |f| point(f, bird(*b, f)))).collect();
        Trajectory { track_id, points }
    }

    /// The two birds with their identities exchanged at frame 50.
    fn swapped(first_id: u64) -> Vec<Trajectory> {
        vec![trajectory(first_id, &[(0, 0..50), (1, 50..100)]), trajectory(first_id + 1, &[(1, 0..50), (0, 50..100)])]
    }

    fn right(first_id: u64) -> Vec<Trajectory> {
        vec![trajectory(first_id, &[(0, 0..100)]), trajectory(first_id + 1, &[(1, 0..100)])]
    }

    /// Each pass paired with `reference` as a run pairs it (frames as they are).
    fn paired(reference: &[Trajectory], passes: &[Vec<Trajectory>]) -> Vec<VoterLabels> {
        let r = VoteReference::new(reference, TrackingConfig::default().identity_vote_match_m);
        passes.iter().map(|t| r.pair(t, |f| f)).collect()
    }

    /// Which bird each output trajectory follows at each frame (0 or 1), per trajectory.
    fn birds_followed(out: &[Trajectory]) -> Vec<Vec<usize>> {
        out.iter()
            .map(|t| {
                let mut b: Vec<usize> =
                    t.points.iter().map(|p| usize::from((p.position_m - bird(1, p.frame)).norm() < 1e-9)).collect();
                b.dedup();
                b
            })
            .collect()
    }

    #[test]
    fn a_swap_most_passes_disagree_with_is_undone() {
        // Three passes against the run and one pass with it.
        let voters = paired(&swapped(1), &[right(7), right(20), swapped(30), right(40)]);
        let cfg = TrackingConfig::default();
        let Relinked { trajectories: out, links, summary, candidates } =
            relink(swapped(1), Vec::new(), &voters, &cfg, 30.0);
        assert!(links.is_empty());
        // Both changes listed for review at the crossing, each naming both trajectories; three
        // of the five voices asked for each: score 2 − 3/5.
        assert_eq!(candidates.len(), 2);
        for c in &candidates {
            assert_eq!((c.frame, c.kind, c.track_b.is_some()), (50, SwitchKind::VoteRelink, true));
            assert!((c.score - (2.0 - 3.0 / 5.0)).abs() < 1e-12, "{}", c.score);
        }
        assert_eq!(out.len(), 2);
        // Each trajectory now follows one bird from first to last frame.
        assert_eq!(birds_followed(&out), vec![vec![0], vec![1]]);
        assert!(out.iter().all(|t| t.first_frame() == 0 && t.last_frame() == 99 && t.points.len() == 100));
        assert_eq!(summary.relinks, 2);
        assert_eq!(summary.voters, 4);
        assert_eq!(summary.tracklets, 4);
    }

    #[test]
    fn the_run_keeps_its_identities_where_the_passes_are_split_evenly() {
        // Two passes say swapped (the run one of them), two say not: the run's way wins the tie.
        let voters = paired(&swapped(1), &[right(7), right(9), swapped(30)]);
        let cfg = TrackingConfig::default();
        let r = relink(swapped(1), Vec::new(), &voters, &cfg, 30.0);
        assert_eq!(birds_followed(&r.trajectories), vec![vec![0, 1], vec![1, 0]]);
        assert_eq!(r.summary.relinks, 0);
        assert!(r.candidates.is_empty());
        // And a run that is right stays right when one pass of three is wrong.
        let voters = paired(&right(1), &[right(7), swapped(30), right(40)]);
        let out = relink(right(1), Vec::new(), &voters, &cfg, 30.0).trajectories;
        assert_eq!(birds_followed(&out), vec![vec![0], vec![1]]);
    }

    #[test]
    fn a_backward_pass_votes_once_its_frames_are_mapped_back() {
        // A backward pass tracked frame f as frame 99 − f (the right identities).
        let backward: Vec<Trajectory> = right(7)
            .into_iter()
            .map(|mut t| {
                t.points.reverse();
                for p in &mut t.points {
                    p.frame = 99 - p.frame;
                }
                t
            })
            .collect();
        let r = VoteReference::new(&swapped(1), TrackingConfig::default().identity_vote_match_m);
        let mut voters = vec![r.pair(&backward, |f| 99 - f); 3];
        voters.push(r.pair(&swapped(30), |f| f));
        assert_eq!(voters[0].0.iter().filter(|&&l| l != 0).count(), 200);
        // Unmapped, the backward pass pairs with nothing but the frames where the birds cross.
        assert!(r.pair(&backward, |f| f).0.iter().filter(|&&l| l != 0).count() < 20);
        let out = relink(swapped(1), Vec::new(), &voters, &TrackingConfig::default(), 30.0).trajectories;
        assert_eq!(birds_followed(&out), vec![vec![0], vec![1]]);
    }

    #[test]
    fn each_pass_point_pairs_with_the_nearest_run_point_within_the_distance_once() {
        let t = |id: u64, x: f64| Trajectory { track_id: id, points: vec![point(0, Point3::new(x, 0.0, 1.0))] };
        // Run points at x = 0 and 0.03; pass points at 0.02 (nearer the second) and 0.5.
        let reference = vec![t(1, 0.0), t(2, 0.03)];
        let r = VoteReference::new(&reference, 0.05);
        let labels = r.pair(&[t(70, 0.5), t(71, 0.02)], |f| f);
        assert_eq!(labels, VoterLabels(vec![0, 2]));
        // Two pass points within reach: each run point takes the nearer, one each.
        let labels = r.pair(&[t(8, 0.035), t(9, -0.01)], |f| f);
        assert_eq!(labels, VoterLabels(vec![2, 1]));
        // A pass track id seen twice is one label.
        let labels = r.pair(&[t(5, 0.0), t(5, 0.03)], |f| f);
        assert_eq!(labels, VoterLabels(vec![1, 1]));
    }

    #[test]
    fn a_track_broken_in_two_is_joined_across_its_gap_and_the_gap_bridged() {
        // The run lost bird A for frames 40..45 and found it again as a new track.
        let reference =
            vec![trajectory(1, &[(0, 0..40)]), trajectory(2, &[(0, 45..100)]), trajectory(3, &[(1, 0..100)])];
        let link = GapLink {
            track_id: 3,
            end_frame: 10,
            start_frame: 12,
            gap_secs: 0.05,
            mahalanobis_sq: 1.0,
            implied_speed_m_per_s: 1.0,
        };
        let voters = paired(&reference, &[right(7), right(9)]);
        let Relinked { trajectories: out, links, summary, candidates } =
            relink(reference, vec![link], &voters, &TrackingConfig::default(), 30.0);
        // The join is listed: at the second piece's first frame, with no other trajectory (the
        // run had not gone on from the first piece); both passes and not the run asked for it.
        assert_eq!(candidates.len(), 1);
        assert_eq!((candidates[0].frame, candidates[0].track_a, candidates[0].track_b), (45, 1, None));
        assert!((candidates[0].score - (2.0 - 2.0 / 3.0)).abs() < 1e-12);
        assert_eq!(out.len(), 2);
        let a = &out[0];
        assert_eq!((a.first_frame(), a.last_frame(), a.points.len()), (0, 99, 100));
        assert!(a.points.windows(2).all(|w| w[1].frame == w[0].frame + 1));
        let bridged: Vec<i64> = a.points.iter().filter(|p| p.source == PointSource::Bridged).map(|p| p.frame).collect();
        assert_eq!(bridged, (40..45).collect::<Vec<_>>());
        // Bridged between two points on a straight line at constant speed: on the line.
        for p in a.points.iter().filter(|p| p.source == PointSource::Bridged) {
            assert!((p.position_m - bird(0, p.frame)).norm() < 0.05, "{:?}", p.position_m);
        }
        assert_eq!(summary.relinks, 1);
        // The gap link of track 3 belongs to its new trajectory, number 2.
        assert_eq!(links.len(), 1);
        assert_eq!(links[0].track_id, 2);
    }
}
