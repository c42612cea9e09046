//! The per-frame engine shared by the CLI and the GUI: detections → masks/keypoints → matches →
//! box correspondences → multi-view bird observations → triangulated 3D points. All parameters
//! come from the project's one `EngineConfig`.

pub mod run;

use crate::calib::CalibrationSet;
use crate::config::EngineConfig;
use crate::detect::{Detection, DetectionTable, DetectionTruth};
use crate::features::{FeatureExtractor, FeatureTimes, FrameFeatures};
use crate::geometry::{triangulate, Camera, ViewObservation};
use crate::matching::pair::{BoxCorrespondence, PairStageTimes};
use crate::matching::stats::{observation_stats, pair_stats, MatchStats, ObservationStats};
use crate::matching::{associate_checked, BirdObservation, PairContext, PairMatches};
use crate::project::{ImagePoints, Project};
use crate::video::{open_camera_for_pipeline, read_for_pipeline, FrameSource, PipelineDecoding};
use crate::{Error, Result};
use nalgebra::Point2;
use opencv::core::Mat;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

mod prefetch;
pub use prefetch::{DamagedFrame, PrefetchReader, DEFAULT_DEPTH as PREFETCH_DEPTH};

/// Thread-CPU seconds spent in each stage, summed over frames and cameras (filled by
/// [`Pipeline::process_timed`]; decoding and tracking happen outside the pipeline and are added by
/// their caller).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimes {
    /// Frames processed.
    pub frames: usize,
    /// Camera-frames that went through masking and SIFT.
    pub camera_frames: usize,
    pub decode_secs: f64,
    /// Grey conversion, Canny and lateral fill of the boxes.
    pub masking_secs: f64,
    pub sift_secs: f64,
    /// Boxes SIFT ran on, and boxes that reused an earlier frame's keypoints
    /// (`features.sift_reuse_max_mean_abs_diff`).
    pub sift_crops: usize,
    pub reused_crops: usize,
    /// Descriptor matching (kNN, ratio test, cross check).
    pub matching_secs: f64,
    /// The landmark and epipolar rules.
    pub rejection_secs: f64,
    /// Voting into box correspondences and the cross-view association.
    pub clustering_secs: f64,
    pub triangulation_secs: f64,
    pub tracking_secs: f64,
}

/// A bird triangulated from several views.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReconstructedBird {
    pub position_m: [f64; 3],
    /// `(camera_index, box_index)` of the views used.
    pub views: Vec<(usize, usize)>,
    /// Reprojection residual per used view, pixels.
    pub residuals_px: Vec<f64>,
    pub mean_residual_px: f64,
    /// Views that disagreed and were dropped.
    pub rejected_views: Vec<(usize, usize)>,
}

/// A box seen in one camera only (2D evidence for the tracker).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SingleView {
    pub camera_index: usize,
    pub box_index: usize,
    pub pixel: [f64; 2],
}

/// Everything the engine found in one synchronized frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameResult {
    pub frame: usize,
    /// Keypoints per camera.
    pub keypoints: Vec<usize>,
    pub pairs: Vec<PairMatches>,
    pub observations: Vec<BirdObservation>,
    pub birds: Vec<ReconstructedBird>,
    pub singles: Vec<SingleView>,
    /// Every camera's detection boxes of this frame (index = box index), pixels.
    pub boxes: Vec<Vec<crate::detect::Detection>>,
    /// Boxes SIFT described: every box of the cameras in a pair, or in a run those no track had
    /// claimed ([`Pipeline::process_unclaimed`]); none on the box-centre fast path.
    pub described_boxes: usize,
    /// Boxes a run left to no SIFT because no box of another view could pair with them
    /// ([`Pipeline::unpairable_boxes`], `matching.sift_unpairable_boxes` off), not counting
    /// those also claimed by a track.
    pub unpairable_boxes: usize,
}

