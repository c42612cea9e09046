//! Stitching the chunks into one run: track identities are linked across each chunk boundary by
//! a global one-to-one assignment on the overlap both chunks ran, then every chunk contributes
//! the rows of the frames it owns (its core), under the linked identities.
//!
//! Both chunks triangulate the same detections, so where they follow one bird their rows agree
//! to millimetres; where one chunk's tracker switched birds, the two tracks part. Link score of
//! a left track `a` and a right track `b`: over the overlap frames where both have a row within
//! `stitch_max_distance_m` of each other (d), Σ (1 − d / `stitch_max_distance_m`) · w(frame),
//! with w falling linearly from 1 at the cut to ≈ 0 at the ends of the overlap (the identity
//! passes from `a` to `b` at the cut, so agreement there matters most). A pair may link only
//! with at least `stitch_min_shared_frames` agreeing frames; the assignment (Kuhn–Munkres)
//! maximises the total score. Tracks left unlinked end (left) or begin (right) an identity at the
//! boundary.
//!
//! The outputs are those of `aviary run` (`trajectories.csv`, `id_switch_candidates.csv`,
//! `tracks_2d/`, `run.toml`, `summary.json`, with the evaluation against `gt_3d.csv` when the
//! project has it), written into a temporary folder and renamed to `BATCH_DIR/stitched`; and
//! `stitch_report.json`: missing and failed chunks with the commands that re-run them, and the
//! links made at each boundary.

use super::chunk::{chunk_statuses, ChunkState};
use super::manifest::{Batch, ChunkSpec};
use crate::calib::CalibrationSet;
use crate::config::BatchConfig;
use crate::io::{write_atomic, write_csv};
use crate::project::layout::RunLayout;
use crate::track::output::{read_switch_candidates, write_switch_candidates, PointRecord};
use crate::track::switches::{find_candidates, group_into_events};
use crate::track::{IdSwitchCandidate, PointSource, SwitchKind, TrackPoint, Trajectory};
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Options of `aviary batch stitch`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StitchOptions {
    /// Stitch even though the project's inputs changed since planning.
    pub ignore_project_changes: bool,
    /// Stitch the chunks that are done even though others are missing or failed.
    pub allow_missing: bool,
}

/// A chunk stitch could not use.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct UnusableChunk {
    pub index: usize,
    /// `missing`, `failed` or `invalid`.
    pub state: String,
    pub reason: Option<String>,
}

/// The links made at one chunk boundary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundaryReport {
    pub left_chunk: usize,
    pub right_chunk: usize,
    /// First frame owned by the right chunk.
    pub cut_frame: usize,
    /// Frames both chunks ran, `[start, end)`.
    pub overlap: [usize; 2],
    /// Tracks with rows in the overlap, left and right.
    pub left_tracks: usize,
    pub right_tracks: usize,
    pub links: usize,
    /// Mean over the links of their mean distance, metres.
    pub mean_link_distance_m: Option<f64>,
    /// The largest link's mean distance, metres.
    pub max_link_distance_m: Option<f64>,
}

/// `stitch_report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StitchReport {
    pub chunks: usize,
    pub done: usize,
    /// Missing, failed and invalid chunks; re-run them with the commands in `rerun`.
    pub unusable: Vec<UnusableChunk>,
    pub rerun: Vec<String>,
    /// Project inputs changed since planning (stitched anyway only with --force).
    pub project_changed: Vec<String>,
    pub boundaries: Vec<BoundaryReport>,
    /// The stitched run folder, when one was written.
    pub stitched: Option<PathBuf>,
    pub tracks: usize,
    pub id_switch_candidates: usize,
    pub idf1: Option<f64>,
}

/// One chunk's tracks, by the chunk's track id, each sorted by frame.
struct ChunkTracks {
    spec: ChunkSpec,
    tracks: BTreeMap<u64, Vec<PointRecord>>,
    gap_links: Vec<IdSwitchCandidate>,
}

