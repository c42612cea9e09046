//! Offline gap closing: a track lost for longer than it may coast comes back as a new fragment;
//! fragment ends are linked to later fragment starts by one global minimum-cost assignment (not
//! greedily), then the gap is bridged by cubic Hermite interpolation.
//!
//! A link from the end of fragment *i* (last update at frame `e`, filter `(p_i, v_i)`) to the
//! start of fragment *j* (first frame `s > e`, filter at its confirmation `(p_j, v_j)`, Δ seconds
//! after `e`) is allowed when
//! - the gap `s − e` is at most `gap_close_max_secs`,
//! - the straight-line speed needed, |p_j(s) − p_i(e)| / ((s − e)/fps), is at most
//!   `gap_close_max_speed_m_per_s`, and
//! - the two extrapolations to the middle of the gap agree: r = (p_j − v_j Δ/2) − (p_i + v_i Δ/2)
//!   has r ᵀ Σ⁻¹ r ≤ `gap_close_gate_chi2`, with Σ = P_i,pos + P_j,pos + (Δ/2)² (P_i,vel + P_j,vel)
//!   + 2 (σ_a (Δ/2)² / 2)² I, σ_a = `initial_acceleration_std_m_per_s2` (unknown manoeuvres).
//!
//! Its cost is the negative log likelihood r ᵀ Σ⁻¹ r + ln det Σ.
//!
//! A fragment *i* that goes on after *j* starts (by at most `gap_close_max_overlap_frames`:
//! a track that lost its bird, pulled along by stray single-view rays or a neighbour's boxes
//! while a new track already follows the bird) is linked from its last triangulated point
//! before `s` instead, when that point is at most `max_coast_frames` before `s` (`e` is its
//! frame, `(p_i, v_i)` its position and velocity, the covariance that of the last filter); the
//! link drops *i*'s frames from `e + 1` on.

use super::assignment::{min_cost_assignment, CostMatrix};
use super::kalman::Kalman3d;
use super::spill::{PointSpill, Spilled};
use super::{PointSource, TrackPoint, Trajectory};
use crate::config::TrackingConfig;
use crate::Result;
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// A confirmed track as the online tracker ended it.
#[derive(Debug, Clone, PartialEq)]
pub struct Fragment {
    pub fragment_id: u64,
    /// Its first points, in the tracker's spill (none when it kept them in memory).
    pub spilled: Spilled,
    /// Consecutive frames (after the spilled ones), ending with an update.
    pub points: Vec<TrackPoint>,
    pub hits: u32,
    /// The filter after its last update.
    pub end_filter: Kalman3d,
    /// The frame of confirmation and the filter then.
    pub start_frame_filter: (i64, Kalman3d),
}

/// One link made by gap closing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GapLink {
    /// The final track it belongs to.
    pub track_id: u64,
    /// Last frame before the gap.
    pub end_frame: i64,
    /// First frame after the gap.
    pub start_frame: i64,
    pub gap_secs: f64,
    pub mahalanobis_sq: f64,
    pub implied_speed_m_per_s: f64,
}