/// A run's detection boxes and their truth per camera, loaded once ([`Pipeline::shared_boxes`]).
#[derive(Debug, Clone, Default)]
pub struct SharedBoxes {
    detections: Vec<Arc<DetectionTable>>,
    truth: Vec<Option<Arc<DetectionTruth>>>,
}

/// Static state of a run: cameras, detections, landmark/epipolar context of each pair.
pub struct Pipeline {
    pub config: EngineConfig,
    pub camera_names: Vec<String>,
    pub frame_offsets: Vec<i64>,
    /// Calibrated cameras in project order (`None` when a camera has no calibration).
    pub cameras: Vec<Option<Camera>>,
    /// Per camera (shared with other pipelines of the same run, see [`Pipeline::sharing_boxes`]).
    pub detections: Vec<Arc<DetectionTable>>,
    pub truth: Vec<Option<Arc<DetectionTruth>>>,
    pub pairs: Vec<PairContext>,
    extractors: Vec<FeatureExtractor>,
    /// Cameras that take part in at least one pair.
    pub involved: Vec<bool>,
    /// Where birds can be: the calibration points' bounding box grown by the margin (min, max).
    pub volume_m: Option<([f64; 3], [f64; 3])>,
    pub warnings: Vec<String>,
}

impl Pipeline {
    /// Loads everything a run needs from the project. `only_pair` limits matching to two cameras.
    pub fn new(project: &Project, only_pair: Option<(usize, usize)>) -> Result<Self> {
        Self::build(project, only_pair, None)
    }

    /// As [`Pipeline::new`] for `project` (its parameters), with the detection boxes and their
    /// truth `other` loaded instead of reading them again: every pipeline of one run sees the
    /// same boxes, held once (the identity vote's passes). The project must have `other`'s
    /// cameras.
    pub fn sharing_boxes(project: &Project, other: &SharedBoxes) -> Result<Self> {
        if other.detections.len() != project.spec.cameras.len() {
            return Err(Error::Usage(format!(
                "a pipeline sharing the boxes of {} cameras was asked for a project with {}",
                other.detections.len(),
                project.spec.cameras.len()
            )));
        }
        Self::build(project, None, Some(other))
    }

    /// The detection boxes and their truth, to share with [`Pipeline::sharing_boxes`].
    pub fn shared_boxes(&self) -> SharedBoxes {
        SharedBoxes { detections: self.detections.clone(), truth: self.truth.clone() }
    }