fn load_chunk(batch: &Batch, spec: &ChunkSpec) -> Result<ChunkTracks> {
    let run = RunLayout::new(&batch.layout.chunk(spec.index));
    let mut tracks: BTreeMap<u64, Vec<PointRecord>> = BTreeMap::new();
    for r in crate::track::read_trajectories(&run.trajectories)? {
        tracks.entry(r.id).or_default().push(r);
    }
    let gap_links = read_switch_candidates(&run.id_switch_candidates)?
        .into_iter()
        .filter(|c| c.kind == SwitchKind::GapLink)
        .collect();
    Ok(ChunkTracks { spec: *spec, tracks, gap_links })
}

/// A link of a left and a right track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackLink {
    pub left_track: u64,
    pub right_track: u64,
    /// Overlap frames where the two agree (within `stitch_max_distance_m`).
    pub shared_frames: usize,
    /// Their mean distance over those frames, metres.
    pub mean_distance_m: f64,
}

/// Links the tracks of two chunks on the frames `overlap`, whose right chunk owns the frames from
/// `cut` (see the module doc); returns the links and the number of tracks on each side with rows
/// in the overlap.
pub fn link_tracks(
    left: &BTreeMap<u64, Vec<PointRecord>>,
    right: &BTreeMap<u64, Vec<PointRecord>>,
    overlap: std::ops::Range<i64>,
    cut: i64,
    cfg: &BatchConfig,
) -> (Vec<TrackLink>, usize, usize) {
    let in_overlap = |tracks: &BTreeMap<u64, Vec<PointRecord>>| -> Vec<(u64, HashMap<i64, nalgebra::Point3<f64>>)> {
        tracks
            .iter()
            .map(|(&id, pts)| {
                (id, pts.iter().filter(|p| overlap.contains(&p.frame)).map(|p| (p.frame, p.position_m)).collect())
            })
            .filter(|(_, m): &(u64, HashMap<_, _>)| !m.is_empty())
            .collect()
    };
    let l = in_overlap(left);
    let r = in_overlap(right);
    let max_d = cfg.stitch_max_distance_m;
    // Frames at the cut count fully, those at the ends of the overlap barely: the stitched
    // identity passes from the left track to the right one at the cut.
    let reach = ((overlap.end - overlap.start) as f64 / 2.0).max(1.0) + 1.0;
    let weight = |f: i64| 1.0 - ((f - cut) as f64 + 0.5).abs() / reach;
    let mut stats = vec![vec![None; r.len()]; l.len()];
    let scores: Vec<Vec<i64>> = l
        .iter()
        .enumerate()
        .map(|(i, (_, a))| {
            r.iter()
                .enumerate()
                .map(|(j, (_, b))| {
                    let agreeing: Vec<(i64, f64)> = a
                        .iter()
                        .filter_map(|(f, p)| b.get(f).map(|q| (*f, (p - q).norm())))
                        .filter(|(_, d)| *d <= max_d)
                        .collect();
                    if agreeing.len() < cfg.stitch_min_shared_frames.max(1) as usize {
                        return 0;
                    }
                    let mean = agreeing.iter().map(|(_, d)| d).sum::<f64>() / agreeing.len() as f64;
                    stats[i][j] = Some((agreeing.len(), mean));
                    let score: f64 = agreeing.iter().map(|(f, d)| (1.0 - d / max_d) * weight(*f).max(0.0)).sum();
                    (score * 1e6).round() as i64 + 1
                })
                .collect()
        })
        .collect();
    let links = crate::matching::assign::max_assignment(&scores)
        .into_iter()
        .filter_map(|(i, j)| {
            stats[i][j].map(|(shared_frames, mean_distance_m)| TrackLink {
                left_track: l[i].0,
                right_track: r[j].0,
                shared_frames,
                mean_distance_m,
            })
        })
        .collect();
    (links, l.len(), r.len())
}

fn track_point(r: &PointRecord) -> TrackPoint {
    TrackPoint {
        frame: r.frame,
        position_m: r.position_m,
        velocity_m_per_s: r.velocity_m_per_s.unwrap_or_else(Vector3::zeros),
        n_views: r.n_views.unwrap_or(0),
        reproj_px: r.reproj_px,
        // The file keeps no source; a row without views was coasted or bridged (what the
        // ID-switch review treats as uncertain), any other was observed.
        source: if r.n_views.unwrap_or(0) == 0 { PointSource::Coasted } else { PointSource::Triangulated },
        observed: Vec::new(),
    }
}

