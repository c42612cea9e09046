//! A whole run of the engine over a frame range — detections, masks, features, matching,
//! rejection, clustering, triangulation, tracking — frame by frame with bounded memory, writing a
//! run folder (see `project::layout`). Shared by `aviary run` (which draws a progress bar) and the
//! desktop app (which runs it on a thread of its own): progress goes to a callback and a flag
//! cancels it between frames. With ground truth in the project (`gt_3d.csv`, as `aviary synth`
//! writes) the summary also holds the tracking metrics.

use super::{FrameReader, FrameResult, Pipeline, SharedBoxes, StatsAccumulator};
use crate::calib::CalibrationSet;
use crate::detect::Detection;
use crate::project::layout::RunLayout;
use crate::project::Project;
use crate::track::vote::{vote_variants, VoteReference, VoteVariant, VoterLabels};
use crate::track::{BirdObservation3d, BoxObservation, BoxRef, FrameObservations, SingleViewObservation, Tracker};
use crate::{Error, Result};
use nalgebra::{Point2, Point3};
use serde::Serialize;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// How far a run has come.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunProgress {
    /// Frames tracked, those of the identity vote's passes included (each pass counts the run's
    /// frames again).
    pub frames_done: usize,
    pub frames_total: usize,
    /// In the identity vote's passes (after the run's own tracking): passes finished, passes.
    pub vote_passes: Option<(usize, usize)>,
}

/// What a run wrote, for the caller to report.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The run folder.
    pub dir: PathBuf,
    pub frames: Range<usize>,
    pub tracks: usize,
    pub id_switch_candidates: usize,
    /// The review events they form.
    pub id_switch_events: usize,
    pub matching: crate::matching::RunMatchStats,
    pub evaluation: Option<crate::eval::EvalReport>,
    /// What the identity vote did (`tracking.identity_vote`).
    pub vote: Option<crate::track::vote::VoteSummary>,
    /// What naming by leg bands did (`tracking.band_identity`, with a roster and readings).
    pub bands: Option<crate::track::bands::BandSummary>,
    /// Damaged or missing video, per camera (also in summary.json as `video_problems`); empty
    /// when every frame of every camera decoded.
    pub video_problems: Vec<VideoProblem>,
}

/// A camera whose video could not give every frame of the run: frames that failed to decode (the
/// run went on without that camera's image there) or a clip shorter than the others' (the run
/// stopped at its end).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VideoProblem {
    pub camera: String,
    /// Project frames that could not be decoded (the run continued around them).
    pub damaged_frames: Vec<usize>,
    /// The first decoder error, naming the file and frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_error: Option<String>,
    /// When the clip is shorter than another camera's: its last project frame + 1, where the run
    /// (which needs every camera) ends.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clip_ends_at_frame: Option<usize>,
}

impl std::fmt::Display for VideoProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "camera '{}':", self.camera)?;
        if let Some(end) = self.clip_ends_at_frame {
            write!(f, " its clip ends at frame {end}, before the other cameras' (the run stops there);")?;
        }
        if !self.damaged_frames.is_empty() {
            write!(
                f,
                " {} frame(s) could not be decoded and were run without this camera: {}",
                self.damaged_frames.len(),
                frame_ranges(&self.damaged_frames)
            )?;
            if let Some(e) = &self.first_error {
                write!(f, " (first error: {e})")?;
            }
        }
        Ok(())
    }
}

/// `[1, 2, 3, 7]` → `1..4, 7` (ranges end-exclusive, as `--frames` takes them).
fn frame_ranges(frames: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < frames.len() {
        let mut j = i;
        while j + 1 < frames.len() && frames[j + 1] == frames[j] + 1 {
            j += 1;
        }
        parts.push(if j == i { frames[i].to_string() } else { format!("{}..{}", frames[i], frames[j] + 1) });
        i = j + 1;
    }
    parts.join(", ")
}

/// The message of the error a cancelled run returns.
pub const CANCELLED: &str = "the run was cancelled";

/// Whether an error is the one a cancelled run returns.
pub fn is_cancelled(error: &Error) -> bool {
    matches!(error, Error::Usage(m) if m == CANCELLED)
}