    fn build(project: &Project, only_pair: Option<(usize, usize)>, shared: Option<&SharedBoxes>) -> Result<Self> {
        let config = project.spec.params.clone();
        let layout = project.layout();
        let calibration =
            if layout.calibration.exists() { Some(CalibrationSet::load(&layout.calibration)?) } else { None };
        let landmarks = ImagePoints::load(&layout.landmarks)?;
        let mut cameras = Vec::new();
        let mut detections = Vec::new();
        let mut truth = Vec::new();
        let mut warnings = Vec::new();
        for cam in &project.spec.cameras {
            let index = detections.len();
            // Only the pair's cameras matter when one pair is asked for.
            let needed = only_pair.is_none_or(|(x, y)| x == index || y == index);
            let calibrated = calibration.as_ref().and_then(|c| c.camera(&cam.name)).cloned();
            if needed
                && calibrated.is_none()
                && (config.matching.epipolar_rule || config.matching.box_centre_association)
            {
                warnings
                    .push(format!("camera '{}' has no calibration: epipolar checks and 3D points skip it", cam.name));
            }
            cameras.push(calibrated);
            if let Some(shared) = shared {
                detections.push(shared.detections[index].clone());
                truth.push(shared.truth[index].clone());
                continue;
            }
            let det_path = layout.detections(&cam.name);
            if !det_path.exists() {
                if needed {
                    return Err(Error::Usage(format!(
                        "camera '{}' has no detections yet ({}); run `aviary detect` or import a CSV, or limit the run with --pair",
                        cam.name,
                        det_path.display()
                    )));
                }
                detections.push(Arc::new(DetectionTable::default()));
            } else {
                detections.push(Arc::new(DetectionTable::load(&det_path)?));
            }
            let truth_path = layout.detections_dir.join(format!("{}_truth.csv", cam.name));
            truth.push(if truth_path.exists() { Some(Arc::new(DetectionTruth::load(&truth_path)?)) } else { None });
        }
        let mut pairs = Vec::new();
        let n = project.spec.cameras.len();
        for a in 0..n {
            for b in a + 1..n {
                if only_pair.is_some_and(|(x, y)| !((x == a && y == b) || (x == b && y == a))) {
                    continue;
                }
                let (ca, cb) = (&project.spec.cameras[a], &project.spec.cameras[b]);
                let calibrated = match (&cameras[a], &cameras[b]) {
                    (Some(x), Some(y)) => Some((x, y)),
                    _ => None,
                };
                let ctx = PairContext::new(
                    a,
                    b,
                    &landmarks.placed(&ca.name),
                    &landmarks.placed(&cb.name),
                    (ca.width, ca.height),
                    (cb.width, cb.height),
                    calibrated,
                    &config.matching,
                )
                .map_err(|e| Error::Geometry(format!("pair {},{}: {e:#}", ca.name, cb.name)))?;
                for w in &ctx.warnings {
                    warnings.push(format!("pair {},{}: {w}", ca.name, cb.name));
                }
                pairs.push(ctx);
            }
        }
        let extractors = (0..n).map(|_| FeatureExtractor::new(&config.features)).collect::<Result<Vec<_>>>()?;
        let involved = (0..n).map(|c| pairs.iter().any(|p| p.camera_a == c || p.camera_b == c)).collect();
        let known = crate::project::load_world_points_for(project)?;
        let margin = config.triangulation.volume_margin_m;
        let volume_m = (known.len() >= 2 && margin >= 0.0).then(|| {
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for p in &known {
                for (k, v) in [p.x_m, p.y_m, p.z_m].into_iter().enumerate() {
                    lo[k] = lo[k].min(v - margin);
                    hi[k] = hi[k].max(v + margin);
                }
            }
            (lo, hi)
        });
        Ok(Self {
            config,
            camera_names: project.spec.cameras.iter().map(|c| c.name.clone()).collect(),
            frame_offsets: project.spec.cameras.iter().map(|c| c.frame_offset).collect(),
            cameras,
            detections,
            truth,
            pairs,
            extractors,
            involved,
            volume_m,
            warnings,
        })
    }

    /// The camera's own frame index of a project frame (`None` before its first frame).
    pub fn camera_frame(&self, camera: usize, frame: usize) -> Option<usize> {
        usize::try_from(frame as i64 + self.frame_offsets[camera]).ok()
    }

    /// Whether the SIFT path needs decoded frames (the box-centre fast path does not).
    pub fn needs_images(&self) -> bool {
        !self.config.matching.box_centre_association
    }

    /// Runs one frame. `images[c]` is camera c's decoded frame, grey (as [`FrameReader`] reads it) or
    /// BGR (ignored on the fast path).
    pub fn process(&mut self, frame: usize, images: &[Option<Mat>]) -> Result<FrameResult> {
        self.process_timed(frame, images, None)
    }

    /// As [`Self::process`], adding each stage's thread-CPU time to `times` when given (the
    /// benchmark's hook; `None` reads no clock, so `process` pays nothing for it).
    pub fn process_timed(
        &mut self,
        frame: usize,
        images: &[Option<Mat>],
        times: Option<&mut StageTimes>,
    ) -> Result<FrameResult> {
        self.process_unclaimed(frame, images, None, times)
    }

    /// Every camera's detection boxes of a project frame (empty before a camera's first frame).
    pub fn frame_boxes(&self, frame: usize) -> Vec<Vec<Detection>> {
        (0..self.camera_names.len())
            .map(|c| self.camera_frame(c, frame).map(|f| self.detections[c].frame(f).to_vec()).unwrap_or_default())
            .collect()
    }