#[derive(Serialize)]
struct StitchedTracking {
    tracks: usize,
    rows: usize,
    /// Rows without views (coasted or bridged).
    unobserved_rows: usize,
    mean_track_secs: f64,
    longest_track_secs: f64,
    id_switch_candidates: usize,
    id_switch_events: usize,
    boundary_links: usize,
    /// What naming by leg bands did over the stitched span (absent when not done).
    #[serde(skip_serializing_if = "Option::is_none")]
    bands: Option<crate::track::bands::BandSummary>,
}

#[derive(Serialize)]
struct BatchSection<'a> {
    chunks: usize,
    chunk_frames: usize,
    overlap_frames: usize,
    stitched_chunks: Vec<usize>,
    unusable_chunks: Vec<usize>,
    project_hash: &'a str,
    boundaries: &'a [BoundaryReport],
}

#[derive(Serialize)]
struct StitchSummary<'a> {
    project: &'a str,
    frames: [usize; 2],
    batch: BatchSection<'a>,
    tracking: StitchedTracking,
    /// Each stitched chunk's matching statistics (over its run range, overlap included).
    chunk_matching: Vec<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    evaluation: Option<crate::eval::EvalReport>,
}

fn shell_word(s: &str) -> String {
    shlex::try_quote(s).map(|c| c.into_owned()).unwrap_or_else(|_| format!("{s:?}"))
}