/// Converts the engine's frame result to the tracker's input.
pub fn observations(result: &FrameResult, cameras: &[crate::geometry::Camera]) -> FrameObservations {
    FrameObservations {
        frame: result.frame as i64,
        birds: result
            .birds
            .iter()
            .map(|b| BirdObservation3d {
                position_m: Point3::from(b.position_m),
                reprojection_px: b.residuals_px.clone(),
                n_views: b.views.len(),
                sources: b.views.iter().map(|&(c, i)| BoxRef { camera_index: c, box_index: i }).collect(),
            })
            .collect(),
        single_view: result
            .singles
            .iter()
            .map(|s| {
                SingleViewObservation::new(
                    &cameras[s.camera_index],
                    BoxRef { camera_index: s.camera_index, box_index: s.box_index },
                    Point2::new(s.pixel[0], s.pixel[1]),
                )
            })
            .collect(),
        boxes: box_observations(&result.boxes),
    }
}

/// Every camera's detection boxes of a frame as the tracker takes them (`boxes[c][i]`: camera c's
/// box i).
pub fn box_observations(boxes: &[Vec<Detection>]) -> Vec<BoxObservation> {
    boxes
        .iter()
        .enumerate()
        .flat_map(|(c, boxes)| {
            boxes.iter().enumerate().map(move |(i, d)| {
                let centre = d.centre_px();
                BoxObservation {
                    source: BoxRef { camera_index: c, box_index: i },
                    pixel: Point2::new(centre[0], centre[1]),
                    min_side_px: d.width_px().min(d.height_px()),
                    min_px: Point2::new(d.xmin, d.ymin),
                    max_px: Point2::new(d.xmax, d.ymax),
                }
            })
        })
        .collect()
}

/// One frame through the engine and the tracker as a run drives them: the live tracks first claim
/// the boxes their predictions project onto ([`Tracker::claim_frame`]); then SIFT describes only
/// the boxes that can still change something ([`Pipeline::process_unclaimed`]): not those a track
/// claimed (unless `tracking.sift_claimed_boxes` is on, or claiming or `matching.centre_fill_in`
/// is off) and not those no box of another view could pair with ([`Pipeline::unpairable_boxes`],
/// unless `matching.sift_unpairable_boxes`). The frame's birds and single views then complete the
/// tracker's frame. `times` gets the stages' thread-CPU time (the tracker's in `tracking_secs`)
/// when given.
pub fn track_frame(
    pipeline: &mut Pipeline,
    tracker: &mut Tracker,
    cameras: &[crate::geometry::Camera],
    frame: usize,
    images: &[Option<opencv::core::Mat>],
    times: Option<&mut super::StageTimes>,
) -> Result<FrameResult> {
    track_frame_as(pipeline, tracker, cameras, frame, frame as i64, images, times)
}

/// As [`track_frame`], the tracker told the frame is `tracker_frame` (a backward pass of the
/// identity vote numbers the frames last to first, as the tracker needs them increasing).
fn track_frame_as(
    pipeline: &mut Pipeline,
    tracker: &mut Tracker,
    cameras: &[crate::geometry::Camera],
    frame: usize,
    tracker_frame: i64,
    images: &[Option<opencv::core::Mat>],
    mut times: Option<&mut super::StageTimes>,
) -> Result<FrameResult> {
    let mut lap = crate::bench::Lap::start(times.is_some());
    let boxes = pipeline.frame_boxes(frame);
    let claims = tracker.claim_frame(tracker_frame, &box_observations(&boxes))?;
    let mut tracking_secs = lap.take();
    // Without the centre fill-in a claimed box without keypoints could not be paired with the
    // other views at all: SIFT then describes every box.
    let matching = &pipeline.config.matching;
    let tracking = &pipeline.config.tracking;
    let skip_claimed = tracking.claim_boxes && !tracking.sift_claimed_boxes && matching.centre_fill_in;
    let unpairable = if matching.box_centre_association || matching.sift_unpairable_boxes {
        Vec::new()
    } else {
        pipeline.unpairable_boxes(&boxes, images)
    };
    let is_unpairable = |c: usize, b: usize| unpairable.get(c).and_then(|row| row.get(b)).copied().unwrap_or(false);
    let is_claimed = |c: usize, b: usize| skip_claimed && claims.is_claimed(c, b);
    let unpairable_boxes = (0..boxes.len())
        .map(|c| (0..boxes[c].len()).filter(|&b| is_unpairable(c, b) && !is_claimed(c, b)).count())
        .sum();
    let skip = |c: usize, b: usize| is_claimed(c, b) || is_unpairable(c, b);
    let skipped: Option<&(dyn Fn(usize, usize) -> bool + Sync)> =
        (skip_claimed || unpairable_boxes > 0).then_some(&skip);
    let mut result = pipeline.process_unclaimed(frame, images, skipped, times.as_deref_mut())?;
    result.unpairable_boxes = unpairable_boxes;
    let mut lap = crate::bench::Lap::start(times.is_some());
    let obs = observations(&result, cameras);
    tracker.complete_frame(claims, &obs.birds, &obs.single_view)?;
    tracking_secs += lap.take();
    if let Some(t) = times {
        t.tracking_secs += tracking_secs;
    }
    Ok(result)
}