    /// As [`Self::process_timed`], without masking and SIFT for the boxes for which
    /// `claimed(camera, box)` holds (the live tracks' claims of this frame,
    /// [`crate::track::Tracker::claim_frame`]): they get no keypoints, so no SIFT matches, and
    /// the centre fill-in (`matching.centre_fill_in`) pairs them with the other views' boxes as
    /// it pairs any box SIFT left without a correspondence; association and triangulation see
    /// every box as before. `described_boxes` counts the boxes SIFT ran on. The box-centre fast
    /// path runs no SIFT and ignores `claimed`.
    pub fn process_unclaimed(
        &mut self,
        frame: usize,
        images: &[Option<Mat>],
        claimed: Option<&(dyn Fn(usize, usize) -> bool + Sync)>,
        mut times: Option<&mut StageTimes>,
    ) -> Result<FrameResult> {
        let timed = times.is_some();
        let n = self.camera_names.len();
        let boxes = self.frame_boxes(frame);
        let claimed = |c: usize, b: usize| claimed.is_some_and(|k| k(c, b));
        let mut described_boxes = 0;
        let mut pairs = Vec::with_capacity(self.pairs.len());
        let mut keypoints = vec![0; n];
        if self.config.matching.box_centre_association {
            let mut lap = crate::bench::Lap::start(timed);
            let undistorted = self.undistorted_centres(&boxes);
            for ctx in &self.pairs {
                let (a, b) = (ctx.camera_a, ctx.camera_b);
                let both = undistorted[a].as_deref().zip(undistorted[b].as_deref());
                pairs.push(ctx.associate_centres_with(&boxes[a], &boxes[b], both, &self.config.matching));
            }
            if let Some(t) = times.as_deref_mut() {
                t.clustering_secs += lap.take();
            }
        } else {
            let extracted: Vec<(FrameFeatures, FeatureTimes)> = self
                .extractors
                .par_iter_mut()
                .enumerate()
                .map(|(c, ex)| match images.get(c).and_then(|m| m.as_ref()).filter(|_| self.involved[c]) {
                    Some(img) => {
                        // BGR in: the extractor converts only the crops to grey.
                        let mut ft = FeatureTimes::default();
                        let skip = |b: usize| claimed(c, b);
                        let f = ex.extract_some_timed(img, &boxes[c], &skip, timed.then_some(&mut ft))?;
                        Ok((f, ft))
                    }
                    None => Ok((FrameFeatures::empty(), FeatureTimes::default())),
                })
                .collect::<Result<_>>()?;
            let mut features = Vec::with_capacity(extracted.len());
            for (c, (f, ft)) in extracted.into_iter().enumerate() {
                keypoints[c] = f.keypoints.len();
                if self.involved[c] && images.get(c).is_some_and(|m| m.is_some()) {
                    described_boxes += (0..boxes[c].len()).filter(|&b| !claimed(c, b)).count();
                }
                if let Some(t) = times.as_deref_mut() {
                    t.masking_secs += ft.masking_secs;
                    t.sift_secs += ft.sift_secs;
                    t.sift_crops += ft.computed_crops;
                    t.reused_crops += ft.reused_crops;
                    t.camera_frames += usize::from(self.involved[c] && images.get(c).is_some_and(|m| m.is_some()));
                }
                features.push(f);
            }
            let config = &self.config.matching;
            let matched: Vec<(PairMatches, PairStageTimes)> = self
                .pairs
                .par_iter()
                .map(|ctx| {
                    let mut pt = PairStageTimes::default();
                    let m = ctx.match_frame_timed(
                        &features[ctx.camera_a],
                        &features[ctx.camera_b],
                        &boxes[ctx.camera_a],
                        &boxes[ctx.camera_b],
                        config,
                        timed.then_some(&mut pt),
                    )?;
                    Ok((m, pt))
                })
                .collect::<Result<_>>()?;
            for (m, pt) in matched {
                if let Some(t) = times.as_deref_mut() {
                    t.matching_secs += pt.matching_secs;
                    t.rejection_secs += pt.rejection_secs;
                    t.clustering_secs += pt.clustering_secs;
                }
                pairs.push(m);
            }
        }
        let mut lap = crate::bench::Lap::start(timed);
        let counts: Vec<usize> = boxes.iter().map(|b| b.len()).collect();
        let max_res = self.config.matching.association_max_residual_px;
        let tri_cfg = crate::config::TriangulationConfig {
            max_view_residual_px: f64::INFINITY,
            ..self.config.triangulation.clone()
        };
        let cameras = &self.cameras;
        let consistent = |views: &[(usize, usize)]| -> bool {
            if max_res <= 0.0 {
                return true;
            }
            let obs: Vec<ViewObservation<'_>> = views
                .iter()
                .filter_map(|&(c, b)| {
                    let cam = cameras[c].as_ref()?;
                    let p = boxes[c][b].centre_px();
                    Some(ViewObservation { camera: cam, camera_index: c, pixel: Point2::new(p[0], p[1]) })
                })
                .collect();
            if obs.len() < 2 {
                return true;
            }
            triangulate(&obs, &tri_cfg).is_some_and(|t| t.residuals_px.iter().all(|r| *r <= max_res))
        };
        let filled;
        let association_input = if self.config.matching.centre_fill_in && !self.config.matching.box_centre_association {
            filled = self.with_centre_fill_in(&pairs, &boxes);
            &filled
        } else {
            &pairs
        };
        let observations = associate_checked(association_input, &counts, &consistent);
        if let Some(t) = times.as_deref_mut() {
            t.clustering_secs += lap.take();
        }
        let mut birds = Vec::new();
        let mut used = vec![vec![false; 0]; n];
        for (c, b) in boxes.iter().enumerate() {
            used[c] = vec![false; b.len()];
        }
        for obs in &observations {
            let views: Vec<ViewObservation<'_>> = obs
                .views
                .iter()
                .filter_map(|&(c, b)| {
                    let cam = self.cameras[c].as_ref()?;
                    let p = boxes[c][b].centre_px();
                    Some(ViewObservation { camera: cam, camera_index: c, pixel: Point2::new(p[0], p[1]) })
                })
                .collect();
            let box_of = |c: usize| obs.views.iter().find(|v| v.0 == c).map(|v| v.1).unwrap_or(0);
            let inside =
                |p: &[f64; 3]| self.volume_m.is_none_or(|(lo, hi)| (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]));
            let supported = |t: &crate::geometry::Triangulated| -> bool {
                if t.used_views.len() > 2 {
                    return true;
                }
                let p = nalgebra::Point3::from(t.point_in_world);
                let unseen = (0..n)
                    .filter(|c| !t.used_views.contains(c))
                    .filter_map(|c| self.cameras[c].as_ref().map(|cam| (c, cam)))
                    .filter(|(c, cam)| {
                        let Some(q) = cam.project(&p) else { return false };
                        let (w, h) = (cam.width as f64, cam.height as f64);
                        let well_inside = q.x > 0.05 * w && q.x < 0.95 * w && q.y > 0.05 * h && q.y < 0.95 * h;
                        well_inside
                            && !boxes[*c].iter().any(|d| {
                                let (mx, my) = (0.25 * d.width_px() + 3.0, 0.25 * d.height_px() + 3.0);
                                q.x >= d.xmin - mx && q.x <= d.xmax + mx && q.y >= d.ymin - my && q.y <= d.ymax + my
                            })
                    })
                    .count();
                unseen <= self.config.triangulation.max_views_without_box
            };
            if let Some(t) = triangulate(&views, &self.config.triangulation)
                .filter(|t| inside(&t.point_in_world))
                .filter(|t| supported(t))
            {
                for &c in &t.used_views {
                    used[c][box_of(c)] = true;
                }
                birds.push(ReconstructedBird {
                    position_m: t.point_in_world,
                    views: t.used_views.iter().map(|&c| (c, box_of(c))).collect(),
                    residuals_px: t.residuals_px.clone(),
                    mean_residual_px: t.mean_residual_px,
                    rejected_views: t.rejected_views.iter().map(|&c| (c, box_of(c))).collect(),
                });
            }
        }
        let mut singles = Vec::new();
        for (c, b) in boxes.iter().enumerate() {
            for (i, d) in b.iter().enumerate() {
                if !used[c][i] {
                    singles.push(SingleView { camera_index: c, box_index: i, pixel: d.centre_px() });
                }
            }
        }
        if let Some(t) = times {
            t.triangulation_secs += lap.take();
            t.frames += 1;
        }
        Ok(FrameResult {
            frame,
            keypoints,
            pairs,
            observations,
            birds,
            singles,
            boxes,
            described_boxes,
            unpairable_boxes: 0,
        })
    }

    /// Which of a frame's `boxes` no box of another view could pair with (`[camera][box]`): in
    /// every camera pair whose two frames are at hand in `images`, no box of the other camera
    /// is a plausible partner ([`PairContext::plausible_pair`]: centres within
    /// `matching.centre_max_sampson_px` of each other's epipolar lines). SIFT correspondences
    /// need such a partner and so does the centre fill-in, so a run leaves these boxes out of SIFT
    /// unless `matching.sift_unpairable_boxes`. A box of a camera in no pair is never counted (it
    /// is not described anyway); with the epipolar rule off or a pair uncalibrated, every box of
    /// that pair is plausible.
    pub fn unpairable_boxes(&self, boxes: &[Vec<Detection>], images: &[Option<Mat>]) -> Vec<Vec<bool>> {
        let at_hand = |c: usize| images.get(c).is_some_and(|m| m.is_some());
        let undistorted = self.undistorted_centres(boxes);
        let mut pairable: Vec<Vec<bool>> =
            boxes.iter().enumerate().map(|(c, b)| vec![!(self.involved[c] && at_hand(c)); b.len()]).collect();
        for ctx in &self.pairs {
            let (ca, cb) = (ctx.camera_a, ctx.camera_b);
            if !at_hand(ca) || !at_hand(cb) {
                continue;
            }
            let both = undistorted[ca].as_deref().zip(undistorted[cb].as_deref());
            let plausible = ctx.plausible_pairs(&boxes[ca], &boxes[cb], both, &self.config.matching);
            for (i, row) in plausible.iter().enumerate() {
                for (j, &p) in row.iter().enumerate() {
                    if p {
                        pairable[ca][i] = true;
                        pairable[cb][j] = true;
                    }
                }
            }
        }
        pairable.into_iter().map(|row| row.into_iter().map(|p| !p).collect()).collect()
    }

    /// Each calibrated camera's box centres undistorted once for the frame (`None` for a camera
    /// without calibration): every camera pair's Sampson distances start from them.
    fn undistorted_centres(&self, boxes: &[Vec<Detection>]) -> Vec<Option<Vec<nalgebra::Point2<f64>>>> {
        boxes
            .iter()
            .zip(&self.cameras)
            .zip(&self.involved)
            .map(|((b, camera), &involved)| {
                let camera = camera.as_ref().filter(|_| involved)?;
                Some(crate::matching::pair::undistorted(camera, &crate::matching::pair::centres(b)))
            })
            .collect()
    }

    /// `pairs` with, in each pair, the boxes without a SIFT correspondence paired by their
    /// centres (`MatchingConfig::centre_fill_in`); those correspondences carry no votes, so the
    /// association takes them after every SIFT one.
    fn with_centre_fill_in(&self, pairs: &[PairMatches], boxes: &[Vec<Detection>]) -> Vec<PairMatches> {
        let undistorted = self.undistorted_centres(boxes);
        pairs
            .iter()
            .zip(&self.pairs)
            .map(|(m, ctx)| {
                let free = |camera: usize, taken: &dyn Fn(usize) -> bool| -> Vec<usize> {
                    (0..boxes[camera].len()).filter(|&i| !taken(i)).collect()
                };
                let free_a = free(ctx.camera_a, &|i| m.correspondences.iter().any(|c| c.box_a == i));
                let free_b = free(ctx.camera_b, &|i| m.correspondences.iter().any(|c| c.box_b == i));
                let sub_a: Vec<Detection> = free_a.iter().map(|&i| boxes[ctx.camera_a][i]).collect();
                let sub_b: Vec<Detection> = free_b.iter().map(|&i| boxes[ctx.camera_b][i]).collect();
                let pick = |camera: usize, free: &[usize]| -> Option<Vec<nalgebra::Point2<f64>>> {
                    undistorted[camera].as_ref().map(|u| free.iter().map(|&i| u[i]).collect())
                };
                let (ua, ub) = (pick(ctx.camera_a, &free_a), pick(ctx.camera_b, &free_b));
                let both = ua.as_deref().zip(ub.as_deref());
                let mut out = m.clone();
                for c in ctx.associate_centres_with(&sub_a, &sub_b, both, &self.config.matching).correspondences {
                    out.correspondences.push(BoxCorrespondence {
                        box_a: free_a[c.box_a],
                        box_b: free_b[c.box_b],
                        votes: 0,
                    });
                }
                out
            })
            .collect()
    }

    /// The true birds of a box, when the project has truth for that camera: `Some(empty)` is a
    /// known false positive, `None` means no truth.
    pub fn truth_of(&self, frame: usize, camera: usize, index: usize) -> Option<Vec<u32>> {
        let t = self.truth.get(camera)?.as_ref()?;
        let f = self.camera_frame(camera, frame)?;
        Some(t.birds(f, index).to_vec())
    }
}

