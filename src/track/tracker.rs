//! The online tracker (one call per frame) and its offline finish (gap closing, ID-switch
//! candidates, summary).
//!
//! Lifecycle: every 3D observation that no track takes (and that is not a second point of a bird
//! already updated this frame) starts a *tentative* track; `confirm_hits` updates confirm it;
//! a tentative track missed more than `tentative_max_misses` times in a row is dropped as
//! clutter. A confirmed track *coasts* (prediction only) through up to `max_coast_frames` missed
//! frames and ends at the next miss; its trailing coasted frames are removed.

use super::assignment::{greedy_assignment, min_cost_assignment, CostMatrix};
use super::gap_closing::{close_gaps, Fragment, GapLink};
use super::imm::{ImmFilter, ModeModels};
use super::kalman::Kalman3d;
use super::spill::{PointSpill, Spilled};
use super::switches::{find_candidates, group_into_events, IdSwitchCandidate, SwitchKind};
use super::vote::{VoteSummary, VoterLabels};
use super::{
    BirdObservation3d, BoxObservation, BoxRef, FrameObservations, Observed, PointSource, SingleViewObservation,
    TrackPoint, Trajectory,
};
use crate::config::TriangulationConfig;
use crate::config::{AssignmentMethod, TrackingConfig};
use crate::eval::paper::ReprojectionStats;
use crate::geometry::triangulation::{point_covariance, triangulate_consensus, Triangulated, ViewObservation};
use crate::geometry::Camera;
use crate::{Error, Result};
use nalgebra::{Matrix3, Point3};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// A track being followed.
#[derive(Debug, Clone)]
struct LiveTrack {
    fragment_id: u64,
    filter: ImmFilter,
    /// Probability that the bird was perched after the last update (how long it may coast).
    perched_at_last_update: f64,
    confirmed: bool,
    hits: u32,
    misses: u32,
    /// Whether an update had at least `confirm_min_views` views.
    well_seen: bool,
    /// Whether the last frame updated the track with a triangulated position.
    last_update_3d: bool,
    /// The last single-view ray that updated the track: (frame, origin, unit direction).
    last_ray: Option<(i64, nalgebra::Point3<f64>, nalgebra::Vector3<f64>)>,
    /// The track's first frame (its first point may be in the spill).
    first_frame: i64,
    /// Its older points, in the spill ([`spill`](super::spill)); `points` follow them.
    spilled: Spilled,
    points: Vec<TrackPoint>,
    /// The filter after the last update (gap closing extrapolates from it).
    last_update: Kalman3d,
    /// The filter when the track was confirmed (gap closing extrapolates back from it).
    at_confirmation: Option<(i64, Kalman3d)>,
}

impl LiveTrack {
    /// Moves all but the last `keep` points to the spill once more than twice as many are in
    /// memory (`keep` 0: never).
    fn spill_old(&mut self, spill: &PointSpill, keep: usize) -> Result<()> {
        if keep == 0 || self.points.len() <= 2 * keep {
            return Ok(());
        }
        let old: Vec<TrackPoint> = self.points.drain(..self.points.len() - keep).collect();
        spill.write(old, &mut self.spilled)
    }

    /// Reads the spilled points back in front of the ones in memory.
    fn unspill(&mut self, spill: &PointSpill) -> Result<()> {
        if self.spilled.segments.is_empty() {
            return Ok(());
        }
        let mut all = Vec::with_capacity(self.spilled.points + self.points.len());
        spill.read(&self.spilled, &mut all)?;
        all.append(&mut self.points);
        self.points = all;
        self.spilled = Spilled::default();
        Ok(())
    }

    /// The ended track as a fragment for gap closing, with all but its last `link_tail` points
    /// in the spill (`link_tail` 0: all in memory).
    fn into_fragment(mut self, spill: &PointSpill, link_tail: usize) -> Result<Fragment> {
        loop {
            while self.points.last().is_some_and(|p| p.source == PointSource::Coasted) {
                self.points.pop();
            }
            // Coasted for longer than the frames kept in memory: the rest is in the spill.
            if !self.points.is_empty() || self.spilled.segments.is_empty() {
                break;
            }
            self.unspill(spill)?;
        }
        if link_tail > 0 && self.points.len() > link_tail {
            let old: Vec<TrackPoint> = self.points.drain(..self.points.len() - link_tail).collect();
            spill.write(old, &mut self.spilled)?;
        }
        let start = self.at_confirmation.unwrap_or_else(|| (self.first_frame, self.last_update.clone()));
        Ok(Fragment {
            fragment_id: self.fragment_id,
            spilled: self.spilled,
            points: self.points,
            hits: self.hits,
            end_filter: self.last_update,
            start_frame_filter: start,
        })
    }
}

/// Counters of one run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingCounts {
    pub frames: u64,
    pub observations_3d: u64,
    pub observations_single_view: u64,
    /// Observations refused because a number in them was NaN or infinite.
    pub rejected_non_finite: u64,
    /// 3D observations that updated a track.
    pub used_3d: u64,
    /// Single-view pixels that updated a track.
    pub used_single_view: u64,
    pub tentative_tracks_started: u64,
    pub tentative_tracks_dropped: u64,
    /// Weakly observed tracks that took over a newly confirmed track of their bird.
    pub hand_overs: u64,
    pub fragments: u64,
    /// Boxes around the predictions of several tracks (merged boxes), used by none.
    pub shared_boxes: u64,
    /// Boxes claimed by a live track or set aside as merged (these included), summed over frames.
    #[serde(default)]
    pub claimed_boxes: u64,
}