/// A tracker with `params`' tracking and triangulation settings, its tracks' older points kept in
/// `spill_dir` (the system's temporary folder when `None`).
fn new_tracker(
    params: &crate::config::EngineConfig,
    fps: f64,
    cameras: &[crate::geometry::Camera],
    spill_dir: Option<&Path>,
) -> Result<Tracker> {
    let tracker = Tracker::new(&params.tracking, fps, cameras.to_vec())?.with_triangulation(&params.triangulation);
    Ok(match spill_dir {
        Some(dir) => tracker.with_spill_dir(dir),
        None => tracker,
    })
}

/// One pass of the identity vote over `range` (see [`crate::track::vote`]): `variant`'s
/// settings on box centres over the run's boxes `boxes`, the frames in its direction, paired
/// with the run's points `reference` as it finishes; `tick` hears after every frame, and the
/// pass stops (as cancelled) once `stop` says so.
#[allow(clippy::too_many_arguments)]
fn vote_pass(
    project: &Project,
    variant: &VoteVariant,
    fps: f64,
    cameras: &[crate::geometry::Camera],
    range: Range<usize>,
    spill_dir: Option<&Path>,
    (boxes, reference): (&SharedBoxes, &VoteReference),
    stop: &dyn Fn() -> bool,
    tick: &dyn Fn(),
) -> Result<VoterLabels> {
    let mut project = project.clone();
    project.spec.params = variant.params.clone();
    let mut pipeline = Pipeline::sharing_boxes(&project, boxes)?;
    let mut tracker = new_tracker(&project.spec.params, fps, cameras, spill_dir)?;
    // A backward pass numbers frame f as first + last − f.
    let (first, last) = (range.start as i64, range.end as i64 - 1);
    let as_tracked = |f: i64| if variant.backward { first + last - f } else { f };
    let frames: Vec<usize> = if variant.backward { range.rev().collect() } else { range.collect() };
    for frame in frames {
        if stop() {
            return Err(Error::Usage(CANCELLED.into()));
        }
        track_frame_as(&mut pipeline, &mut tracker, cameras, frame, as_tracked(frame as i64), &[], None)?;
        tick();
    }
    Ok(reference.pair(&tracker.finish()?.trajectories, as_tracked))
}