impl Fragment {
    /// Its number of points, spilled and in memory.
    pub fn len(&self) -> usize {
        self.spilled.points + self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Its first point.
    pub fn first_point(&self) -> Option<&TrackPoint> {
        self.spilled.first.as_ref().or(self.points.first())
    }
}

struct Candidate {
    mahalanobis_sq: f64,
    cost: f64,
    speed: f64,
    /// How many of the earlier fragment's points the link keeps (fewer than all when it
    /// overlaps the later fragment).
    kept: usize,
}

fn link_candidate(a: &Fragment, b: &Fragment, cfg: &TrackingConfig, fps: f64) -> Option<Candidate> {
    let start = b.first_point()?;
    let last = a.points.last()?;
    // The end: the last update before `b` starts (all of `a` when it ends before). A spilled
    // fragment keeps enough of its last frames in memory for every end this can choose.
    let kept = if last.frame < start.frame {
        a.len()
    } else {
        if last.frame - start.frame + 1 > cfg.gap_close_max_overlap_frames as i64 {
            return None;
        }
        // Its last triangulated point before `b` starts, at most as long before as a track may
        // coast (from further back an extrapolation is loose enough to meet a neighbour).
        let i = a.points.iter().rposition(|p| p.frame < start.frame && p.source == PointSource::Triangulated)?;
        if start.frame - a.points[i].frame > cfg.max_coast_frames as i64 {
            return None;
        }
        a.spilled.points + i + 1
    };
    let end = &a.points[kept - 1 - a.spilled.points];
    // After an update the filter's position and velocity are the point's; an earlier end keeps
    // the last filter's covariance (an overlapping tail was pulled, not observed better).
    let end_filter = if kept == a.len() {
        a.end_filter.clone()
    } else {
        let mut k = a.end_filter.clone();
        k.state.fixed_rows_mut::<3>(0).copy_from(&end.position_m.coords);
        k.state.fixed_rows_mut::<3>(3).copy_from(&end.velocity_m_per_s);
        k.state.fixed_rows_mut::<3>(6).fill(0.0);
        k
    };
    let gap_secs = (start.frame - end.frame) as f64 / fps;
    if gap_secs > cfg.gap_close_max_secs {
        return None;
    }
    let speed = (start.position_m - end.position_m).norm() / gap_secs;
    if speed > cfg.gap_close_max_speed_m_per_s {
        return None;
    }
    let (conf_frame, conf) = &b.start_frame_filter;
    let half = (*conf_frame - end.frame) as f64 / fps / 2.0;
    let ai = &end_filter;
    let forward = ai.position() + ai.velocity() * half;
    let backward = conf.position() - conf.velocity() * half;
    let r = backward - forward;
    let vel_cov = |k: &Kalman3d| k.covariance.fixed_view::<3, 3>(3, 3).into_owned();
    let acc = cfg.initial_acceleration_std_m_per_s2 * half * half / 2.0;
    let sigma = ai.position_covariance()
        + conf.position_covariance()
        + (vel_cov(ai) + vel_cov(conf)) * half * half
        + Matrix3::identity() * 2.0 * acc * acc;
    let chol = sigma.cholesky()?;
    let d2 = r.dot(&chol.solve(&r));
    let ln_det = sigma.determinant().ln();
    (d2.is_finite() && ln_det.is_finite() && d2 <= cfg.gap_close_gate_chi2).then_some(Candidate {
        mahalanobis_sq: d2,
        cost: d2 + ln_det,
        speed,
        kept,
    })
}

/// Cubic Hermite position and velocity at `u` ∈ [0, 1] over an interval of `t` seconds.
pub(crate) fn hermite(
    p0: &Point3<f64>,
    v0: &Vector3<f64>,
    p1: &Point3<f64>,
    v1: &Vector3<f64>,
    t: f64,
    u: f64,
) -> (Point3<f64>, Vector3<f64>) {
    let (u2, u3) = (u * u, u * u * u);
    let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
    let h10 = u3 - 2.0 * u2 + u;
    let h01 = -2.0 * u3 + 3.0 * u2;
    let h11 = u3 - u2;
    let p = p0.coords * h00 + v0 * (h10 * t) + p1.coords * h01 + v1 * (h11 * t);
    let d00 = 6.0 * u2 - 6.0 * u;
    let d10 = 3.0 * u2 - 4.0 * u + 1.0;
    let d01 = -6.0 * u2 + 6.0 * u;
    let d11 = 3.0 * u2 - 2.0 * u;
    let v = (p0.coords * d00 + p1.coords * d01) / t + v0 * d10 + v1 * d11;
    (Point3::from(p), v)
}

/// Offline smoothing of coasted frames: a coasted prediction drifts with a velocity estimated
/// from noisy points, so a run of coasted frames between two updates is replaced by the cubic
/// Hermite interpolation between the updates around it (source and `n_views` are kept; runs
/// touching single-view updates are left as filtered, a ray pins them better). Frames after the
/// last triangulated point are removed.
pub fn interpolate_unobserved(trajectory: &mut Trajectory, fps: f64) {
    let pts = &mut trajectory.points;
    while pts.last().is_some_and(|p| p.source != PointSource::Triangulated) {
        pts.pop();
    }
    let anchors: Vec<usize> =
        pts.iter().enumerate().filter(|(_, p)| p.source != PointSource::Coasted).map(|(i, _)| i).collect();
    for w in anchors.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a + 1 || pts[a + 1..b].iter().any(|p| p.source != PointSource::Coasted) {
            continue;
        }
        let (p0, v0, f0) = (pts[a].position_m, pts[a].velocity_m_per_s, pts[a].frame);
        let (p1, v1, f1) = (pts[b].position_m, pts[b].velocity_m_per_s, pts[b].frame);
        let span = (f1 - f0) as f64 / fps;
        for p in &mut pts[a + 1..b] {
            let u = (p.frame - f0) as f64 / (f1 - f0) as f64;
            let (pos, vel) = hermite(&p0, &v0, &p1, &v1, span, u);
            p.position_m = pos;
            p.velocity_m_per_s = vel;
        }
    }
}