/// Stitches the batch in `dir`; writes `stitch_report.json` always and `stitched/` when it can.
pub fn stitch(dir: &Path, options: StitchOptions) -> anyhow::Result<StitchReport> {
    let batch = Batch::open(dir)?;
    let layout = &batch.layout;
    let statuses = chunk_statuses(&batch);
    let unusable: Vec<UnusableChunk> = statuses
        .iter()
        .filter_map(|s| match &s.state {
            ChunkState::Done => None,
            ChunkState::Missing => Some(UnusableChunk { index: s.index, state: "missing".into(), reason: None }),
            ChunkState::Failed { error } => {
                Some(UnusableChunk { index: s.index, state: "failed".into(), reason: Some(error.clone()) })
            }
            ChunkState::Invalid { reason } => {
                Some(UnusableChunk { index: s.index, state: "invalid".into(), reason: Some(reason.clone()) })
            }
        })
        .collect();
    let dir_word = shell_word(&layout.dir.to_string_lossy());
    let rerun = unusable
        .iter()
        .map(|u| {
            let force = if u.state == "invalid" { " --rerun" } else { "" };
            format!("aviary batch run {dir_word} --chunk {}{force}", u.index)
        })
        .collect();
    let project_changed = batch.changed_inputs()?;
    let mut report = StitchReport {
        chunks: statuses.len(),
        done: statuses.len() - unusable.len(),
        unusable,
        rerun,
        project_changed,
        boundaries: Vec::new(),
        stitched: None,
        tracks: 0,
        id_switch_candidates: 0,
        idf1: None,
    };
    let write_report = |report: &StitchReport| -> anyhow::Result<()> {
        write_atomic(&layout.stitch_report, &serde_json::to_vec_pretty(report)?)?;
        Ok(())
    };
    if !report.project_changed.is_empty() && !options.ignore_project_changes {
        write_report(&report)?;
        return Err(Error::Usage(format!(
            "the project changed since the batch was planned ({}): its chunks may not match it any more — plan a new \
             batch, or pass --force to stitch anyway",
            report.project_changed.join(", ")
        ))
        .into());
    }
    if !report.unusable.is_empty() && (!options.allow_missing || report.done == 0) {
        write_report(&report)?;
        let list: Vec<String> = report.unusable.iter().map(|u| format!("{} ({})", u.index, u.state)).collect();
        return Err(Error::Usage(format!(
            "{} of {} chunks are not done: {} — re-run them (e.g. `{}`), or pass --allow-missing to stitch the rest \
             (report: {})",
            report.unusable.len(),
            report.chunks,
            list.join(", "),
            report.rerun[0],
            layout.stitch_report.display()
        ))
        .into());
    }

    let project = batch.frozen_project()?;
    let cfg = &project.spec.params;
    let fps = batch.manifest.fps;
    let done: Vec<ChunkSpec> =
        batch.manifest.chunks.iter().filter(|c| statuses[c.index].state == ChunkState::Done).copied().collect();
    let chunks: Vec<ChunkTracks> = done.iter().map(|s| load_chunk(&batch, s)).collect::<Result<_>>()?;

    // Links at each boundary between adjacent chunks that are both done.
    let mut predecessor: Vec<HashMap<u64, u64>> = vec![HashMap::new(); chunks.len()];
    for k in 1..chunks.len() {
        let (l, r) = (&chunks[k - 1], &chunks[k]);
        if r.spec.index != l.spec.index + 1 {
            continue;
        }
        let overlap = r.spec.run[0]..l.spec.run[1];
        let (links, left_tracks, right_tracks) = link_tracks(
            &l.tracks,
            &r.tracks,
            overlap.start as i64..overlap.end as i64,
            r.spec.core[0] as i64,
            &cfg.batch,
        );
        let dists: Vec<f64> = links.iter().map(|x| x.mean_distance_m).collect();
        report.boundaries.push(BoundaryReport {
            left_chunk: l.spec.index,
            right_chunk: r.spec.index,
            cut_frame: r.spec.core[0],
            overlap: [overlap.start, overlap.end],
            left_tracks,
            right_tracks,
            links: links.len(),
            mean_link_distance_m: (!dists.is_empty()).then(|| dists.iter().sum::<f64>() / dists.len() as f64),
            max_link_distance_m: dists.iter().copied().reduce(f64::max),
        });
        predecessor[k] = links.iter().map(|x| (x.right_track, x.left_track)).collect();
    }

    // Identities: a chain of linked tracks. Each chunk owns its core, and the halves of the
    // overlaps towards neighbours that are missing.
    let mut global_of: Vec<HashMap<u64, usize>> = vec![HashMap::new(); chunks.len()];
    let mut identities: Vec<Vec<TrackPoint>> = Vec::new();
    for (k, chunk) in chunks.iter().enumerate() {
        let prev_done = k > 0 && chunks[k - 1].spec.index + 1 == chunk.spec.index;
        let next_done = k + 1 < chunks.len() && chunks[k + 1].spec.index == chunk.spec.index + 1;
        let own_start = if prev_done { chunk.spec.core[0] } else { chunk.spec.run[0] } as i64;
        let own_end = if next_done { chunk.spec.core[1] } else { chunk.spec.run[1] } as i64;
        for (&id, points) in &chunk.tracks {
            let gid = match predecessor[k].get(&id).and_then(|p| global_of[k - 1].get(p)) {
                Some(&g) => g,
                None => {
                    identities.push(Vec::new());
                    identities.len() - 1
                }
            };
            global_of[k].insert(id, gid);
            identities[gid].extend(points.iter().filter(|p| (own_start..own_end).contains(&p.frame)).map(track_point));
        }
    }
    let mut order: Vec<usize> = (0..identities.len()).filter(|&g| !identities[g].is_empty()).collect();
    for g in &order {
        identities[*g].sort_by_key(|p| p.frame);
    }
    order.sort_by_key(|&g| (identities[g][0].frame, identities[g].last().map(|p| p.frame), g));
    let final_id: HashMap<usize, u64> = order.iter().enumerate().map(|(i, &g)| (g, i as u64 + 1)).collect();
    let trajectories: Vec<Trajectory> = order
        .iter()
        .map(|&g| Trajectory { track_id: final_id[&g], points: std::mem::take(&mut identities[g]) })
        .collect();
    // Named after the roster's birds over the whole stitched span (each chunk's names were its
    // own, and linking renumbered them).
    let (trajectories, named) = name_stitched(&project, trajectories, &cfg.tracking, fps)?;

    // ID-switch candidates of the stitched tracks, plus the chunks' gap links in the frames each owns.
    let mut candidates = find_candidates(&trajectories, &[], &cfg.tracking, fps);
    for (k, chunk) in chunks.iter().enumerate() {
        let remap = |id: u64, frame: i64| {
            let id = global_of[k].get(&id).and_then(|g| final_id.get(g)).copied()?;
            match &named {
                Some(n) => n.new_id(id, frame),
                None => Some(id),
            }
        };
        for c in &chunk.gap_links {
            let owned = (chunk.spec.core[0] as i64..chunk.spec.core[1] as i64).contains(&c.frame);
            if let (true, Some(a)) = (owned, remap(c.track_a, c.frame)) {
                let b = c.track_b.and_then(|b| remap(b, c.frame));
                candidates.push(IdSwitchCandidate { track_a: a, track_b: b, ..c.clone() });
            }
        }
    }
    group_into_events(&mut candidates, cfg.tracking.switch_event_window_frames);

    // Write into a temporary folder, then rename into place.
    std::fs::create_dir_all(&layout.dir).map_err(|source| Error::Write { path: layout.dir.clone(), source })?;
    let temp = tempfile::Builder::new()
        .prefix(".tmp-stitched-")
        .tempdir_in(&layout.dir)
        .map_err(|source| Error::Write { path: layout.dir.clone(), source })?;
    let run = RunLayout::new(temp.path());
    crate::track::output::write_trajectories(&run.trajectories, &trajectories)?;
    write_switch_candidates(&run.id_switch_candidates, &candidates)?;
    write_tracks_2d(&project, &run, &trajectories)?;
    // Per-frame match statistics: each chunk's rows of the frames it owns (frame matching does not
    // depend on the frames before, so these are the rows a single run writes).
    let mut frame_stats: Vec<crate::pipeline::FrameStatsRow> = Vec::new();
    for s in &done {
        let path = RunLayout::new(&layout.chunk(s.index)).frame_stats;
        if path.exists() {
            let rows: Vec<crate::pipeline::FrameStatsRow> = crate::io::read_csv(&path)?;
            frame_stats.extend(rows.into_iter().filter(|r| (s.core[0]..s.core[1]).contains(&r.frame)));
        }
    }
    if !frame_stats.is_empty() {
        write_csv(&run.frame_stats, &frame_stats)?;
    }
    let frames = batch.manifest.frames;
    let params = toml::to_string_pretty(&project.spec.params).map_err(|e| Error::Usage(e.to_string()))?;
    write_atomic(
        &run.run_config,
        format!(
            "# aviary batch stitch of project '{}', frames {}..{}, {} chunks\n{params}",
            project.spec.name,
            frames[0],
            frames[1],
            done.len()
        )
        .as_bytes(),
    )?;
    let gt_path = project.root.join("gt_3d.csv");
    let evaluation = if gt_path.exists() {
        let gt = crate::track::output::read_point_table(&gt_path, "bird_id")?;
        let gt: Vec<_> = gt.into_iter().filter(|r| (frames[0] as i64..frames[1] as i64).contains(&r.frame)).collect();
        let pred = crate::track::read_trajectories(&run.trajectories)?;
        Some(crate::eval::evaluate_points(&gt, &pred, 0.1, fps))
    } else {
        None
    };
    let secs: Vec<f64> = trajectories.iter().map(|t| (t.last_frame() - t.first_frame() + 1) as f64 / fps).collect();
    let chunk_matching = done
        .iter()
        .map(|s| {
            let path = RunLayout::new(&layout.chunk(s.index)).summary;
            let v: serde_json::Value = crate::io::parse_json(&path, &crate::io::read_text(&path)?)?;
            Ok(v.get("matching").cloned().unwrap_or(serde_json::Value::Null))
        })
        .collect::<Result<Vec<_>>>()?;
    let summary = StitchSummary {
        project: &project.spec.name,
        frames,
        batch: BatchSection {
            chunks: batch.manifest.chunks.len(),
            chunk_frames: batch.manifest.chunk_frames,
            overlap_frames: batch.manifest.overlap_frames,
            stitched_chunks: done.iter().map(|c| c.index).collect(),
            unusable_chunks: report.unusable.iter().map(|u| u.index).collect(),
            project_hash: &batch.manifest.project_hash.digest,
            boundaries: &report.boundaries,
        },
        tracking: StitchedTracking {
            tracks: trajectories.len(),
            rows: trajectories.iter().map(|t| t.points.len()).sum(),
            unobserved_rows: trajectories.iter().flat_map(|t| &t.points).filter(|p| p.n_views == 0).count(),
            mean_track_secs: if secs.is_empty() { 0.0 } else { secs.iter().sum::<f64>() / secs.len() as f64 },
            longest_track_secs: secs.iter().copied().fold(0.0, f64::max),
            id_switch_candidates: candidates.len(),
            id_switch_events: crate::track::switches::review_events(&candidates).len(),
            boundary_links: report.boundaries.iter().map(|b| b.links).sum(),
            bands: named.as_ref().map(|n| n.summary.clone()),
        },
        chunk_matching,
        evaluation,
    };
    write_atomic(&run.summary, &serde_json::to_vec_pretty(&summary)?)?;
    let temp = temp.keep();
    let aside = layout.dir.join(format!(".old-stitched-{}", std::process::id()));
    let had_old = layout.stitched.exists();
    if had_old {
        std::fs::rename(&layout.stitched, &aside)
            .map_err(|source| Error::Write { path: layout.stitched.clone(), source })?;
    }
    std::fs::rename(&temp, &layout.stitched)
        .map_err(|source| Error::Write { path: layout.stitched.clone(), source })?;
    if had_old {
        let _ = std::fs::remove_dir_all(&aside);
    }
    report.stitched = Some(layout.stitched.clone());
    report.tracks = trajectories.len();
    report.id_switch_candidates = candidates.len();
    report.idf1 = summary.evaluation.as_ref().map(|e| e.identity.idf1);
    write_report(&report)?;
    Ok(report)
}