/// The identity vote's passes ([`vote_variants`] of the project's parameters), as many at once
/// as the machine has cores, on the run's boxes `boxes` (held once), each paired with the run's
/// points `reference` when it finishes (its own points are dropped then); `progress` hears after every frame of every pass, counting on
/// from `done`. A pass that fails stops the others.
#[allow(clippy::too_many_arguments)]
fn vote_passes(
    project: &Project,
    fps: f64,
    cameras: &[crate::geometry::Camera],
    range: Range<usize>,
    spill_dir: Option<&Path>,
    inputs: (&SharedBoxes, &VoteReference),
    cancel: &AtomicBool,
    (mut done, total): (usize, usize),
    progress: &mut dyn FnMut(RunProgress),
) -> Result<Vec<VoterLabels>> {
    let variants = vote_variants(&project.spec.params);
    let workers = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(variants.len()).max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let results: Vec<std::sync::Mutex<Option<Result<VoterLabels>>>> =
        variants.iter().map(|_| std::sync::Mutex::new(None)).collect();
    // Per frame of a pass `false`, and `true` once a pass is over.
    let (tx, rx) = crossbeam_channel::unbounded::<bool>();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let tx = tx.clone();
            let (next, results, variants, range, failed) = (&next, &results, &variants, range.clone(), &failed);
            scope.spawn(move || loop {
                let stop = || cancel.load(Ordering::Relaxed) || failed.load(Ordering::Relaxed);
                if stop() {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(variant) = variants.get(i) else { break };
                let tick = || {
                    let _ = tx.send(false);
                };
                let outcome = vote_pass(project, variant, fps, cameras, range.clone(), spill_dir, inputs, &stop, &tick);
                match &outcome {
                    Ok(_) => {
                        let _ = tx.send(true);
                    }
                    Err(e) if !is_cancelled(e) => failed.store(true, Ordering::Relaxed),
                    Err(_) => {}
                }
                if let Ok(mut slot) = results[i].lock() {
                    *slot = Some(outcome);
                }
            });
        }
        drop(tx);
        let mut passes_done = 0;
        progress(RunProgress { frames_done: done, frames_total: total, vote_passes: Some((0, variants.len())) });
        for pass_over in rx {
            if pass_over {
                passes_done += 1;
            } else {
                done += 1;
            }
            let vote_passes = Some((passes_done, variants.len()));
            progress(RunProgress { frames_done: done, frames_total: total, vote_passes });
        }
    });
    if cancel.load(Ordering::Relaxed) {
        return Err(Error::Usage(CANCELLED.into()));
    }
    let mut voters = Vec::with_capacity(variants.len());
    let mut unfinished = false;
    for (slot, variant) in results.into_iter().zip(&variants) {
        match slot.into_inner().ok().flatten() {
            Some(Ok(labels)) => voters.push(labels),
            // Stopped (or never started) because another pass failed: that one's error is returned.
            Some(Err(e)) if is_cancelled(&e) => unfinished = true,
            None => unfinished = true,
            Some(Err(e)) => {
                let direction = if variant.backward { "backward" } else { "forward" };
                return Err(Error::Usage(format!("identity vote, {direction} pass with {}: {e}", variant.label)));
            }
        }
    }
    if unfinished {
        return Err(Error::Usage("identity vote: a pass did not finish".into()));
    }
    Ok(voters)
}

#[derive(Serialize)]
struct RunSummary<'a> {
    project: &'a str,
    frames: [usize; 2],
    /// The cameras this run used, and those the project left out of runs.
    cameras: Vec<&'a str>,
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    cameras_left_out: &'a [String],
    matching: &'a crate::matching::RunMatchStats,
    tracking: &'a crate::track::TrackingSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    evaluation: Option<crate::eval::EvalReport>,
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    video_problems: &'a [VideoProblem],
}

/// The frame reader a run needs (none on the SIFT-free path), the requested range clipped to the
/// frames every camera has, and that number of frames.
fn open_frames(
    project: &Project,
    pipeline: &Pipeline,
    frames: Option<Range<usize>>,
) -> Result<(Option<FrameReader>, Range<usize>, usize)> {
    let reader = if pipeline.needs_images() { Some(FrameReader::open(project)?) } else { None };
    let available = match &reader {
        Some(r) => r.frame_count(),
        None => {
            pipeline.detections.iter().filter_map(|d| d.frames.keys().next_back().map(|f| f + 1)).max().unwrap_or(0)
        }
    };
    let range = frames.unwrap_or(0..available);
    Ok((reader, range.start.min(available)..range.end.min(available), available))
}

/// The project's synchronized frame count as a run sees it (decoded sources, or the detections on
/// the SIFT-free path).
pub fn available_frames(project: &Project) -> Result<usize> {
    let project = &project.for_runs()?;
    let pipeline = Pipeline::new(project, None)?;
    Ok(open_frames(project, &pipeline, None)?.2)
}