/// Statistics of a finished run (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingSummary {
    pub assignment: AssignmentMethod,
    pub fps: f64,
    pub first_frame: Option<i64>,
    pub last_frame: Option<i64>,
    pub counts: TrackingCounts,
    /// Final tracks written.
    pub tracks: usize,
    /// Fragment ends linked to later starts by gap closing.
    pub gap_links: usize,
    /// Tracks dropped after gap closing for having fewer than `min_track_hits` updates.
    pub dropped_short_tracks: usize,
    pub coasted_points: usize,
    pub bridged_points: usize,
    pub mean_track_secs: f64,
    pub longest_track_secs: f64,
    pub id_switch_candidates: usize,
    /// The review events the candidates form (`switch_event_window_frames`).
    #[serde(default)]
    pub id_switch_events: usize,
    /// Mean reprojection error of the triangulated rows written.
    pub reprojection: ReprojectionStats,
    /// What the identity vote did (`tracking.identity_vote`; absent when off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vote: Option<VoteSummary>,
    /// What naming by leg bands did (`tracking.band_identity`; absent when not done).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bands: Option<super::bands::BandSummary>,
}

/// What a run produces.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingResult {
    pub trajectories: Vec<Trajectory>,
    pub links: Vec<GapLink>,
    pub id_switch_candidates: Vec<IdSwitchCandidate>,
    pub summary: TrackingSummary,
}

/// The boxes the live tracks claimed in the first half of a frame ([`Tracker::claim_frame`]),
/// with what that half did to each track; [`Tracker::complete_frame`] takes it back.
#[derive(Debug, Clone)]
pub struct FrameClaims {
    frame: i64,
    claimed: HashSet<BoxRef>,
    updated: Vec<bool>,
    updated_3d: Vec<bool>,
}

impl FrameClaims {
    /// Whether a track claimed camera `camera_index`'s box `box_index` (or it was set aside as a
    /// merged box of several tracks).
    pub fn is_claimed(&self, camera_index: usize, box_index: usize) -> bool {
        self.claimed.contains(&BoxRef { camera_index, box_index })
    }
}

/// The online multi-bird tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackingConfig,
    fps: f64,
    model: ModeModels,
    cameras: Vec<Camera>,
    /// How tracks are triangulated from the boxes they claim.
    triangulation: TriangulationConfig,
    live: Vec<LiveTrack>,
    finished: Vec<Fragment>,
    next_fragment_id: u64,
    /// Where the live tracks' older points and the ended tracks' points wait for the finish.
    spill: PointSpill,
    first_frame: Option<i64>,
    last_frame: Option<i64>,
    counts: TrackingCounts,
}

fn check_config(c: &TrackingConfig, fps: f64) -> Result<()> {
    let positive = [
        ("fps", fps),
        ("tracking.jerk_psd_m2_per_s5", c.jerk_psd_m2_per_s5),
        ("tracking.position_std_m", c.position_std_m),
        ("tracking.pixel_std_px", c.pixel_std_px),
        ("tracking.initial_velocity_std_m_per_s", c.initial_velocity_std_m_per_s),
        ("tracking.initial_acceleration_std_m_per_s2", c.initial_acceleration_std_m_per_s2),
        ("tracking.gate_chi2_3d", c.gate_chi2_3d),
        ("tracking.gate_chi2_2d", c.gate_chi2_2d),
        ("tracking.max_gate_distance_m", c.max_gate_distance_m),
        ("tracking.max_single_view_ray_distance_m", c.max_single_view_ray_distance_m),
        ("tracking.coast_acceleration_decay_secs", c.coast_acceleration_decay_secs),
        ("tracking.gap_close_max_speed_m_per_s", c.gap_close_max_speed_m_per_s),
        ("tracking.gap_close_gate_chi2", c.gap_close_gate_chi2),
        ("tracking.switch_close_distance_m", c.switch_close_distance_m),
        ("tracking.max_plausible_speed_m_per_s", c.max_plausible_speed_m_per_s),
        ("tracking.perched_drift_std_m", c.perched_drift_std_m),
        ("tracking.perched_mean_secs", c.perched_mean_secs),
        ("tracking.moving_mean_secs", c.moving_mean_secs),
        ("tracking.identity_vote_match_m", c.identity_vote_match_m),
        ("tracking.band_cut_distance_m", c.band_cut_distance_m),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!("{name} must be a positive number, not {v}")));
        }
    }
    let non_negative = [
        ("tracking.birth_min_separation_m", c.birth_min_separation_m),
        ("tracking.gap_close_max_secs", c.gap_close_max_secs),
        ("tracking.low_view_cost", c.low_view_cost),
        ("tracking.encounter_distance_m", c.encounter_distance_m),
        ("tracking.encounter_swap_margin", c.encounter_swap_margin),
        ("tracking.encounter_jerk_psd_m2_per_s5", c.encounter_jerk_psd_m2_per_s5),
        ("tracking.triangulated_view_std_px", c.triangulated_view_std_px),
        ("tracking.robust_update_chi2_3d", c.robust_update_chi2_3d),
        ("tracking.robust_neighbour_m", c.robust_neighbour_m),
        ("tracking.identity_vote_fallback_m", c.identity_vote_fallback_m),
        ("tracking.band_min_margin", c.band_min_margin),
        ("tracking.band_camera_cap", c.band_camera_cap),
        ("tracking.band_swap_margin", c.band_swap_margin),
        ("tracking.band_fill_gate_m", c.band_fill_gate_m),
    ];
    for (name, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Usage(format!("{name} must be a number ≥ 0, not {v}")));
        }
    }
    if !(0.0..=1.0).contains(&c.perched_coast_probability) {
        return Err(Error::Usage(format!(
            "tracking.perched_coast_probability must be between 0 and 1, not {}",
            c.perched_coast_probability
        )));
    }
    if !(0.0..=1.0).contains(&c.identity_vote_min_share) {
        return Err(Error::Usage(format!(
            "tracking.identity_vote_min_share must be between 0 and 1, not {}",
            c.identity_vote_min_share
        )));
    }
    if !(c.band_misread_share > 0.0 && c.band_misread_share < 1.0) {
        return Err(Error::Usage(format!(
            "tracking.band_misread_share must be between 0 and 1 (both excluded), not {}",
            c.band_misread_share
        )));
    }
    if c.confirm_hits == 0 {
        return Err(Error::Usage("tracking.confirm_hits must be at least 1".into()));
    }
    Ok(())
}