/// The stitched trajectories named by leg bands ([`crate::track::bands`]) when the project has a
/// roster and band readings and `tracking.band_identity` is on, with what the naming did (for
/// the new ids of old ones); as they were otherwise.
fn name_stitched(
    project: &crate::project::Project,
    trajectories: Vec<Trajectory>,
    cfg: &crate::config::TrackingConfig,
    fps: f64,
) -> Result<(Vec<Trajectory>, Option<crate::track::bands::Named>)> {
    if !cfg.band_identity {
        return Ok((trajectories, None));
    }
    let Some((roster, readings)) = crate::pipeline::run::band_readings(project)? else {
        return Ok((trajectories, None));
    };
    let layout = project.layout();
    let calibration = if layout.calibration.exists() {
        CalibrationSet::load(&layout.calibration)?
    } else {
        CalibrationSet::default()
    };
    let (mut cameras, mut tables, mut kept, mut offsets) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (spec, read) in project.spec.cameras.iter().zip(readings) {
        let Some(camera) = calibration.camera(&spec.name) else { continue };
        let path = layout.detections(&spec.name);
        tables.push(if path.exists() { crate::detect::DetectionTable::load(&path)? } else { Default::default() });
        cameras.push(camera.clone());
        kept.push(read);
        offsets.push(spec.frame_offset);
    }
    let inputs = crate::track::bands::BandInputs {
        cameras: &cameras,
        detections: tables.iter().collect(),
        readings: kept,
        frame_offsets: offsets,
        roster: &roster,
    };
    let mut named = crate::track::bands::name_by_bands(trajectories, Vec::new(), &inputs, cfg, fps);
    let trajectories = std::mem::take(&mut named.trajectories);
    Ok((trajectories, Some(named)))
}

/// Per-camera 2D tracks: the stitched 3D rows projected into each calibrated camera.
fn write_tracks_2d(project: &crate::project::Project, run: &RunLayout, trajectories: &[Trajectory]) -> Result<()> {
    let layout = project.layout();
    let calibration = if layout.calibration.exists() {
        CalibrationSet::load(&layout.calibration)?
    } else {
        CalibrationSet::default()
    };
    let cameras = project.spec.cameras.iter().filter_map(|spec| calibration.camera(&spec.name));
    crate::track::output::write_tracks_2d(run, trajectories, cameras)
}