/// Links fragments into trajectories and hands each to `each` as soon as it is assembled (its
/// spilled points read back from `spill`), numbered 0, 1, … (`track_id`) in the order of their
/// first fragment's start; returns the links made. With `gap_close_max_secs` = 0 every fragment
/// is its own trajectory.
pub fn close_gaps(
    mut fragments: Vec<Fragment>,
    cfg: &TrackingConfig,
    fps: f64,
    spill: &PointSpill,
    mut each: impl FnMut(Trajectory) -> Result<()>,
) -> Result<Vec<GapLink>> {
    fragments.retain(|f| !f.is_empty());
    fragments.sort_by_key(|f| (f.first_point().map(|p| p.frame), f.fragment_id));
    let n = fragments.len();
    let mut next: Vec<Option<(usize, Candidate)>> = (0..n).map(|_| None).collect();
    let mut has_prev = vec![false; n];
    if cfg.gap_close_max_secs > 0.0 && n > 1 {
        let mut cands: Vec<Vec<Option<Candidate>>> = Vec::with_capacity(n);
        for a in &fragments {
            cands.push(fragments.iter().map(|b| link_candidate(a, b, cfg, fps)).collect());
        }
        let costs = CostMatrix::from_fn(n, n, |i, j| cands[i][j].as_ref().map(|c| c.cost));
        for p in min_cost_assignment(&costs) {
            if let Some(c) = cands[p.row][p.col].take() {
                next[p.row] = Some((p.col, c));
                has_prev[p.col] = true;
            }
        }
    }
    let mut next_id = 0u64;
    let mut links = Vec::new();
    let mut used = vec![false; n];
    for head in 0..n {
        if has_prev[head] || used[head] {
            continue;
        }
        let track_id = next_id;
        next_id += 1;
        let mut points: Vec<TrackPoint> = Vec::new();
        let mut cur = head;
        loop {
            used[cur] = true;
            let base = points.len();
            let fragment = &mut fragments[cur];
            spill.read(&fragment.spilled, &mut points)?;
            fragment.spilled = Spilled::default();
            points.append(&mut fragment.points);
            let Some((nxt, cand)) = next[cur].take() else {
                break;
            };
            points.truncate(base + cand.kept);
            let Some(end) = points.last().cloned() else { break };
            let Some(start) = fragments[nxt].first_point() else { break };
            let start_velocity = fragments[nxt].start_frame_filter.1.velocity();
            let span = (start.frame - end.frame) as f64 / fps;
            for f in end.frame + 1..start.frame {
                let u = (f - end.frame) as f64 / (start.frame - end.frame) as f64;
                let (p, v) =
                    hermite(&end.position_m, &end.velocity_m_per_s, &start.position_m, &start_velocity, span, u);
                points.push(TrackPoint {
                    frame: f,
                    position_m: p,
                    velocity_m_per_s: v,
                    n_views: 0,
                    reproj_px: None,
                    source: PointSource::Bridged,
                    observed: Vec::new(),
                });
            }
            links.push(GapLink {
                track_id,
                end_frame: end.frame,
                start_frame: start.frame,
                gap_secs: span,
                mahalanobis_sq: cand.mahalanobis_sq,
                implied_speed_m_per_s: cand.speed,
            });
            cur = nxt;
        }
        each(Trajectory { track_id, points })?;
    }
    Ok(links)
}