impl Tracker {
    /// A tracker for frames at `fps`; `cameras` are the project's calibrated cameras, indexed as
    /// the observations' `camera_index`.
    pub fn new(config: &TrackingConfig, fps: f64, cameras: Vec<Camera>) -> Result<Self> {
        check_config(config, fps)?;
        Ok(Self {
            config: config.clone(),
            fps,
            model: ModeModels::from_config(config, fps, config.jerk_psd_m2_per_s5),
            cameras,
            triangulation: TriangulationConfig::default(),
            live: Vec::new(),
            finished: Vec::new(),
            next_fragment_id: 0,
            spill: PointSpill::default(),
            first_frame: None,
            last_frame: None,
            counts: TrackingCounts::default(),
        })
    }

    /// Makes the file that holds the tracks' older points (`tracking.memory_tail_frames`) in
    /// `dir` instead of the system's temporary folder (call before the first frame).
    pub fn with_spill_dir(mut self, dir: impl Into<std::path::PathBuf>) -> Self {
        self.spill = PointSpill::in_dir(dir);
        self
    }

    /// Uses the project's triangulation settings for the boxes tracks claim (the defaults
    /// otherwise).
    pub fn with_triangulation(mut self, config: &TriangulationConfig) -> Self {
        self.triangulation = config.clone();
        self
    }

    /// Stage 0 of a frame: the tracks `rows` claim boxes not yet claimed, camera by camera, by a
    /// global assignment on the reprojection distance of their predictions (gated as single-view
    /// pixels); a track with two or more claims is triangulated from the largest set of them that
    /// agree ([`triangulate_consensus`]; the other views are released, and two views that do not
    /// meet give no point) and updated in 3D when the point passes its 3D gate, otherwise it is
    /// updated with its best pixel. Returns (track, updated in 3D) for the tracks updated.
    fn claim_boxes(
        &mut self,
        frame: i64,
        rows: &[usize],
        boxes: &[&BoxObservation],
        claimed: &mut HashSet<BoxRef>,
    ) -> Vec<(usize, bool)> {
        let cfg = &self.config;
        // Per track: (box, cost) claimed in each camera.
        let mut claims: Vec<Vec<(usize, f64)>> = vec![Vec::new(); rows.len()];
        for (cam_index, camera) in self.cameras.iter().enumerate() {
            let in_cam: Vec<usize> = (0..boxes.len())
                .filter(|&b| boxes[b].source.camera_index == cam_index && !claimed.contains(&boxes[b].source))
                .collect();
            if in_cam.is_empty() || rows.is_empty() {
                continue;
            }
            let (origin, _) = camera.ray_in_world(&boxes[in_cam[0]].pixel);
            // Each track's prediction projected into this camera once, each box's ray once.
            let gates: Vec<_> =
                rows.iter().map(|&t| self.live[t].filter.pixel_gates(camera, cfg.pixel_std_px)).collect();
            let mut directions = vec![None; in_cam.len()];
            let costs = CostMatrix::from_fn(rows.len(), in_cam.len(), |i, k| {
                let track = &self.live[rows[i]];
                let b = boxes[in_cam[k]];
                let inn = track.filter.innovation_gated(gates[i].as_ref()?, &b.pixel)?;
                if inn.mahalanobis_sq > cfg.gate_chi2_2d {
                    return None;
                }
                let direction = *directions[k].get_or_insert_with(|| camera.ray_in_world(&b.pixel).1);
                let to_ray = (track.filter.position() - origin).cross(&direction).norm();
                (to_ray <= cfg.max_single_view_ray_distance_m).then_some(match cfg.assignment {
                    AssignmentMethod::Hungarian => inn.cost(),
                    AssignmentMethod::Greedy => inn.distance,
                })
            });
            let pairs = match cfg.assignment {
                AssignmentMethod::Hungarian => min_cost_assignment(&costs),
                AssignmentMethod::Greedy => greedy_assignment(&costs),
            };
            for p in pairs {
                claims[p.row].push((in_cam[p.col], p.cost));
            }
        }
        let mut outcome = Vec::new();
        let predicted: Vec<Point3<f64>> = self.live.iter().map(|t| t.filter.position()).collect();
        for (i, track_claims) in claims.into_iter().enumerate() {
            if track_claims.is_empty() {
                continue;
            }
            let t = rows[i];
            // The robust update applies near another track (see `robust_update_chi2_3d`).
            let near = cfg.robust_neighbour_m <= 0.0
                || predicted
                    .iter()
                    .enumerate()
                    .any(|(j, p)| j != t && (p - predicted[t]).norm() < cfg.robust_neighbour_m);
            let views: Vec<ViewObservation<'_>> = track_claims
                .iter()
                .map(|&(b, _)| {
                    let b = boxes[b];
                    ViewObservation {
                        camera: &self.cameras[b.source.camera_index],
                        camera_index: b.source.camera_index,
                        pixel: b.pixel,
                    }
                })
                .collect();
            let box_in =
                |cam: usize| track_claims.iter().map(|&(b, _)| b).find(|&b| boxes[b].source.camera_index == cam);
            let track = &mut self.live[t];
            let point = (views.len() >= 2)
                .then(|| triangulate_consensus(&views, &self.triangulation))
                .flatten()
                .and_then(|tri| {
                    let r = triangulated_covariance(cfg, &views, &tri)?;
                    Some((tri, r))
                })
                .and_then(|(tri, r)| {
                    let p = Point3::from(tri.point_in_world);
                    let inn = track.filter.innovation_3d_cov(&p, &r)?;
                    let gated = inn.mahalanobis_sq <= cfg.gate_chi2_3d && inn.distance <= cfg.max_gate_distance_m;
                    let k = cfg.robust_update_chi2_3d;
                    let r = if near && k > 0.0 && inn.mahalanobis_sq > k { r * (inn.mahalanobis_sq / k) } else { r };
                    gated.then_some((tri, r))
                });
            if let Some((tri, r)) = point {
                if !track.filter.update_3d_cov(&Point3::from(tri.point_in_world), &r) {
                    continue;
                }
                for &cam in &tri.used_views {
                    if let Some(b) = box_in(cam) {
                        claimed.insert(boxes[b].source);
                    }
                }
                let n_views = tri.used_views.len();
                track.well_seen |= n_views >= cfg.confirm_min_views as usize;
                self.counts.used_3d += 1;
                track.points.push(TrackPoint {
                    frame,
                    position_m: track.filter.position(),
                    velocity_m_per_s: track.filter.velocity(),
                    n_views: n_views as u32,
                    reproj_px: Some(tri.mean_residual_px),
                    source: PointSource::Triangulated,
                    observed: vec![Observed::Point { position: Point3::from(tri.point_in_world), covariance: r }],
                });
                outcome.push((t, true));
            } else {
                let Some(&(b, _)) = track_claims.iter().min_by(|x, y| x.1.total_cmp(&y.1)) else { continue };
                let b = boxes[b];
                let camera = &self.cameras[b.source.camera_index];
                let Some(residual) = track.filter.innovation_pixel(camera, &b.pixel, cfg.pixel_std_px) else {
                    continue;
                };
                if !track.filter.update_pixel(camera, &b.pixel, cfg.pixel_std_px) {
                    continue;
                }
                claimed.insert(b.source);
                let (origin, direction) = camera.ray_in_world(&b.pixel);
                track.last_ray = Some((frame, origin, direction));
                self.counts.used_single_view += 1;
                track.points.push(TrackPoint {
                    frame,
                    position_m: track.filter.position(),
                    velocity_m_per_s: track.filter.velocity(),
                    n_views: 1,
                    reproj_px: Some(residual.distance),
                    source: PointSource::SingleView,
                    observed: vec![Observed::Pixel { camera_index: b.source.camera_index, pixel: b.pixel }],
                });
                outcome.push((t, false));
            }
        }
        outcome
    }