/// Runs the engine on an opened project (its parameters as given) over `frames` (all when
/// `None`), writing the run folder `out` (default `PROJECT/runs/run-YYYYMMDD-HHMMSS`).
/// `progress` hears after every frame; setting `cancel` stops the run before the next frame with
/// the [`CANCELLED`] error and nothing written.
pub fn run_engine(
    project: &Project,
    frames: Option<Range<usize>>,
    out: Option<PathBuf>,
    progress: &mut dyn FnMut(RunProgress),
    cancel: &AtomicBool,
) -> Result<RunOutcome> {
    let left_out: Vec<String> = project.cameras_out_of_runs().into_iter().map(String::from).collect();
    let project = &project.for_runs()?;
    let layout = project.layout();
    let calibration = if layout.calibration.exists() {
        CalibrationSet::load(&layout.calibration)?
    } else {
        CalibrationSet::default()
    };
    let missing: Vec<&str> = project
        .spec
        .cameras
        .iter()
        .filter(|c| calibration.camera(&c.name).is_none())
        .map(|c| c.name.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(Error::Calibration(format!(
            "cameras without calibration: {} — calibrate them (aviary calibrate …) before a run ({}), or leave them out of runs (`in_runs = false` in project.toml, `aviary run --cameras`, or the Run panel)",
            missing.join(", "),
            layout.calibration.display()
        )));
    }
    // Every camera has one (checked above), so these are the project's cameras in order.
    let cameras: Vec<_> = project.spec.cameras.iter().filter_map(|c| calibration.camera(&c.name).cloned()).collect();
    let mut pipeline = Pipeline::new(project, None)?;
    // Read (and checked) before the frames, so that a damaged file stops the run at once.
    let bands = if project.spec.params.tracking.band_identity { band_readings(project)? } else { None };
    let requested_end = frames.as_ref().map(|f| f.end);
    let (reader, range, available) = open_frames(project, &pipeline, frames)?;
    // A clip shorter than another camera's limits the run: say so rather than stop silently.
    let mut problems: Vec<VideoProblem> = project
        .spec
        .cameras
        .iter()
        .map(|c| VideoProblem {
            camera: c.name.clone(),
            damaged_frames: Vec::new(),
            first_error: None,
            clip_ends_at_frame: None,
        })
        .collect();
    if let Some(r) = &reader {
        let counts = r.camera_frame_counts();
        let longest = counts.iter().copied().max().unwrap_or(0);
        let wanted_end = requested_end.unwrap_or(longest);
        for (c, &n) in counts.iter().enumerate() {
            if n < longest && n < wanted_end {
                problems[c].clip_ends_at_frame = Some(n);
            }
        }
    }
    if range.is_empty() {
        return Err(Error::Usage(format!("no frames to run: the project has {available} synchronized frames")));
    }
    let fps = project.spec.cameras.first().map(|c| c.fps).unwrap_or(30.0);
    let run_dir = out.unwrap_or_else(|| layout.runs_dir.join(run_id()));
    let run = RunLayout::new(&run_dir);
    // The tracks' older points wait beside the run folder (an unlinked file, gone with the run).
    let spill_dir = run_dir.parent().filter(|p| !p.as_os_str().is_empty());
    let mut tracker = new_tracker(&project.spec.params, fps, &cameras, spill_dir)?;
    let mut stats = StatsAccumulator::default();
    let vote = project.spec.params.tracking.identity_vote;
    let passes = if vote { vote_variants(&project.spec.params).len() } else { 0 };
    let total = range.len() * (1 + passes);
    progress(RunProgress { frames_done: 0, frames_total: total, vote_passes: None });
    let mut reader = reader.map(|r| r.prefetch(range.clone(), crate::pipeline::PREFETCH_DEPTH));
    for (done, frame) in range.clone().enumerate() {
        if cancel.load(Ordering::Relaxed) {
            return Err(Error::Usage(CANCELLED.into()));
        }
        let images = match &mut reader {
            Some(r) => {
                let (images, damaged) = r.read_lenient(frame)?;
                for d in damaged {
                    let p = &mut problems[d.camera_index];
                    p.damaged_frames.push(d.frame);
                    p.first_error.get_or_insert(d.message);
                }
                images
            }
            None => Vec::new(),
        };
        let result = track_frame(&mut pipeline, &mut tracker, &cameras, frame, &images, None)?;
        if let Some(r) = &reader {
            r.recycle(images);
        }
        stats.add(&pipeline, &result);
        progress(RunProgress { frames_done: done + 1, frames_total: total, vote_passes: None });
    }
    let mut tracking = tracker.finish()?;
    if vote {
        let done = (range.len(), total);
        let reference = VoteReference::new(&tracking.trajectories, project.spec.params.tracking.identity_vote_match_m);
        let boxes = pipeline.shared_boxes();
        let inputs = (&boxes, &reference);
        let voters = vote_passes(project, fps, &cameras, range.clone(), spill_dir, inputs, cancel, done, progress)?;
        drop(reference);
        tracking = tracking.relinked_by_vote(&voters, &project.spec.params.tracking);
    }
    if let Some((roster, readings)) = bands {
        let inputs = crate::track::bands::BandInputs {
            cameras: &cameras,
            detections: pipeline.detections.iter().map(|d| d.as_ref()).collect(),
            readings,
            frame_offsets: pipeline.frame_offsets.clone(),
            roster: &roster,
        };
        tracking = tracking.named_by_bands(&inputs, &project.spec.params.tracking);
    }
    let frame_stats = std::mem::take(&mut stats.frames);
    let matching = stats.finish(&pipeline);
    std::fs::create_dir_all(&run.dir).map_err(|source| Error::Write { path: run.dir.clone(), source })?;
    let run_toml = toml::to_string_pretty(&project.spec.params).map_err(|e| Error::Usage(e.to_string()))?;
    crate::io::write_atomic(
        &run.run_config,
        format!("# aviary run of project '{}', frames {}..{}\n{run_toml}", project.spec.name, range.start, range.end)
            .as_bytes(),
    )?;
    tracking.write(&run)?;
    crate::io::write_csv(&run.frame_stats, &frame_stats)?;
    crate::track::output::write_tracks_2d(&run, &tracking.trajectories, &cameras)?;
    let gt_path = project.root.join("gt_3d.csv");
    let evaluation = if gt_path.exists() {
        let gt = crate::track::output::read_point_table(&gt_path, "bird_id")?;
        let gt: Vec<_> = gt.into_iter().filter(|r| range.contains(&(r.frame.max(0) as usize))).collect();
        // The rows just written (a run too short for any track has none to read back).
        let pred = crate::track::corrections::point_records(&tracking.rows());
        Some(crate::eval::evaluate_points(&gt, &pred, 0.1, fps))
    } else {
        None
    };
    problems.retain(|p| !p.damaged_frames.is_empty() || p.clip_ends_at_frame.is_some());
    let summary = RunSummary {
        project: &project.spec.name,
        frames: [range.start, range.end],
        cameras: project.spec.cameras.iter().map(|c| c.name.as_str()).collect(),
        cameras_left_out: &left_out,
        matching: &matching,
        tracking: &tracking.summary,
        evaluation,
        video_problems: &problems,
    };
    let json = serde_json::to_vec_pretty(&summary)
        .map_err(|e| Error::Write { path: run.summary.clone(), source: std::io::Error::other(e.to_string()) })?;
    crate::io::write_atomic(&run.summary, &json)?;
    let evaluation = summary.evaluation;
    Ok(RunOutcome {
        dir: run.dir,
        frames: range,
        tracks: tracking.summary.tracks,
        id_switch_candidates: tracking.id_switch_candidates.len(),
        id_switch_events: tracking.summary.id_switch_events,
        vote: tracking.summary.vote.clone(),
        bands: tracking.summary.bands.clone(),
        matching,
        evaluation,
        video_problems: problems,
    })
}

/// The project's roster (`birds.csv`) and its cameras' band readings
/// (`detections/<camera>_bands.csv`), when it has the roster and at least one camera's readings.
pub fn band_readings(
    project: &Project,
) -> Result<Option<(crate::track::bands::Roster, Vec<Option<crate::track::bands::BandReadings>>)>> {
    let layout = project.layout();
    let roster_path = project.root.join("birds.csv");
    let paths: Vec<PathBuf> =
        project.spec.cameras.iter().map(|c| layout.detections_dir.join(format!("{}_bands.csv", c.name))).collect();
    if !roster_path.exists() || !paths.iter().any(|p| p.exists()) {
        return Ok(None);
    }
    let roster = crate::track::bands::Roster::load(&roster_path)?;
    let readings = paths
        .iter()
        .map(|p| p.exists().then(|| crate::track::bands::BandReadings::load(p)).transpose())
        .collect::<Result<Vec<_>>>()?;
    Ok(Some((roster, readings)))
}

/// A run id from the wall clock: `run-YYYYMMDD-HHMMSS` (UTC).
pub fn run_id() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let days = secs / 86_400;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (proleptic Gregorian).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!("run-{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem % 3600 / 60, rem % 60)
}