/// Decodes the project's cameras frame by frame, as the pipeline takes them (grey video frames
/// by default, see [`PipelineDecoding`]).
pub struct FrameReader {
    sources: Vec<Box<dyn FrameSource>>,
    offsets: Vec<i64>,
    decoding: PipelineDecoding,
}

impl FrameReader {
    pub fn open(project: &Project) -> Result<Self> {
        Self::open_with(project, PipelineDecoding::default())
    }

    /// As [`Self::open`], decoding as `decoding` says.
    pub fn open_with(project: &Project, decoding: PipelineDecoding) -> Result<Self> {
        let sources = project
            .spec
            .cameras
            .iter()
            .map(|c| open_camera_for_pipeline(project, c, decoding))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { sources, offsets: project.spec.cameras.iter().map(|c| c.frame_offset).collect(), decoding })
    }

    /// Synchronized frames available in every camera.
    pub fn frame_count(&self) -> usize {
        self.sources
            .iter()
            .zip(&self.offsets)
            .map(|(s, o)| (s.info().frame_count as i64 - o).max(0) as usize)
            .min()
            .unwrap_or(0)
    }

    /// Each camera's frame count in project frames (its container's count less its offset).
    pub fn camera_frame_counts(&self) -> Vec<usize> {
        self.sources.iter().zip(&self.offsets).map(|(s, o)| (s.info().frame_count as i64 - o).max(0) as usize).collect()
    }

    /// Hands the sources to one read-ahead decoding thread per camera for the frames of `range`
    /// (`depth` frames decoded ahead per camera).
    pub fn prefetch(self, range: std::ops::Range<usize>, depth: usize) -> PrefetchReader {
        PrefetchReader::start(self.sources, self.offsets, range, depth, self.decoding)
    }

    /// Decodes one project frame of every camera (in parallel across cameras).
    pub fn read(&mut self, frame: usize) -> Result<Vec<Option<Mat>>> {
        let offsets = self.offsets.clone();
        let decoding = self.decoding;
        self.sources
            .par_iter_mut()
            .zip(offsets)
            .map(|(s, off)| {
                let f = frame as i64 + off;
                if f < 0 {
                    return Ok(None);
                }
                let mut image = Mat::default();
                read_for_pipeline(s.as_mut(), f as usize, decoding, &mut image)?;
                Ok(Some(image))
            })
            .collect()
    }
}