    /// Tracks alive now (tentative and confirmed).
    pub fn live_tracks(&self) -> usize {
        self.live.len()
    }

    /// Track points held in memory now: the live tracks' last frames and what the ended ones
    /// keep for gap closing (the rest is in the spill, see `tracking.memory_tail_frames`).
    pub fn points_in_memory(&self) -> usize {
        self.live.iter().map(|t| t.points.len()).sum::<usize>()
            + self.finished.iter().map(|f| f.points.len()).sum::<usize>()
    }

    /// Bytes of track points written to the spill so far.
    pub fn spilled_bytes(&self) -> u64 {
        self.spill.bytes()
    }

    /// Processes one frame. Frames must come in increasing order; skipped frame numbers count as
    /// frames without observations. The same as [`Self::claim_frame`] with the frame's boxes, then
    /// [`Self::complete_frame`] with its birds and single views.
    pub fn step(&mut self, obs: &FrameObservations) -> Result<()> {
        let claims = self.claim_frame(obs.frame, &obs.boxes)?;
        self.complete_frame(claims, &obs.birds, &obs.single_view)
    }

    /// The first half of a frame (stage 0): every live track is predicted to `frame` and claims
    /// the boxes its prediction projects onto (with `tracking.claim_boxes`); boxes around several
    /// tracks' predictions are claimed by none but set aside as merged. The boxes returned as
    /// claimed update no other track and start none, so a run need not describe them with SIFT
    /// (`tracking.sift_claimed_boxes`). Must be followed by [`Self::complete_frame`] before the
    /// next frame.
    pub fn claim_frame(&mut self, frame: i64, boxes: &[BoxObservation]) -> Result<FrameClaims> {
        if let Some(last) = self.last_frame {
            if frame <= last {
                return Err(Error::Usage(format!(
                    "tracker: frame {frame} comes after frame {last}; frames must increase"
                )));
            }
            for skipped in last + 1..frame {
                self.advance(skipped);
                self.finish_frame(&[])?;
            }
        } else {
            self.first_frame = Some(frame);
        }
        self.last_frame = Some(frame);
        self.counts.frames += 1;
        self.advance(frame);
        let cfg = &self.config.clone();
        let n_tracks = self.live.len();
        let mut updated = vec![false; n_tracks];
        let mut updated_3d = vec![false; n_tracks];

        // Stage 0: live tracks claim the boxes their predictions project onto.
        let boxes: Vec<&BoxObservation> = if cfg.claim_boxes {
            boxes.iter().filter(|b| b.is_finite() && b.source.camera_index < self.cameras.len()).collect()
        } else {
            Vec::new()
        };
        let mut claimed: HashSet<BoxRef> = HashSet::new();
        if !boxes.is_empty() && cfg.shared_box_tracks >= 2 {
            // A box around the predictions of several tracks is (most likely) a merged box of
            // birds close together: its centre lies between them and would pull each track
            // towards the others, so it updates no track (and starts none).
            // The confirmed tracks' predictions, projected once into each camera.
            let projected: Vec<Vec<nalgebra::Point2<f64>>> = self
                .cameras
                .iter()
                .map(|camera| {
                    self.live
                        .iter()
                        .filter(|t| t.confirmed)
                        .filter_map(|t| camera.project(&t.filter.position()))
                        .collect()
                })
                .collect();
            for b in &boxes {
                let inside: Vec<_> =
                    projected[b.source.camera_index].iter().filter(|q| b.contains(q)).copied().collect();
                // With `shared_box_nearest`, a prediction counts only when this box is also the
                // nearest box to it: two birds close together but seen as two boxes are not merged.
                let inside = if cfg.shared_box_nearest {
                    let nearest_is_b = |q: &nalgebra::Point2<f64>| {
                        let d = |o: &BoxObservation| (o.pixel - q).norm();
                        boxes
                            .iter()
                            .filter(|o| o.source.camera_index == b.source.camera_index)
                            .min_by(|x, y| d(x).total_cmp(&d(y)))
                            .is_some_and(|o| o.source == b.source)
                    };
                    inside.iter().filter(|q| nearest_is_b(q)).count()
                } else {
                    inside.len()
                };
                if inside >= cfg.shared_box_tracks as usize {
                    claimed.insert(b.source);
                    self.counts.shared_boxes += 1;
                }
            }
        }
        if !boxes.is_empty() {
            for confirmed in [true, false] {
                let rows: Vec<usize> =
                    (0..n_tracks).filter(|&t| !updated[t] && self.live[t].confirmed == confirmed).collect();
                let outcome = self.claim_boxes(frame, &rows, &boxes, &mut claimed);
                for (t, three_d) in outcome {
                    updated[t] = true;
                    updated_3d[t] = three_d;
                }
            }
        }
        self.counts.claimed_boxes += claimed.len() as u64;
        Ok(FrameClaims { frame, claimed, updated, updated_3d })
    }