/// One frame's keypoints and matches summed over every camera pair: a row of a run's
/// `frame_stats.csv`, for plotting the share of matches each rule rejected frame by frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct FrameStatsRow {
    /// Synchronized project frame.
    pub frame: usize,
    /// Keypoints found in the cameras the run matches.
    pub keypoints: usize,
    /// Putative matches (after the ratio test / cross-check).
    pub matches: usize,
    pub kept: usize,
    pub rejected_landmark: usize,
    pub rejected_epipolar: usize,
    /// Rejected by both the landmark and the epipolar rule.
    pub rejected_both: usize,
    /// Passed the rules but voted for a box pair the clustering did not keep.
    pub rejected_cluster: usize,
}

impl FrameStatsRow {
    /// The share of the frame's matches that `count` is (`None` for a frame without matches).
    pub fn fraction(&self, count: usize) -> Option<f64> {
        (self.matches > 0).then(|| count as f64 / self.matches as f64)
    }

    /// Matches rejected by the outlier rules (landmark, epipolar or both).
    pub fn rejected_by_rules(&self) -> usize {
        self.rejected_landmark + self.rejected_epipolar + self.rejected_both
    }
}

/// Accumulates the statistics of many frames.
#[derive(Default)]
pub struct StatsAccumulator {
    pub stats: crate::matching::RunMatchStats,
    /// One row per frame added, in order.
    pub frames: Vec<FrameStatsRow>,
    pair_counts: BTreeMap<String, MatchStats>,
    all: MatchStats,
    observations: ObservationStats,
    birds: ObservationStats,
}

impl StatsAccumulator {
    pub fn add(&mut self, pipeline: &Pipeline, result: &FrameResult) {
        self.stats.frames += 1;
        let involved = result.boxes.iter().enumerate().filter(|(c, _)| pipeline.involved[*c]);
        self.stats.boxes += involved.map(|(_, b)| b.len()).sum::<usize>();
        self.stats.described_boxes += result.described_boxes;
        self.stats.unpairable_boxes += result.unpairable_boxes;
        for (c, k) in result.keypoints.iter().enumerate().filter(|(c, _)| pipeline.involved[*c]) {
            self.stats.keypoints.entry(pipeline.camera_names[c].clone()).or_default().add(*k as f64);
        }
        let frame = result.frame;
        let bird = |c: usize, b: usize| pipeline.truth_of(frame, c, b);
        let mut in_frame = MatchStats::default();
        for p in &result.pairs {
            let s = pair_stats(p, &bird);
            let key = format!("{},{}", pipeline.camera_names[p.camera_a], pipeline.camera_names[p.camera_b]);
            self.pair_counts.entry(key).or_default().add(&s);
            self.all.add(&s);
            in_frame.add(&s);
        }
        self.frames.push(FrameStatsRow {
            frame,
            keypoints: result
                .keypoints
                .iter()
                .enumerate()
                .filter(|(c, _)| pipeline.involved[*c])
                .map(|(_, k)| *k)
                .sum(),
            matches: in_frame.initial,
            kept: in_frame.kept,
            rejected_landmark: in_frame.rejected_landmark,
            rejected_epipolar: in_frame.rejected_epipolar,
            rejected_both: in_frame.rejected_both,
            rejected_cluster: in_frame.rejected_cluster,
        });
        self.observations.add(&observation_stats(&result.observations, &bird));
        let birds: Vec<BirdObservation> =
            result.birds.iter().map(|b| BirdObservation { views: b.views.clone() }).collect();
        self.birds.add(&observation_stats(&birds, &bird));
    }

    pub fn finish(mut self, pipeline: &Pipeline) -> crate::matching::RunMatchStats {
        use crate::matching::stats::PairReport;
        self.stats.pairs = self.pair_counts.into_iter().map(|(k, v)| (k, PairReport::from_counts(v))).collect();
        self.stats.all_pairs = PairReport::from_counts(self.all);
        self.stats.observations = self.observations;
        self.stats.birds = self.birds;
        self.stats.warnings = pipeline.warnings.clone();
        self.stats
    }
}