    /// The second half of a frame begun by [`Self::claim_frame`]: the birds and single views made
    /// of unclaimed boxes update the tracks still unmatched (3D points first, then each camera's
    /// pixels), tracks are confirmed, handed over, coast or end, and the birds nobody took start
    /// tentative tracks. Birds or single views that use a claimed box are ignored.
    pub fn complete_frame(
        &mut self,
        claims: FrameClaims,
        birds: &[BirdObservation3d],
        single_view: &[SingleViewObservation],
    ) -> Result<()> {
        let FrameClaims { frame, claimed, mut updated, mut updated_3d } = claims;
        if self.last_frame != Some(frame) || updated.len() != self.live.len() {
            return Err(Error::Usage(format!("tracker: frame {frame} was completed without being claimed first")));
        }
        let cfg = &self.config.clone();
        let n_tracks = self.live.len();
        self.counts.observations_3d += birds.len() as u64;
        self.counts.observations_single_view += single_view.len() as u64;
        self.counts.rejected_non_finite += (birds.iter().filter(|b| !b.is_finite()).count()
            + single_view.iter().filter(|s| !s.is_finite()).count()) as u64;
        let birds: Vec<_> = birds.iter().filter(|b| b.is_finite() && b.n_views >= 2).collect();
        let singles: Vec<_> =
            single_view.iter().filter(|s| s.is_finite() && s.source.camera_index < self.cameras.len()).collect();
        let unclaimed = |sources: &[BoxRef]| sources.iter().all(|s| !claimed.contains(s));
        let birds: Vec<_> = birds.into_iter().filter(|b| unclaimed(&b.sources)).collect();
        let singles: Vec<_> = singles.into_iter().filter(|s| unclaimed(&[s.source])).collect();

        // Stage 1: triangulated birds — confirmed tracks first, then tentative ones with what is
        // left (a fresh, uncertain track never takes a point from an established one).
        let mut pairs = Vec::new();
        let mut taken = vec![false; birds.len()];
        for confirmed in [true, false] {
            let rows: Vec<usize> =
                (0..n_tracks).filter(|&t| !updated[t] && self.live[t].confirmed == confirmed).collect();
            let costs = CostMatrix::from_fn(rows.len(), birds.len(), |i, b| {
                if taken[b] {
                    return None;
                }
                let inn = self.live[rows[i]].filter.innovation_3d(&birds[b].position_m, cfg.position_std_m)?;
                if inn.mahalanobis_sq > cfg.gate_chi2_3d || inn.distance > cfg.max_gate_distance_m {
                    return None;
                }
                let penalty = if birds[b].n_views < cfg.confirm_min_views as usize { cfg.low_view_cost } else { 0.0 };
                Some(match cfg.assignment {
                    AssignmentMethod::Hungarian => inn.cost() + penalty,
                    AssignmentMethod::Greedy => inn.distance,
                })
            });
            let stage = match cfg.assignment {
                AssignmentMethod::Hungarian => min_cost_assignment(&costs),
                AssignmentMethod::Greedy => greedy_assignment(&costs),
            };
            for p in stage {
                taken[p.col] = true;
                pairs.push(crate::track::assignment::Pair { row: rows[p.row], ..p });
            }
        }
        let mut bird_used = vec![false; birds.len()];
        for p in pairs {
            let bird = birds[p.col];
            let track = &mut self.live[p.row];
            if track.filter.update_3d(&bird.position_m, cfg.position_std_m) {
                updated[p.row] = true;
                updated_3d[p.row] = true;
                bird_used[p.col] = true;
                track.well_seen |= bird.n_views >= cfg.confirm_min_views as usize;
                self.counts.used_3d += 1;
                track.points.push(TrackPoint {
                    frame,
                    position_m: track.filter.position(),
                    velocity_m_per_s: track.filter.velocity(),
                    n_views: bird.n_views as u32,
                    reproj_px: bird.mean_reprojection_px(),
                    source: PointSource::Triangulated,
                    observed: vec![Observed::point(bird.position_m, cfg.position_std_m)],
                });
            }
        }

        // Stage 2: single-view pixels, camera by camera, for confirmed tracks still unmatched.
        let mut single_residuals: Vec<Vec<f64>> = vec![Vec::new(); n_tracks];
        let mut single_observed: Vec<Vec<Observed>> = vec![Vec::new(); n_tracks];
        for cam_index in 0..self.cameras.len() {
            let in_cam: Vec<_> = singles.iter().filter(|s| s.source.camera_index == cam_index).collect();
            if in_cam.is_empty() {
                continue;
            }
            let camera = &self.cameras[cam_index];
            let candidates: Vec<usize> = (0..n_tracks).filter(|&t| !updated[t] && self.live[t].confirmed).collect();
            let costs = CostMatrix::from_fn(candidates.len(), in_cam.len(), |i, s| {
                let inn =
                    self.live[candidates[i]].filter.innovation_pixel(camera, &in_cam[s].pixel, cfg.pixel_std_px)?;
                let ray = &in_cam[s];
                let to_ray =
                    (self.live[candidates[i]].filter.position() - ray.ray_origin_m).cross(&ray.ray_direction).norm();
                (inn.mahalanobis_sq <= cfg.gate_chi2_2d && to_ray <= cfg.max_single_view_ray_distance_m).then_some(
                    match cfg.assignment {
                        AssignmentMethod::Hungarian => inn.cost(),
                        AssignmentMethod::Greedy => inn.distance,
                    },
                )
            });
            let pairs = match cfg.assignment {
                AssignmentMethod::Hungarian => min_cost_assignment(&costs),
                AssignmentMethod::Greedy => greedy_assignment(&costs),
            };
            for p in pairs {
                let t = candidates[p.row];
                let track = &mut self.live[t];
                let residual =
                    track.filter.innovation_pixel(camera, &in_cam[p.col].pixel, cfg.pixel_std_px).map(|i| i.distance);
                if let Some(residual) = residual {
                    if track.filter.update_pixel(camera, &in_cam[p.col].pixel, cfg.pixel_std_px) {
                        let ray = in_cam[p.col];
                        track.last_ray = Some((frame, ray.ray_origin_m, ray.ray_direction));
                        single_residuals[t].push(residual);
                        single_observed[t]
                            .push(Observed::Pixel { camera_index: ray.source.camera_index, pixel: ray.pixel });
                        self.counts.used_single_view += 1;
                    }
                }
            }
        }
        for (t, residuals) in single_residuals.iter().enumerate() {
            if residuals.is_empty() {
                continue;
            }
            updated[t] = true;
            let track = &mut self.live[t];
            track.points.push(TrackPoint {
                frame,
                position_m: track.filter.position(),
                velocity_m_per_s: track.filter.velocity(),
                n_views: residuals.len() as u32,
                reproj_px: Some(residuals.iter().sum::<f64>() / residuals.len() as f64),
                source: PointSource::SingleView,
                observed: std::mem::take(&mut single_observed[t]),
            });
        }

        // Lifecycle of the tracks that were updated.
        let mut just_confirmed = Vec::new();
        for (t, track) in self.live.iter_mut().enumerate() {
            track.last_update_3d = updated_3d[t];
            if updated[t] {
                track.hits += 1;
                track.misses = 0;
                track.last_update = track.filter.combined().clone();
                track.perched_at_last_update = track.filter.perched_probability();
                if !track.confirmed && track.hits >= cfg.confirm_hits && track.well_seen {
                    track.confirmed = true;
                    track.at_confirmation = Some((frame, track.filter.combined().clone()));
                    just_confirmed.push(t);
                }
            }
        }
        let handed = self.hand_over(&just_confirmed, &updated_3d)?;
        if !handed.is_empty() {
            for &(_, w) in &handed {
                updated[w] = true;
            }
            let mut merged: Vec<usize> = handed.iter().map(|h| h.0).collect();
            merged.sort_unstable();
            for &t in merged.iter().rev() {
                self.live.remove(t);
                updated.remove(t);
            }
        }

        // Births from the birds nobody took.
        let mut births = Vec::new();
        for (b, bird) in birds.iter().enumerate() {
            if bird_used[b] {
                continue;
            }
            let near_updated = self.live.iter().enumerate().any(|(t, tr)| {
                updated[t] && (tr.filter.position() - bird.position_m).norm() < cfg.birth_min_separation_m
            });
            if !near_updated {
                births.push(*bird);
            }
        }
        let updated_now = updated;
        self.finish_frame(&updated_now)?;
        for bird in births {
            let filter = ImmFilter::new(
                &bird.position_m,
                self.config.position_std_m,
                self.config.initial_velocity_std_m_per_s,
                self.config.initial_acceleration_std_m_per_s2,
                &self.model,
            );
            let id = self.next_fragment_id;
            self.next_fragment_id += 1;
            self.counts.tentative_tracks_started += 1;
            let well_seen = bird.n_views >= self.config.confirm_min_views as usize;
            let confirmed = self.config.confirm_hits <= 1 && well_seen;
            self.live.push(LiveTrack {
                fragment_id: id,
                first_frame: frame,
                spilled: Spilled::default(),
                points: vec![TrackPoint {
                    frame,
                    position_m: bird.position_m,
                    velocity_m_per_s: filter.velocity(),
                    n_views: bird.n_views as u32,
                    reproj_px: bird.mean_reprojection_px(),
                    source: PointSource::Triangulated,
                    observed: vec![Observed::point(bird.position_m, cfg.position_std_m)],
                }],
                last_update: filter.combined().clone(),
                at_confirmation: confirmed.then(|| (frame, filter.combined().clone())),
                perched_at_last_update: filter.perched_probability(),
                filter,
                confirmed,
                hits: 1,
                misses: 0,
                well_seen,
                last_update_3d: true,
                last_ray: None,
            });
            self.counts.used_3d += 1;
        }
        Ok(())
    }

    /// Hand-over: a track followed only by single views (or coasting) is uncertain along a ray,
    /// and when its bird is triangulated again the point may lie beyond the distance cap, so a new
    /// tentative track starts there. Once that track is confirmed (so not a false positive) and
    /// its position passes the older track's Mahalanobis gate, the older track takes it over:
    /// the new track's filter and frames replace the older track's since the new one began.
    /// Returns (absorbed track, the track that took it over) index pairs.
    fn hand_over(&mut self, just_confirmed: &[usize], updated_3d: &[bool]) -> Result<Vec<(usize, usize)>> {
        let cfg = &self.config;
        let mut absorbed = Vec::new();
        let mut taken = vec![false; self.live.len()];
        for &n in just_confirmed {
            let position = self.live[n].filter.position();
            let first_frame = self.live[n].first_frame;
            let best = (0..self.live.len())
                .filter(|&w| w != n && !taken[w] && self.live[w].confirmed && !updated_3d[w])
                .filter(|&w| self.live[w].first_frame < first_frame)
                .filter_map(|w| {
                    let inn = self.live[w].filter.innovation_3d(&position, cfg.position_std_m)?;
                    (inn.mahalanobis_sq <= cfg.gate_chi2_3d).then_some((w, inn.cost()))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let Some((w, _)) = best else { continue };
            taken[w] = true;
            let mut newer = self.live[n].clone();
            newer.unspill(&self.spill)?;
            let older = &mut self.live[w];
            // The frames it gives up are in memory unless the newer track is older than them.
            if older.points.first().is_some_and(|p| p.frame >= first_frame) {
                older.unspill(&self.spill)?;
            }
            older.points.retain(|p| p.frame < first_frame);
            older.points.extend(newer.points);
            older.filter = newer.filter.clone();
            older.last_update = newer.filter.combined().clone();
            older.perched_at_last_update = newer.perched_at_last_update;
            older.hits += newer.hits;
            older.misses = 0;
            older.last_update_3d = true;
            absorbed.push((n, w));
            self.counts.hand_overs += 1;
        }
        Ok(absorbed)
    }

    /// Predicts every live track one frame on; a coasting track's acceleration decays first.
    fn advance(&mut self, _frame: i64) {
        let decay = (-self.model.dt_secs() / self.config.coast_acceleration_decay_secs).exp();
        for track in &mut self.live {
            if !track.last_update_3d {
                track.filter.damp_acceleration(decay);
            }
            track.filter.predict(&self.model);
        }
    }

    /// Misses for the tracks not updated (all of them when `updated` is empty): coast, drop or end.
    fn finish_frame(&mut self, updated: &[bool]) -> Result<()> {
        let frame = self.last_frame.unwrap_or(0);
        let cfg = &self.config;
        let mut keep = Vec::with_capacity(self.live.len());
        for (t, mut track) in std::mem::take(&mut self.live).into_iter().enumerate() {
            if updated.get(t).copied().unwrap_or(false) {
                keep.push(track);
                continue;
            }
            track.misses += 1;
            if !track.confirmed {
                if track.misses > cfg.tentative_max_misses {
                    self.counts.tentative_tracks_dropped += 1;
                    continue;
                }
            } else if track.misses > coast_limit(cfg, track.perched_at_last_update) {
                self.counts.fragments += 1;
                self.finished.push(track.into_fragment(&self.spill, link_tail(cfg))?);
                continue;
            }
            let coasted_frame = track.points.last().map(|p| p.frame + 1).unwrap_or(frame);
            track.points.push(TrackPoint {
                frame: coasted_frame,
                position_m: track.filter.position(),
                velocity_m_per_s: track.filter.velocity(),
                n_views: 0,
                reproj_px: None,
                source: PointSource::Coasted,
                observed: Vec::new(),
            });
            keep.push(track);
        }
        for track in &mut keep {
            track.spill_old(&self.spill, memory_tail(cfg))?;
        }
        self.live = keep;
        Ok(())
    }

    /// Ends every track, closes gaps, numbers the tracks and lists ID-switch candidates. Each
    /// trajectory is assembled (its spilled points read back), bridged, smoothed and stripped
    /// of the observations only the smoother needs before the next is assembled, so the finish
    /// holds the written trajectories and one trajectory's observations (with encounter
    /// resolution on, every trajectory's until it is done). Fails only when the spill cannot be
    /// read back.
    pub fn finish(mut self) -> Result<TrackingResult> {
        let cfg = self.config.clone();
        for track in std::mem::take(&mut self.live) {
            if track.confirmed {
                self.counts.fragments += 1;
                self.finished.push(track.into_fragment(&self.spill, link_tail(&cfg))?);
            }
        }
        let models = ModeModels::from_config(&cfg, self.fps, cfg.jerk_psd_m2_per_s5);
        let encounters = cfg.encounter_distance_m > 0.0;
        let (fps, cameras) = (self.fps, &self.cameras);
        let finish_points = |t: &mut Trajectory| {
            if cfg.smooth_trajectories {
                super::smoothing::smooth_trajectory(t, &cfg, &models, cameras);
            }
            for p in &mut t.points {
                p.observed = Vec::new();
            }
            t.points.shrink_to_fit();
        };
        let mut trajectories = Vec::new();
        let mut dropped = 0;
        let mut links = close_gaps(std::mem::take(&mut self.finished), &cfg, fps, &self.spill, |mut t| {
            super::gap_closing::interpolate_unobserved(&mut t, fps);
            if t.points.is_empty() {
                return Ok(());
            }
            if t.hits() < cfg.min_track_hits as usize {
                dropped += 1;
                return Ok(());
            }
            // Encounter resolution needs the unsmoothed trajectories side by side.
            if !encounters {
                finish_points(&mut t);
            }
            trajectories.push(t);
            Ok(())
        })?;
        if encounters {
            super::encounters::resolve_encounters(&mut trajectories, &cfg, fps);
            trajectories.iter_mut().for_each(finish_points);
        }
        let cfg = &cfg;
        trajectories.sort_by_key(|t| (t.first_frame(), t.last_frame(), t.track_id));
        let mut renumber = std::collections::HashMap::new();
        for (i, t) in trajectories.iter_mut().enumerate() {
            renumber.insert(t.track_id, i as u64 + 1);
            t.track_id = i as u64 + 1;
        }
        links.retain_mut(|l| match renumber.get(&l.track_id) {
            Some(&id) => {
                l.track_id = id;
                true
            }
            None => false,
        });
        let frames = (self.first_frame, self.last_frame);
        Ok(TrackingResult::assemble(
            trajectories,
            links,
            Vec::new(),
            cfg,
            self.fps,
            frames,
            self.counts.clone(),
            dropped,
            None,
        ))
    }
}

impl TrackingResult {
    /// The result of finished trajectories (numbered 1, 2, … in order of first frame) and their
    /// gap links: ID-switch candidates grouped into events, and the summary.
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        trajectories: Vec<Trajectory>,
        links: Vec<GapLink>,
        extra_candidates: Vec<IdSwitchCandidate>,
        cfg: &TrackingConfig,
        fps: f64,
        (first_frame, last_frame): (Option<i64>, Option<i64>),
        counts: TrackingCounts,
        dropped: usize,
        vote: Option<VoteSummary>,
    ) -> Self {
        let mut candidates = find_candidates(&trajectories, &links, cfg, fps);
        if !extra_candidates.is_empty() {
            candidates.extend(extra_candidates);
            crate::track::switches::sort_worst_first(&mut candidates);
        }
        group_into_events(&mut candidates, cfg.switch_event_window_frames);
        let secs: Vec<f64> = trajectories.iter().map(|t| (t.last_frame() - t.first_frame() + 1) as f64 / fps).collect();
        let count = |s: PointSource| trajectories.iter().flat_map(|t| &t.points).filter(|p| p.source == s).count();
        let reproj: Vec<f64> = trajectories
            .iter()
            .flat_map(|t| &t.points)
            .filter(|p| p.source == PointSource::Triangulated)
            .filter_map(|p| p.reproj_px)
            .collect();
        let summary = TrackingSummary {
            assignment: cfg.assignment,
            fps,
            first_frame,
            last_frame,
            counts,
            tracks: trajectories.len(),
            gap_links: links.len(),
            dropped_short_tracks: dropped,
            coasted_points: count(PointSource::Coasted),
            bridged_points: count(PointSource::Bridged),
            mean_track_secs: if secs.is_empty() { 0.0 } else { secs.iter().sum::<f64>() / secs.len() as f64 },
            longest_track_secs: secs.iter().copied().fold(0.0, f64::max),
            id_switch_candidates: candidates.len(),
            id_switch_events: crate::track::switches::review_events(&candidates).len(),
            reprojection: ReprojectionStats::from_values(&reproj),
            vote,
            bands: None,
        };
        TrackingResult { trajectories, links, id_switch_candidates: candidates, summary }
    }

    /// This result relinked by the identity vote of `voters` (each paired with these trajectories
    /// by [`super::vote::VoteReference::pair`]; [`super::vote::relink`]): new
    /// trajectories, their gap links (those whose both sides stayed in one trajectory), and
    /// candidates and summary recomputed.
    pub fn relinked_by_vote(self, voters: &[VoterLabels], cfg: &TrackingConfig) -> Self {
        let fps = self.summary.fps;
        let r = super::vote::relink(self.trajectories, self.links, voters, cfg, fps);
        let s = self.summary;
        let dropped = s.dropped_short_tracks + r.summary.dropped_short;
        let span = (s.first_frame, s.last_frame);
        let vote = Some(r.summary);
        Self::assemble(r.trajectories, r.links, r.candidates, cfg, fps, span, s.counts, dropped, vote)
    }
}

impl TrackingResult {
    /// This result with its trajectories named after the roster's birds by their band readings
    /// ([`super::bands::name_by_bands`]): new trajectories (`track_id` = `bird_id` where named),
    /// the gap links that stayed inside one of them, candidates and summary recomputed.
    pub fn named_by_bands(self, inputs: &super::bands::BandInputs<'_>, cfg: &TrackingConfig) -> Self {
        let fps = self.summary.fps;
        let named = super::bands::name_by_bands(self.trajectories, self.links, inputs, cfg, fps);
        // The vote's relinks stay listed for review, under the new ids.
        let relinks: Vec<IdSwitchCandidate> = self
            .id_switch_candidates
            .into_iter()
            .filter(|c| c.kind == SwitchKind::VoteRelink)
            .filter_map(|mut c| {
                c.track_a = named.new_id(c.track_a, c.frame)?;
                c.track_b = c.track_b.and_then(|b| named.new_id(b, c.frame)).filter(|&b| b != c.track_a);
                Some(c)
            })
            .collect();
        let s = self.summary;
        let span = (s.first_frame, s.last_frame);
        let mut result = Self::assemble(
            named.trajectories,
            named.links,
            relinks,
            cfg,
            fps,
            span,
            s.counts,
            s.dropped_short_tracks,
            s.vote,
        );
        result.summary.bands = Some(named.summary);
        result
    }
}

/// Measurement covariance of a point triangulated from the views `tri` used (of `views`):
/// `position_std_m`² on every axis, plus the covariance the views' geometry gives with
/// `triangulated_view_std_px` of pixel error per view (see the config field).
fn triangulated_covariance(
    cfg: &TrackingConfig,
    views: &[ViewObservation<'_>],
    tri: &Triangulated,
) -> Option<Matrix3<f64>> {
    let mut r = Matrix3::identity() * cfg.position_std_m.powi(2);
    if cfg.triangulated_view_std_px > 0.0 {
        let used: Vec<_> = views.iter().filter(|v| tri.used_views.contains(&v.camera_index)).copied().collect();
        r += point_covariance(&used, &Point3::from(tri.point_in_world), cfg.triangulated_view_std_px)?;
    }
    Some(r)
}

/// Points a live track keeps in memory (0: all; see `memory_tail_frames`): never fewer than
/// a fragment ending needs ([`link_tail`]) or than it may coast, plus two.
fn memory_tail(cfg: &TrackingConfig) -> usize {
    if cfg.memory_tail_frames == 0 {
        return 0;
    }
    let coast = cfg.perched_max_coast_frames.max(cfg.max_coast_frames) as usize + 2;
    (cfg.memory_tail_frames as usize).max(coast).max(link_tail(cfg))
}

/// Points an ended track keeps in memory for gap closing (0: all): a link from a track that
/// overlaps a later one starts at most `max_coast_frames` before that one, which starts at most
/// `gap_close_max_overlap_frames` before this one's end (frames are consecutive).
fn link_tail(cfg: &TrackingConfig) -> usize {
    if cfg.memory_tail_frames == 0 {
        return 0;
    }
    (cfg.gap_close_max_overlap_frames + cfg.max_coast_frames) as usize + 2
}

/// How many missed frames in a row a confirmed track may coast: longer for a perched bird (it
/// stays where it is while a neighbour hides it or their boxes merge).
fn coast_limit(cfg: &TrackingConfig, perched_probability: f64) -> u32 {
    if cfg.perched_mode && perched_probability >= cfg.perched_coast_probability {
        cfg.perched_max_coast_frames.max(cfg.max_coast_frames)
    } else {
        cfg.max_coast_frames
    }
}

/// Runs the tracker over a whole sequence of frames.
pub fn track_frames<'a>(
    config: &TrackingConfig,
    fps: f64,
    cameras: Vec<Camera>,
    frames: impl IntoIterator<Item = &'a FrameObservations>,
) -> Result<TrackingResult> {
    let mut tracker = Tracker::new(config, fps, cameras)?;
    for f in frames {
        tracker.step(f)?;
    }
    tracker.finish()
}
