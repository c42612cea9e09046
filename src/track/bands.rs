//! Identity by leg bands: naming finished trajectories after the birds of the project's roster.
//!
//! Aviary birds carry a unique combination of coloured leg bands (the paper's sparrows do, and
//! the synthetic birds carry one band on each leg). A band reader — the simulated one of `aviary
//! synth`, or one that reads the colours inside each detection box — writes, per camera, which
//! colours it saw in which box (`detections/<camera>_bands.csv`: `frame,det_index,colour`). The
//! roster (`birds.csv`: `bird_id,band_left,band_right`) says who wears what.
//!
//! After tracking (gap closing, smoothing and the identity vote done), [`name_by_bands`]:
//! 1. projects every trajectory point into every camera and takes, per camera, the box it falls
//!    in (the one whose centre is nearest when boxes overlap); a box only one track falls in
//!    lends that track its readings (a merged box's colours could be either bird's);
//! 2. cuts each trajectory where it meets another (closer than `band_cut_distance_m`), at the
//!    frame the two came closest — where identities are passed on when they are —, both at
//!    the same frame, once for every track it meets;
//! 3. scores each piece against every roster bird: each reading scores ln(1 − ε) for a bird
//!    wearing its colour and ln ε for one that does not (ε = `band_misread_share`); colours not
//!    seen count for nothing, because a leg can stay hidden from a camera for a whole perch — so
//!    a bird wearing only red (or red and an unreadable white) is told from a red–blue bird only
//!    when the other one's blue is seen (birds whose readable colours are the same are listed as
//!    indistinguishable);
//! 4. names pieces after birds, the most decided first (the log-likelihood margin over the
//!    next bird at least `band_min_margin`), never two pieces that observe one bird at the same
//!    frame (a coasted or bridged frame is a guess, not an observation);
//!    a piece its readings do not decide goes on with the name of the piece before it on the
//!    same trajectory (or after it) when that bird is free then;
//!    then two named pieces at the same time exchange names when their readings favour the
//!    exchange by `band_swap_margin` (the tracker swapped two birds and back, and the pieces in
//!    between took their names from their neighbours);
//!    then a piece still unnamed that fills a gap in one bird's observations takes its name
//!    (`fill_gaps`, `band_fill_gate_m`), after being cut where a bird's observations stop or
//!    start again beside it;
//!    then where two tracks' names are exchanged across a meeting, the exchange moves to the
//!    frame of the meeting their readings favour (by more than `band_swap_margin`; the tracker
//!    swaps two birds where they meet, not always where they come closest);
//! 5. joins each bird's pieces into one trajectory — per frame an observation before a guess, a
//!    piece named by readings or neighbours before a filling one — (gaps of up to
//!    `gap_close_max_secs` bridged, longer ones left as gaps: the bird was not tracked there)
//!    whose `track_id` is the roster's `bird_id`; pieces no reading names keep ids above the
//!    roster's, one per run of consecutive unnamed pieces of a trajectory.
//!
//! Birds the reader cannot tell apart (the same readable colours, e.g. red–blue and blue–red,
//! since it does not know the legs apart) are listed in the summary and only named where one of
//! them is already taken.

use super::gap_closing::GapLink;
use super::{index_at, point_at, PointSource, TrackPoint, Trajectory};
use crate::config::TrackingConfig;
use crate::detect::DetectionTable;
use crate::error::{Error, Result};
use crate::geometry::Camera;
use crate::io::{read_csv_str, read_text};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// A comma-separated list of colour names (`"white, Pink"`), trimmed and lower case.
pub fn colour_list(text: &str) -> Vec<String> {
    text.split(',').map(|c| c.trim().to_lowercase()).filter(|c| !c.is_empty()).collect()
}

/// One bird of the roster.
#[derive(Debug, Clone, PartialEq)]
pub struct RosterBird {
    pub bird_id: u64,
    /// Left and right band colours, lower case.
    pub bands: [String; 2],
}

/// The project's birds and their bands (`birds.csv`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Roster {
    pub birds: Vec<RosterBird>,
}

#[derive(Debug, Deserialize)]
struct RosterRow {
    bird_id: u64,
    band_left: String,
    band_right: String,
}

impl Roster {
    pub fn load(path: &Path) -> Result<Self> {
        Self::parse(path, &read_text(path)?)
    }

    /// As [`Roster::load`] on text already read (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let rows: Vec<RosterRow> = read_csv_str(path, text)?;
        let mut birds: Vec<RosterBird> = Vec::new();
        for (i, r) in rows.into_iter().enumerate() {
            let line = format!("line {}", i + 2);
            if r.bird_id == 0 {
                return Err(Error::parse(path, line, "bird_id must be at least 1"));
            }
            if let Some(j) = birds.iter().position(|b| b.bird_id == r.bird_id) {
                return Err(Error::parse(
                    path,
                    line,
                    format!("bird {} is listed twice (also line {})", r.bird_id, j + 2),
                ));
            }
            let left = r.band_left.trim().to_lowercase();
            let right = r.band_right.trim().to_lowercase();
            if left.is_empty() || right.is_empty() {
                return Err(Error::parse(path, line, format!("bird {} has an empty band colour", r.bird_id)));
            }
            birds.push(RosterBird { bird_id: r.bird_id, bands: [left, right] });
        }
        if birds.is_empty() {
            return Err(Error::parse(path, "line 2", "no birds listed (expected bird_id,band_left,band_right rows)"));
        }
        Ok(Self { birds })
    }
}

/// One camera's band readings: (camera frame, box index) → colours seen in that box.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BandReadings {
    pub boxes: HashMap<(usize, usize), Vec<String>>,
}

#[derive(Debug, Serialize, Deserialize)]
struct ReadingRow {
    frame: usize,
    det_index: usize,
    colour: String,
}

impl BandReadings {
    pub fn load(path: &Path) -> Result<Self> {
        Self::parse(path, &read_text(path)?)
    }

    /// As [`BandReadings::load`] on text already read (`path` names it in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let rows: Vec<ReadingRow> = read_csv_str(path, text)?;
        let mut boxes: HashMap<(usize, usize), Vec<String>> = HashMap::new();
        for (i, r) in rows.into_iter().enumerate() {
            let colour = r.colour.trim().to_lowercase();
            if colour.is_empty() {
                return Err(Error::parse(path, format!("line {}", i + 2), "empty colour"));
            }
            let seen = boxes.entry((r.frame, r.det_index)).or_default();
            if !seen.contains(&colour) {
                seen.push(colour);
            }
        }
        Ok(Self { boxes })
    }

    /// Writes `frame,det_index,colour` rows (sorted by frame and box).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut keys: Vec<_> = self.boxes.keys().copied().collect();
        keys.sort_unstable();
        let rows: Vec<ReadingRow> = keys
            .into_iter()
            .flat_map(|(frame, det_index)| {
                self.boxes[&(frame, det_index)].iter().map(move |c| ReadingRow { frame, det_index, colour: c.clone() })
            })
            .collect();
        crate::io::write_csv(path, &rows)
    }
}

/// What a run's cameras saw of the bands: per camera (project order) its calibrated camera, its
/// detection boxes, its readings (`None`: no readings file) and its frame offset.
pub struct BandInputs<'a> {
    pub cameras: &'a [Camera],
    pub detections: Vec<&'a DetectionTable>,
    pub readings: Vec<Option<BandReadings>>,
    pub frame_offsets: Vec<i64>,
    pub roster: &'a Roster,
}

/// What naming by bands did (`summary.json`, `tracking.bands`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BandSummary {
    pub roster_birds: usize,
    /// Trajectory points that took at least one reading.
    pub points_with_readings: usize,
    pub points: usize,
    /// Pieces the trajectories were cut into, named by their own readings, named after the
    /// piece before or after them, and left unnamed.
    pub pieces: usize,
    pub named_by_readings: usize,
    pub named_by_neighbour: usize,
    /// Pieces named because they filled a gap in one bird's observations (`band_fill_gate_m`).
    #[serde(default)]
    pub named_by_fill: usize,
    pub unnamed: usize,
    /// Pairs of pieces whose names were exchanged (`band_swap_margin`).
    #[serde(default)]
    pub swapped_pairs: usize,
    /// Exchanges of names at a meeting of two tracks that the readings moved away from the
    /// closest approach (`band_swap_margin`).
    #[serde(default)]
    pub moved_exchanges: usize,
    /// Rows written under a roster bird's id.
    pub named_points: usize,
    /// Roster birds with at least one named row.
    pub birds_named: usize,
    /// Groups of roster birds the reader cannot tell apart (the same readable colours).
    pub indistinguishable: Vec<Vec<u64>>,
}

/// The trajectories renamed after the roster's birds, the gap links that stayed inside one
/// of them, and what was done.
pub struct Named {
    pub trajectories: Vec<Trajectory>,
    pub links: Vec<GapLink>,
    pub summary: BandSummary,
    /// Old track id → its pieces: (first frame, last frame, new id).
    held: HashMap<u64, Vec<(i64, i64, u64)>>,
}

impl Named {
    /// The new id of what was track `old` at `frame` (`None` when no piece of it holds that frame).
    pub fn new_id(&self, old: u64, frame: i64) -> Option<u64> {
        self.held.get(&old)?.iter().find(|&&(a, b, _)| (a..=b).contains(&frame)).map(|&(_, _, id)| id)
    }
}

/// A piece of a trajectory: points `first..=last` of trajectory `traj`.
struct Piece {
    traj: usize,
    first: usize,
    last: usize,
    score: Vec<f64>,
}

/// Names trajectories after the roster's birds (see the module's text).
pub fn name_by_bands(
    trajectories: Vec<Trajectory>,
    links: Vec<GapLink>,
    inputs: &BandInputs<'_>,
    cfg: &TrackingConfig,
    fps: f64,
) -> Named {
    let unreadable = colour_list(&cfg.band_unreadable_colours);
    let readable = |c: &str| !unreadable.iter().any(|u| u == c);
    // The readable colours: the roster's and any the readings name.
    let mut colours: Vec<String> = Vec::new();
    let mut add = |c: &str| {
        if readable(c) && !colours.iter().any(|k| k == c) {
            colours.push(c.to_string());
        }
    };
    for b in &inputs.roster.birds {
        b.bands.iter().for_each(|c| add(c));
    }
    for r in inputs.readings.iter().flatten() {
        r.boxes.values().flatten().for_each(|c| add(c));
    }
    let colour_index = |c: &str| colours.iter().position(|k| k == c);
    // The score of a reading of each colour for every bird: ln(1 − ε) when the bird wears it,
    // ln ε when not. Only what is seen counts, not what is not: a leg hidden from a camera for
    // a whole perch (behind the perch, under the body) must not make a bird look like one
    // wearing only its other colour.
    let eps = cfg.band_misread_share;
    let log_p: Vec<Vec<f64>> = inputs
        .roster
        .birds
        .iter()
        .map(|b| {
            (0..colours.len())
                .map(|c| if b.bands.iter().any(|w| colour_index(w) == Some(c)) { (1.0 - eps).ln() } else { eps.ln() })
                .collect()
        })
        .collect();
    let indistinguishable = indistinguishable_groups(inputs.roster, &colours);

    // 1. Readings, per point.
    let by_frame = points_by_frame(&trajectories);
    let mut readings: Vec<Vec<Vec<(usize, usize)>>> =
        trajectories.iter().map(|t| vec![Vec::new(); t.points.len()]).collect();
    for (&frame, here) in &by_frame {
        for (c, cam) in inputs.cameras.iter().enumerate() {
            let Some(read) = inputs.readings.get(c).and_then(|r| r.as_ref()) else { continue };
            let Ok(cam_frame) = usize::try_from(frame + inputs.frame_offsets.get(c).copied().unwrap_or(0)) else {
                continue;
            };
            let boxes = inputs.detections[c].frame(cam_frame);
            if boxes.is_empty() {
                continue;
            }
            let inside: Vec<Option<usize>> = here
                .iter()
                .map(|&(t, i)| {
                    let q = cam.project(&trajectories[t].points[i].position_m).filter(|q| cam.contains(q))?;
                    boxes
                        .iter()
                        .enumerate()
                        .filter(|(_, b)| q.x >= b.xmin && q.x <= b.xmax && q.y >= b.ymin && q.y <= b.ymax)
                        .map(|(k, b)| {
                            (k, (q.x - 0.5 * (b.xmin + b.xmax)).powi(2) + (q.y - 0.5 * (b.ymin + b.ymax)).powi(2))
                        })
                        .min_by(|x, y| x.1.total_cmp(&y.1))
                        .map(|(k, _)| k)
                })
                .collect();
            for (j, &(t, i)) in here.iter().enumerate() {
                let Some(k) = inside[j] else { continue };
                if inside.iter().filter(|&&o| o == Some(k)).count() != 1 {
                    continue;
                }
                if let Some(seen) = read.boxes.get(&(cam_frame, k)) {
                    readings[t][i].extend(seen.iter().filter_map(|s| colour_index(s)).map(|k| (c, k)));
                }
            }
        }
    }
    let points: usize = trajectories.iter().map(|t| t.points.len()).sum();
    let points_with_readings = readings.iter().flatten().filter(|r| !r.is_empty()).count();

    // 2–3. Pieces and their scores.
    let mut pieces: Vec<Piece> = Vec::new();
    let (mut cuts_of, meetings) = meeting_cuts(&trajectories, &by_frame, cfg.band_cut_distance_m);
    for (t, traj) in trajectories.iter().enumerate() {
        let cuts = std::mem::take(&mut cuts_of[t]);
        let mut starts = vec![0];
        starts.extend(cuts);
        starts.push(traj.points.len());
        for w in starts.windows(2) {
            if w[1] <= w[0] {
                continue;
            }
            let score = piece_score(&readings[t][w[0]..w[1]], &log_p, inputs.cameras.len(), cfg.band_camera_cap);
            pieces.push(Piece { traj: t, first: w[0], last: w[1] - 1, score });
        }
    }
    let span = |p: &Piece| (trajectories[p.traj].points[p.first].frame, trajectories[p.traj].points[p.last].frame);
    let piece_points = |p: &Piece| &trajectories[p.traj].points[p.first..=p.last];
    // The runs of frames each piece observed its bird in (a coasted or bridged frame is a
    // guess that an observation of the same bird elsewhere overrides).
    let mut observed_runs: Vec<Vec<(i64, i64)>> = pieces.iter().map(|p| observation_runs(piece_points(p))).collect();

    // 4. Names: the most decided pieces first, never two observations of one bird at a frame.
    let mut taken: Vec<Vec<usize>> = vec![Vec::new(); inputs.roster.birds.len()];
    let free = |taken: &[Vec<usize>], b: usize, i: usize| {
        taken[b].iter().all(|&j| overlap_frames(&observed_runs[i], &observed_runs[j]) == 0)
    };
    let mut name: Vec<Option<usize>> = vec![None; pieces.len()];
    let mut order: Vec<(usize, f64)> = pieces.iter().enumerate().map(|(i, p)| (i, margin(&p.score))).collect();
    order.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    for &(i, m) in &order {
        if m < cfg.band_min_margin {
            break;
        }
        let s = &pieces[i].score;
        let best = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut ranked: Vec<usize> = (0..s.len()).collect();
        ranked.sort_by(|&x, &y| s[y].total_cmp(&s[x]));
        for b in ranked {
            if s[b] < best - cfg.band_min_margin {
                break;
            }
            if free(&taken, b, i) {
                name[i] = Some(b);
                taken[b].push(i);
                break;
            }
        }
    }
    let named_by_readings = name.iter().filter(|n| n.is_some()).count();
    // Undecided pieces take the name of a neighbouring piece of their trajectory when free:
    // forwards, then backwards.
    let mut by_traj: Vec<Vec<usize>> = vec![Vec::new(); trajectories.len()];
    for (i, p) in pieces.iter().enumerate() {
        by_traj[p.traj].push(i);
    }
    let mut named_by_neighbour = 0;
    for list in &by_traj {
        for pass in 0..2 {
            let seq: Vec<usize> = if pass == 0 { list.clone() } else { list.iter().rev().copied().collect() };
            for w in seq.windows(2) {
                let (prev, cur) = (w[0], w[1]);
                if name[cur].is_some() {
                    continue;
                }
                if let Some(b) = name[prev] {
                    if free(&taken, b, cur) {
                        name[cur] = Some(b);
                        taken[b].push(cur);
                        named_by_neighbour += 1;
                    }
                }
            }
        }
    }

    // 4b. Two named pieces at the same time exchange names when their readings say so by at
    // least `band_swap_margin` (less than naming from nothing needs: a piece that took its
    // name from its neighbour after the tracker swapped two birds and back for a few frames).
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    if cfg.band_swap_margin > 0.0 {
        let mut by_start: Vec<usize> = (0..pieces.len()).filter(|&i| name[i].is_some()).collect();
        by_start.sort_by_key(|&i| span(&pieces[i]).0);
        for (k, &i) in by_start.iter().enumerate() {
            let (_, end_i) = span(&pieces[i]);
            for &j in &by_start[k + 1..] {
                if span(&pieces[j]).0 > end_i {
                    break;
                }
                let (Some(a), Some(b)) = (name[i], name[j]) else { continue };
                let gain = pieces[i].score[b] + pieces[j].score[a] - pieces[i].score[a] - pieces[j].score[b];
                if a != b && gain >= cfg.band_swap_margin {
                    pairs.push((gain, i, j));
                }
            }
        }
    }
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    let mut swapped = 0;
    for (_, i, j) in pairs {
        let (Some(a), Some(b)) = (name[i], name[j]) else { continue };
        taken[a].retain(|&k| k != i);
        taken[b].retain(|&k| k != j);
        if free(&taken, b, i) && free(&taken, a, j) {
            name[i] = Some(b);
            name[j] = Some(a);
            taken[b].push(i);
            taken[a].push(j);
            swapped += 1;
        } else {
            taken[a].push(i);
            taken[b].push(j);
        }
    }

    // 4c. Unnamed pieces that fill a gap in one bird's observations take its name
    // (`fill_gaps`).
    let mut filled = vec![false; pieces.len()];
    if cfg.band_fill_gate_m > 0.0 {
        let mut naming = Naming { name: &mut name, taken: &mut taken, filled: &mut filled };
        fill_gaps(&pieces, &observed_runs, &piece_points, &mut naming, cfg, fps);
        // 4d. A piece still unnamed beside which a bird's observations stop or start again
        // (within the gate) is cut there — the tracker handed it from one lost bird to another
        // without the two tracks meeting — and its parts fill gaps again.
        let mut split = false;
        for u in 0..pieces.len() {
            if naming.name[u].is_some() {
                continue;
            }
            let cuts = handover_cuts(u, &pieces, &observed_runs, naming.taken, &piece_points, cfg.band_fill_gate_m);
            if cuts.is_empty() {
                continue;
            }
            split = true;
            let a = span(&pieces[u]).0;
            let (t, first, last) = (pieces[u].traj, pieces[u].first, pieces[u].last);
            let mut bounds: Vec<usize> = vec![first];
            bounds.extend(cuts.iter().map(|&f| first + (f - a) as usize));
            bounds.push(last + 1);
            let at = by_traj[t].iter().position(|&k| k == u).unwrap_or(by_traj[t].len());
            for (k, w) in bounds.windows(2).enumerate() {
                let score = piece_score(&readings[t][w[0]..w[1]], &log_p, inputs.cameras.len(), cfg.band_camera_cap);
                let part = Piece { traj: t, first: w[0], last: w[1] - 1, score };
                let runs = observation_runs(piece_points(&part));
                if k == 0 {
                    pieces[u] = part;
                    observed_runs[u] = runs;
                } else {
                    by_traj[t].insert(at + k, pieces.len());
                    pieces.push(part);
                    observed_runs.push(runs);
                    naming.name.push(None);
                    naming.filled.push(false);
                }
            }
        }
        if split {
            fill_gaps(&pieces, &observed_runs, &piece_points, &mut naming, cfg, fps);
        }
    }
    let named_by_fill = filled.iter().filter(|&&f| f).count();

    // 4e. Where two tracks exchanged names across a meeting, the exchange moves to the frame of
    // the meeting their readings place it best (`swap_frame`): the tracker may have swapped the
    // birds as they came together, not where they came closest (two birds that meet and then
    // sit side by side), nor where one of them met a third bird, and the frames between would
    // carry the wrong names.
    let mut moved_exchanges = 0;
    for m in meetings.iter().filter(|_| cfg.band_swap_margin > 0.0) {
        let (ta, tb) = m.tracks;
        let (la, lb) = (&by_traj[ta], &by_traj[tb]);
        // The position in a track's pieces of the one holding frame `f`.
        let holding =
            |list: &[usize], f: i64| list.iter().position(|&i| span(&pieces[i]).0 <= f && f <= span(&pieces[i]).1);
        // A track's pieces from the one holding the frame before the meeting to the one holding
        // the frame after it.
        let across = |list: &[usize]| Some((holding(list, m.first - 1)?, holding(list, m.last + 1)?));
        let (Some((a0, a1)), Some((b0, b1))) = (across(la), across(lb)) else { continue };
        let (Some(x), Some(y)) = (name[la[a0]], name[la[a1]]) else { continue };
        if x == y || name[lb[b0]] != Some(y) || name[lb[b1]] != Some(x) {
            continue;
        }
        let between_named = |list: &[usize], k0: usize, k1: usize| {
            list[k0..=k1].iter().all(|&i| name[i] == Some(x) || name[i] == Some(y))
        };
        if !between_named(la, a0, a1) || !between_named(lb, b0, b1) {
            continue;
        }
        // The frames the exchange may move to (the first frame with the names exchanged): in
        // the meeting or just after it, each outer piece keeping a point of its own.
        let lo = m.first.max(span(&pieces[la[a0]]).0 + 1).max(span(&pieces[lb[b0]]).0 + 1);
        let hi = (m.last + 1).min(span(&pieces[la[a1]]).1).min(span(&pieces[lb[b1]]).1);
        let reading_gain = |t: usize, keep: usize, took: usize, f: i64| {
            let Some(i) = index_at(&trajectories[t].points, f) else { return 0.0 };
            readings[t][i].iter().map(|&(_, c)| log_p[keep][c] - log_p[took][c]).sum::<f64>()
        };
        let name_at = |list: &[usize], f: i64| holding(list, f).and_then(|k| name[list[k]]);
        // gain[k]: what keeping the names of before the exchange at frame lo + k (a still x,
        // b still y) is worth by the readings there, against exchanging them already; and
        // what the names as they stand are worth by the same measure.
        let (mut gain, mut now) = (Vec::new(), 0.0);
        for f in lo..hi {
            let (ga, gb) = (reading_gain(ta, x, y, f), reading_gain(tb, y, x, f));
            gain.push(ga + gb);
            now += if name_at(la, f) == Some(x) { ga } else { 0.0 } + if name_at(lb, f) == Some(y) { gb } else { 0.0 };
        }
        let Some(best) = swap_frame(&gain, lo, m, now, cfg.band_swap_margin) else { continue };
        for (t, k0, k1, before, after) in [(ta, a0, a1, x, y), (tb, b0, b1, y, x)] {
            let list = &by_traj[t];
            let Some(at) = index_at(&trajectories[t].points, best) else { continue };
            // Move the boundary nearest the new frame there: the piece holding it starts there,
            // or (the first piece holding it) ends just before it.
            if let Some(k) = (k0..=k1).find(|&k| pieces[list[k]].first < at && at <= pieces[list[k]].last) {
                let j = if k == k0 { k0 } else { k - 1 };
                pieces[list[j]].last = at - 1;
                pieces[list[j + 1]].first = at;
            }
            for &i in &list[k0..=k1] {
                name[i] = Some(if span(&pieces[i]).1 < best { before } else { after });
            }
        }
        moved_exchanges += 1;
    }

    // 5. One trajectory per bird; unnamed runs of pieces keep ids of their own.
    let max_id = inputs.roster.birds.iter().map(|b| b.bird_id).max().unwrap_or(0);
    let mut groups: BTreeMap<(u8, usize), Vec<usize>> = BTreeMap::new();
    let mut unnamed_runs = 0usize;
    for list in &by_traj {
        let mut in_run = false;
        for &i in list {
            match name[i] {
                Some(b) => {
                    groups.entry((0, b)).or_default().push(i);
                    in_run = false;
                }
                None => {
                    if !in_run {
                        unnamed_runs += 1;
                        in_run = true;
                    }
                    groups.entry((1, unnamed_runs)).or_default().push(i);
                }
            }
        }
    }
    let unnamed = name.iter().filter(|n| n.is_none()).count();
    let bridge_frames = (cfg.gap_close_max_secs * fps).round() as i64;
    // (new id, trajectory, the old tracks' pieces it holds: old id, first and last frame).
    type Held = Vec<(u64, i64, i64)>;
    let mut out: Vec<(Option<u64>, Trajectory, Held)> = Vec::new();
    for ((kind, key), mut members) in groups {
        members.sort_by_key(|&i| span(&pieces[i]).0);
        // Per frame the best of the bird's pieces there: an observation before a guess, a
        // piece named by its readings or neighbours before one that filled a gap.
        let mut at: BTreeMap<i64, (u8, bool, &TrackPoint)> = BTreeMap::new();
        let mut held = Vec::new();
        for &i in &members {
            let piece = piece_points(&pieces[i]);
            for p in piece {
                let rank = (source_rank(p.source), filled[i]);
                if at.get(&p.frame).is_none_or(|&(r, f, _)| rank < (r, f)) {
                    at.insert(p.frame, (rank.0, rank.1, p));
                }
            }
            held.push((trajectories[pieces[i].traj].track_id, piece[0].frame, piece[piece.len() - 1].frame));
        }
        let mut pts: Vec<TrackPoint> = Vec::with_capacity(at.len());
        for (_, (_, _, p)) in at {
            if let Some(a) = pts.last() {
                if p.frame - a.frame > 1 && p.frame - a.frame <= bridge_frames + 1 {
                    let bridge = super::vote::bridge_points(a, p, fps);
                    pts.extend(bridge);
                }
            }
            pts.push(p.clone());
        }
        let id = (kind == 0).then(|| inputs.roster.birds[key].bird_id);
        out.push((id, Trajectory { track_id: 0, points: pts }, held));
    }
    let mut unnamed_out: Vec<usize> = (0..out.len()).filter(|&i| out[i].0.is_none()).collect();
    unnamed_out.sort_by_key(|&i| (out[i].1.first_frame(), out[i].1.last_frame()));
    for (k, &i) in unnamed_out.iter().enumerate() {
        out[i].0 = Some(max_id + 1 + k as u64);
    }
    let mut holder: HashMap<u64, Vec<(i64, i64, u64)>> = HashMap::new();
    let mut named_points = 0;
    let mut birds_named = 0;
    let mut result = Vec::with_capacity(out.len());
    for (id, mut traj, held) in out {
        let id = id.unwrap_or(0);
        traj.track_id = id;
        if id <= max_id {
            named_points += traj.points.iter().filter(|p| p.source != PointSource::Bridged).count();
            birds_named += 1;
        }
        for (old, a, b) in held {
            holder.entry(old).or_default().push((a, b, id));
        }
        result.push(traj);
    }
    result.sort_by_key(|t| t.track_id);
    let mut named = Named {
        trajectories: result,
        links: Vec::new(),
        summary: BandSummary {
            roster_birds: inputs.roster.birds.len(),
            points_with_readings,
            points,
            pieces: pieces.len(),
            named_by_readings,
            named_by_neighbour,
            named_by_fill,
            unnamed,
            swapped_pairs: swapped,
            moved_exchanges,
            named_points,
            birds_named,
            indistinguishable,
        },
        held: holder,
    };
    named.links = links
        .into_iter()
        .filter_map(|mut l| {
            let id = named.new_id(l.track_id, l.end_frame)?;
            (named.new_id(l.track_id, l.start_frame)? == id).then(|| {
                l.track_id = id;
                l
            })
        })
        .collect();
    named
}

/// A piece's score against every bird from its points' readings (camera, colour index): per
/// camera, each bird's score below that camera's best, floored at −`cap` — one camera alone (a
/// neighbour's band in its boxes, the plumage read as a colour again and again) cannot decide
/// a piece.
fn piece_score(readings: &[Vec<(usize, usize)>], log_p: &[Vec<f64>], n_cameras: usize, cap: f64) -> Vec<f64> {
    let n_birds = log_p.len();
    let mut per_camera = vec![vec![0.0; n_birds]; n_cameras];
    for r in readings {
        for &(cam, c) in r {
            for (b, s) in per_camera[cam].iter_mut().enumerate() {
                *s += log_p[b][c];
            }
        }
    }
    let mut score = vec![0.0; n_birds];
    for cam in &per_camera {
        let best = cam.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for (s, v) in score.iter_mut().zip(cam) {
            *s += (v - best).max(-cap);
        }
    }
    score
}

/// The names given so far: per piece its bird and whether it filled a gap; per bird its pieces.
struct Naming<'a> {
    name: &'a mut Vec<Option<usize>>,
    taken: &'a mut Vec<Vec<usize>>,
    filled: &'a mut Vec<bool>,
}

/// Step 4c: unnamed pieces that fill a gap in one bird's observations — that bird's
/// observations stop where the piece starts and start again where it stops, the ends meeting
/// within `band_fill_gate_m` — are that bird (the tracker lost it and began a new track, too
/// short for its readings to name). Only when no other bird fits nearly as well (by the gate),
/// and the piece's readings do not rule that bird out; the best fits first, each while it
/// still fits.
fn fill_gaps<'t>(
    pieces: &[Piece],
    runs: &[Vec<(i64, i64)>],
    points: &impl Fn(&Piece) -> &'t [TrackPoint],
    naming: &mut Naming<'_>,
    cfg: &TrackingConfig,
    fps: f64,
) {
    let fit = |taken: &[Vec<usize>], u: usize, b: usize| -> Option<f64> {
        let best = pieces[u].score.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if pieces[u].score[b] < best - cfg.band_min_margin {
            return None;
        }
        fill_fit(u, &taken[b], pieces, runs, points, cfg, fps)
    };
    let mut choices: Vec<(f64, usize, usize)> = Vec::new();
    for u in (0..pieces.len()).filter(|&u| naming.name[u].is_none() && !runs[u].is_empty()) {
        let fits: Vec<(f64, usize)> =
            (0..naming.taken.len()).filter_map(|b| fit(naming.taken, u, b).map(|c| (c, b))).collect();
        let best = fits.iter().copied().min_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((c, b)) = best {
            if fits.iter().all(|&(o, k)| k == b || o >= c + cfg.band_fill_gate_m) {
                choices.push((c, u, b));
            }
        }
    }
    choices.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    for (_, u, b) in choices {
        if fit(naming.taken, u, b).is_some() {
            naming.name[u] = Some(b);
            naming.taken[b].push(u);
            naming.filled[u] = true;
        }
    }
}

/// Step 4d: the frames where unnamed piece `u` is to be cut — where a named bird's observations
/// start again (or stop, the frame after) within `gate` metres of it, at least three frames
/// from its ends and from each other.
fn handover_cuts<'t>(
    u: usize,
    pieces: &[Piece],
    runs: &[Vec<(i64, i64)>],
    taken: &[Vec<usize>],
    points: &impl Fn(&Piece) -> &'t [TrackPoint],
    gate: f64,
) -> Vec<i64> {
    let mine = points(&pieces[u]);
    let (Some(a), Some(z)) = (mine.first().map(|p| p.frame), mine.last().map(|p| p.frame)) else { return Vec::new() };
    let mut cuts: Vec<i64> = Vec::new();
    for &j in taken.iter().flatten() {
        let theirs = points(&pieces[j]);
        // Piece `u` at frame `f` within the gate of the bird's observation at frame `g`.
        let beside = |f: i64, g: i64| {
            point_at(mine, f)
                .zip(point_at(theirs, g))
                .is_some_and(|(p, q)| (p.position_m - q.position_m).norm() <= gate)
        };
        for &(start, end) in &runs[j] {
            if start > a + 2 && start < z - 1 && beside(start, start) {
                cuts.push(start);
            }
            if end > a + 1 && end < z - 2 && beside(end + 1, end) {
                cuts.push(end + 1);
            }
        }
    }
    cuts.sort_unstable();
    cuts.dedup_by(|x, y| *x - *y < 3);
    cuts
}

/// Runs of consecutive frames with an observation (triangulated or single-view).
fn observation_runs(points: &[TrackPoint]) -> Vec<(i64, i64)> {
    let mut runs: Vec<(i64, i64)> = Vec::new();
    for p in points.iter().filter(|p| source_rank(p.source) == 0) {
        match runs.last_mut() {
            Some(r) if r.1 + 1 == p.frame => r.1 = p.frame,
            _ => runs.push((p.frame, p.frame)),
        }
    }
    runs
}

/// 0 for an observation, 1 for a coasted prediction, 2 for a bridged frame.
fn source_rank(s: PointSource) -> u8 {
    match s {
        PointSource::Triangulated | PointSource::SingleView => 0,
        PointSource::Coasted => 1,
        PointSource::Bridged => 2,
    }
}

/// Frames two sorted lists of runs have in common.
fn overlap_frames(a: &[(i64, i64)], b: &[(i64, i64)]) -> i64 {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        let (lo, hi) = (a[i].0.max(b[j].0), a[i].1.min(b[j].1));
        if lo <= hi {
            n += hi - lo + 1;
        }
        if a[i].1 < b[j].1 {
            i += 1;
        } else {
            j += 1;
        }
    }
    n
}

/// How well piece `u` fills a gap in the observations of the bird holding pieces `held`: the
/// mismatches of its two ends with the bird's observations before and after (metres, see
/// `band_fill_gate_m`) added, or `None` when it does not fit — the bird observed during more
/// than `gap_close_max_overlap_frames` of its frames, or no end within `gap_close_max_secs`,
/// the gate and `gap_close_max_speed_m_per_s`.
fn fill_fit<'t>(
    u: usize,
    held: &[usize],
    pieces: &[Piece],
    runs: &[Vec<(i64, i64)>],
    points: &impl Fn(&Piece) -> &'t [TrackPoint],
    cfg: &TrackingConfig,
    fps: f64,
) -> Option<f64> {
    let mine = points(&pieces[u]);
    // The observation at frame `f`, if that frame is one.
    let at = |pts: &'t [TrackPoint], f: i64| point_at(pts, f).filter(|p| source_rank(p.source) == 0);
    // Frames the bird is observed in during the piece: few (the bird's own observations are
    // kept there).
    let shared: i64 = held.iter().map(|&j| overlap_frames(&runs[u], &runs[j])).sum();
    if shared > cfg.gap_close_max_overlap_frames as i64 {
        return None;
    }
    let own =
        |p: &&TrackPoint| source_rank(p.source) == 0 && held.iter().all(|&j| at(points(&pieces[j]), p.frame).is_none());
    let first = mine.iter().find(own)?;
    let last = mine.iter().rev().find(own)?;
    // A frame or two of the bird's coasting is not a gap the tracker lost it in.
    if last.frame - first.frame < 2 {
        return None;
    }
    // The bird's last observation before the piece's own first one and its first after the last.
    let mut before: Option<&TrackPoint> = None;
    let mut after: Option<&TrackPoint> = None;
    for &j in held {
        let theirs = points(&pieces[j]);
        if let Some(&(_, end)) = runs[j].iter().rev().find(|r| r.1 < first.frame) {
            if before.is_none_or(|b| end > b.frame) {
                before = at(theirs, end);
            }
        }
        if let Some(&(start, _)) = runs[j].iter().find(|r| r.0 > last.frame) {
            if after.is_none_or(|a| start < a.frame) {
                after = at(theirs, start);
            }
        }
    }
    let mismatch = |a: &TrackPoint, b: &TrackPoint| -> Option<f64> {
        let dt = (b.frame - a.frame) as f64 / fps;
        if dt > cfg.gap_close_max_secs {
            return None;
        }
        if (b.position_m - a.position_m).norm() / dt > cfg.gap_close_max_speed_m_per_s {
            return Some(f64::INFINITY);
        }
        let r = (b.position_m - b.velocity_m_per_s * (dt / 2.0)) - (a.position_m + a.velocity_m_per_s * (dt / 2.0));
        Some(r.norm())
    };
    let ends = [before.and_then(|b| mismatch(b, first)), after.and_then(|a| mismatch(last, a))];
    // One end that meets is enough (a new track often starts on a stray observation and only
    // then finds the bird); the cost counts both, each at most twice the gate, an end the
    // bird has none within reach of as the gate.
    let gate = cfg.band_fill_gate_m;
    let best = ends.iter().flatten().copied().fold(f64::INFINITY, f64::min);
    (best <= gate).then(|| ends.iter().map(|e| e.map_or(gate, |m| m.min(2.0 * gate))).sum())
}

/// How much more likely the best bird is than the next, nats (0 with fewer than two birds).
fn margin(score: &[f64]) -> f64 {
    let mut best = f64::NEG_INFINITY;
    let mut second = f64::NEG_INFINITY;
    for &s in score {
        if s > best {
            second = best;
            best = s;
        } else if s > second {
            second = s;
        }
    }
    if second.is_finite() {
        best - second
    } else {
        0.0
    }
}

/// The frame at which two tracks meeting in `m` best exchange their names: of the frames `s`
/// in `lo..=lo + gain.len()` (`gain[k]` is what keeping the names of before the exchange at
/// frame `lo + k` is worth by its readings, against exchanging them there), the one the
/// readings favour most — of those they favour equally, the one where the tracks came closest —
/// when it betters the names as they stand (worth `now` by the same measure) by more than
/// `min_gain` nats. `None` when it does not.
fn swap_frame(gain: &[f64], lo: i64, m: &Meeting, now: f64, min_gain: f64) -> Option<i64> {
    let distance = |f: i64| {
        let k = usize::try_from(f - m.first).ok();
        k.and_then(|k| m.close.get(k)).copied().unwrap_or(f64::INFINITY)
    };
    let mut score = vec![0.0];
    for g in gain {
        score.push(score[score.len() - 1] + g);
    }
    let top = score.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if top - now <= min_gain {
        return None;
    }
    (0..score.len())
        .filter(|&k| score[k] >= top - 1e-9)
        .map(|k| lo + k as i64)
        .min_by(|&a, &b| distance(a).total_cmp(&distance(b)))
}

/// Every trajectory point by frame: (trajectory, point index).
fn points_by_frame(trajectories: &[Trajectory]) -> BTreeMap<i64, Vec<(usize, usize)>> {
    let mut by_frame: BTreeMap<i64, Vec<(usize, usize)>> = BTreeMap::new();
    for (t, traj) in trajectories.iter().enumerate() {
        for (i, p) in traj.points.iter().enumerate() {
            by_frame.entry(p.frame).or_default().push((t, i));
        }
    }
    by_frame
}

/// Where each trajectory is cut (point indices, sorted): for every run of consecutive frames
/// two trajectories stay closer than `cut_m`, both at the (first) frame of their closest
/// approach — the same frame for both, so that the pieces of two birds swapped there begin
/// and end together (with one nearest-track distance per point, each was cut where it came
/// closest to anyone, and two swapped tracks could be cut frames apart) — each only if it goes
/// on after the run, and not at its first point.
fn meeting_cuts(
    trajectories: &[Trajectory],
    by_frame: &BTreeMap<i64, Vec<(usize, usize)>>,
    cut_m: f64,
) -> (Vec<Vec<usize>>, Vec<Meeting>) {
    // Per pair of trajectories, the frames they are closer than `cut_m` at: (frame, their
    // points' indices there, the distance).
    type Close = (i64, (usize, usize), f64);
    let mut close: BTreeMap<(usize, usize), Vec<Close>> = BTreeMap::new();
    for (&frame, here) in by_frame {
        for (a, &(ta, ia)) in here.iter().enumerate() {
            for &(tb, ib) in &here[a + 1..] {
                let d = (trajectories[ta].points[ia].position_m - trajectories[tb].points[ib].position_m).norm();
                if d < cut_m {
                    let (pair, at) = if ta < tb { ((ta, tb), (ia, ib)) } else { ((tb, ta), (ib, ia)) };
                    close.entry(pair).or_default().push((frame, at, d));
                }
            }
        }
    }
    let mut cuts: Vec<Vec<usize>> = vec![Vec::new(); trajectories.len()];
    let mut meetings = Vec::new();
    for (&(ta, tb), frames) in &close {
        let mut start = 0;
        for end in 1..=frames.len() {
            if end < frames.len() && frames[end].0 == frames[end - 1].0 + 1 {
                continue;
            }
            let run = &frames[start..end];
            let last = run[run.len() - 1].0;
            let lowest = run.iter().fold(&run[0], |low, c| if c.2 < low.2 { c } else { low });
            let (ia, ib) = lowest.1;
            let mut both = true;
            for (t, i) in [(ta, ia), (tb, ib)] {
                if i > 0 && trajectories[t].last_frame() > last {
                    cuts[t].push(i);
                } else {
                    both = false;
                }
            }
            if both {
                let close = run.iter().map(|c| c.2).collect();
                meetings.push(Meeting { tracks: (ta, tb), first: run[0].0, last, close });
            }
            start = end;
        }
    }
    for c in &mut cuts {
        c.sort_unstable();
        c.dedup();
    }
    (cuts, meetings)
}

/// A meeting of two trajectories both were cut at ([`meeting_cuts`]): their indices, the
/// run's first and last frame and their distance at every frame of the run.
struct Meeting {
    tracks: (usize, usize),
    first: i64,
    last: i64,
    close: Vec<f64>,
}

/// Roster birds whose readings would look alike — the same readable colours, each worn once or
/// twice (red–red reads as red alone, as white–red does when white is unreadable) — in groups
/// of two or more.
fn indistinguishable_groups(roster: &Roster, readable: &[String]) -> Vec<Vec<u64>> {
    let mut by_set: BTreeMap<Vec<String>, Vec<u64>> = BTreeMap::new();
    for b in &roster.birds {
        let mut set: Vec<String> = b.bands.iter().filter(|c| readable.contains(c)).cloned().collect();
        set.sort();
        set.dedup();
        by_set.entry(set).or_default().push(b.bird_id);
    }
    by_set.into_values().filter(|g| g.len() > 1).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuts_fall_where_tracks_came_closest() {
        let line = |id, first: i64, xs: &[f64]| Trajectory {
            track_id: id,
            points: xs
                .iter()
                .enumerate()
                .map(|(k, &x)| TrackPoint {
                    frame: first + k as i64,
                    position_m: nalgebra::Point3::new(x, 0.0, 0.0),
                    velocity_m_per_s: nalgebra::Vector3::zeros(),
                    n_views: 2,
                    reproj_px: Some(0.5),
                    source: PointSource::Triangulated,
                    observed: Vec::new(),
                })
                .collect(),
        };
        // a and b meet over frames 4–5, closest at frame 4 (0.05 m); c comes closer still to a,
        // 0.03 m, a frame before (and at its first point), then within 0.2 m of a at frames
        // 7–8 and ends there.
        let a = line(1, 0, &[0.0; 10]);
        let b = line(2, 2, &[0.3, 0.26, 0.05, 0.1, 0.6, 0.7]);
        let c = line(3, 3, &[-0.03, -0.3, -0.3, -0.3, -0.2, -0.2]);
        let trajectories = vec![a.clone(), b, c];
        let (cuts, _) = meeting_cuts(&trajectories, &points_by_frame(&trajectories), 0.25);
        // a at frame 3 (met c) and at 4 with b (b's third point): one cut per meeting, not only
        // where a came closest to anyone; c is not cut at its first point, nor where its run
        // with a lasts to its end (a is, at frame 7).
        assert_eq!(cuts, vec![vec![3, 4, 7], vec![2], vec![]]);
        // d starts closest to a: a is cut there, d not at its first point.
        let pair = vec![a, line(4, 4, &[0.02, 0.1, 0.5])];
        assert_eq!(meeting_cuts(&pair, &points_by_frame(&pair), 0.25).0, vec![vec![4], vec![]]);
        assert_eq!(meeting_cuts(&trajectories, &points_by_frame(&trajectories), 0.01).0, vec![Vec::<usize>::new(); 3]);
    }

    #[test]
    fn birds_with_the_same_readable_colours_are_grouped() {
        let bird = |id, l: &str, r: &str| RosterBird { bird_id: id, bands: [l.into(), r.into()] };
        let roster = Roster {
            birds: vec![
                bird(1, "red", "blue"),
                bird(2, "blue", "red"),
                bird(3, "white", "green"),
                bird(4, "green", "green"),
                bird(5, "red", "red"),
            ],
        };
        let readable: Vec<String> = ["red", "blue", "green"].iter().map(|s| s.to_string()).collect();
        assert_eq!(indistinguishable_groups(&roster, &readable), vec![vec![1, 2], vec![3, 4]]);
        let with_white: Vec<String> = ["red", "blue", "green", "white"].iter().map(|s| s.to_string()).collect();
        assert_eq!(indistinguishable_groups(&roster, &with_white), vec![vec![1, 2]]);
        assert!((margin(&[1.0, 5.0, 2.0]) - 3.0).abs() < 1e-12);
    }

    /// Two birds perched 10 cm apart at 5 m in front of two identical cameras; each bird's box
    /// is read (its two colours) in frames 0–29 and 85–99 only.
    struct Scene {
        cameras: Vec<Camera>,
        detections: DetectionTable,
        readings: BandReadings,
        roster: Roster,
    }

    const BIRD_X: [f64; 2] = [-0.05, 0.05];

    fn scene() -> Scene {
        let k = nalgebra::Matrix3::new(1000.0, 0.0, 960.0, 0.0, 1000.0, 540.0, 0.0, 0.0, 1.0);
        let cameras = vec![Camera::new("a", 1920, 1080, k), Camera::new("b", 1920, 1080, k)];
        let mut detections = DetectionTable { frames: BTreeMap::new() };
        let mut readings = BandReadings { boxes: HashMap::new() };
        let colours = [["red", "blue"], ["green", "yellow"]];
        for f in 0..100usize {
            let boxes = BIRD_X
                .iter()
                .map(|&x| {
                    let u = 960.0 + 1000.0 * x / 5.0;
                    crate::detect::Detection { xmin: u - 8.0, ymin: 532.0, xmax: u + 8.0, ymax: 548.0, confidence: 0.9 }
                })
                .collect();
            detections.frames.insert(f, boxes);
            if !(30..85).contains(&f) {
                for (k, c) in colours.iter().enumerate() {
                    readings.boxes.insert((f, k), c.iter().map(|s| s.to_string()).collect());
                }
            }
        }
        let bird = |id, c: [&str; 2]| RosterBird { bird_id: id, bands: [c[0].into(), c[1].into()] };
        let roster = Roster { birds: vec![bird(1, colours[0]), bird(2, colours[1])] };
        Scene { cameras, detections, readings, roster }
    }

    /// A trajectory following `bird(frame)` (0 or 1, or 2 for 1 m off to the side) over `frames`.
    fn track(id: u64, frames: std::ops::RangeInclusive<i64>, bird: impl Fn(i64) -> usize) -> Trajectory {
        path(id, frames, |f| (BIRD_X.get(bird(f)).copied().unwrap_or(1.0), 0.0))
    }

    /// A trajectory at (x, y) = `at(frame)`, 5 m in front of the cameras, over `frames`.
    fn path(id: u64, frames: std::ops::RangeInclusive<i64>, at: impl Fn(i64) -> (f64, f64)) -> Trajectory {
        let points = frames
            .map(|f| {
                let (x, y) = at(f);
                TrackPoint {
                    frame: f,
                    position_m: nalgebra::Point3::new(x, y, 5.0),
                    velocity_m_per_s: nalgebra::Vector3::zeros(),
                    n_views: 2,
                    reproj_px: Some(0.5),
                    source: PointSource::Triangulated,
                    observed: Vec::new(),
                }
            })
            .collect();
        Trajectory { track_id: id, points }
    }

    fn name(s: &Scene, trajectories: Vec<Trajectory>) -> Named {
        name_with(s, trajectories, &TrackingConfig::default())
    }

    fn name_with(s: &Scene, trajectories: Vec<Trajectory>, cfg: &TrackingConfig) -> Named {
        let inputs = BandInputs {
            cameras: &s.cameras,
            detections: vec![&s.detections, &s.detections],
            readings: vec![Some(s.readings.clone()), Some(s.readings.clone())],
            frame_offsets: vec![0, 0],
            roster: &s.roster,
        };
        name_by_bands(trajectories, Vec::new(), &inputs, cfg, 30.0)
    }

    /// Which bird (index into BIRD_X) each output row of `id` sits on, per frame.
    fn on(named: &Named, id: u64) -> Vec<(i64, usize)> {
        let t = named.trajectories.iter().find(|t| t.track_id == id).expect("a trajectory with that id");
        t.points
            .iter()
            .map(|p| (p.frame, BIRD_X.iter().position(|&x| (x - p.position_m.x).abs() < 1e-9).unwrap_or(2)))
            .collect()
    }

    #[test]
    fn two_tracks_that_exchanged_birds_before_they_came_closest_exchange_names_where_the_readings_say() {
        let s = scene();
        // The tracks come from afar (0–19), sit on the birds (20–29: each on its own bird until
        // the tracker swaps them at 27, read there), come closest off the birds (30–40, 2 cm
        // apart, no readings), part (41–84) and sit on the other bird each (85–99, read).
        let at = |side: f64| {
            move |f: i64| match f {
                0..=19 => (-0.5 * side, 0.0),
                20..=26 => (BIRD_X[0] * side, 0.0),
                27..=29 => (BIRD_X[1] * side, 0.0),
                30..=40 => (0.0, -0.01 * side),
                41..=84 => (0.5 * side, 0.0),
                _ => (BIRD_X[1] * side, 0.0),
            }
        };
        let tracks = vec![path(1, 0..=99, at(1.0)), path(2, 0..=99, at(-1.0))];
        // They meet (closer than 0.15 m) over frames 20–40, closest at 30: cut there, the
        // pieces after it named after the other bird than those before.
        let cfg = TrackingConfig { band_cut_distance_m: 0.15, ..TrackingConfig::default() };
        let named = name_with(&s, tracks.clone(), &cfg);
        assert_eq!(named.summary.named_by_readings, 4);
        assert_eq!(named.summary.moved_exchanges, 1);
        let bird_at = |named: &Named, id: u64, f: i64| on(named, id).into_iter().find(|p| p.0 == f).map(|p| p.1);
        for f in 20..=29 {
            assert_eq!(bird_at(&named, 1, f), Some(0), "frame {f}");
            assert_eq!(bird_at(&named, 2, f), Some(1), "frame {f}");
        }
        assert_eq!(bird_at(&named, 1, 90), Some(0));
        // Exchanged at the closest approach instead (an exchange margin the readings cannot
        // reach), frames 27–29 are on the wrong birds.
        let cfg = TrackingConfig { band_swap_margin: 1e9, ..cfg };
        let named = name_with(&s, tracks, &cfg);
        assert_eq!(named.summary.moved_exchanges, 0);
        assert_eq!(bird_at(&named, 1, 26), Some(0));
        assert_eq!(bird_at(&named, 1, 27), Some(1));
    }

    #[test]
    fn a_piece_without_readings_that_carries_a_bird_across_its_gap_takes_its_name() {
        let s = scene();
        // Bird 0 lost at frame 40 and found again at 70 by a third track no reading names.
        let tracks =
            vec![track(1, 0..=39, |_| 0), track(2, 40..=69, |_| 0), track(3, 70..=99, |_| 0), track(4, 0..=99, |_| 1)];
        let named = name(&s, tracks.clone());
        assert_eq!(named.summary.named_by_fill, 1);
        assert_eq!(named.trajectories.iter().map(|t| t.track_id).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(on(&named, 1), (0..100).map(|f| (f, 0)).collect::<Vec<_>>());
        assert!(named.trajectories[0].points.iter().all(|p| p.source == PointSource::Triangulated));

        // One that starts and ends a metre from the bird's ends is not it.
        let mut far = tracks.clone();
        far[1] = track(2, 40..=69, |_| 2);
        let named = name(&s, far);
        assert_eq!(named.summary.named_by_fill, 0);
        assert_eq!(named.trajectories.iter().map(|t| t.track_id).collect::<Vec<_>>(), vec![1, 2, 3]);

        // Off, the gap is bridged and the piece keeps an id of its own.
        let cfg = TrackingConfig { band_fill_gate_m: 0.0, ..TrackingConfig::default() };
        let named = name_with(&s, tracks, &cfg);
        assert_eq!(named.summary.named_by_fill, 0);
        assert_eq!(named.trajectories.iter().map(|t| t.track_id).collect::<Vec<_>>(), vec![1, 2, 3]);
    }

    #[test]
    fn a_piece_handed_from_one_lost_bird_to_another_is_cut_and_each_part_named() {
        let s = scene();
        // Bird 0 is lost over 40–59 and bird 1 over 60–79; one unread track follows bird 0
        // over 40–59 and bird 1 over 60–79.
        let tracks = vec![
            track(1, 0..=39, |_| 0),
            track(2, 40..=79, |f| usize::from(f >= 60)),
            track(3, 60..=99, |_| 0),
            track(4, 0..=59, |_| 1),
            track(5, 80..=99, |_| 1),
        ];
        let named = name(&s, tracks);
        assert_eq!(named.summary.named_by_fill, 2);
        assert_eq!(named.trajectories.iter().map(|t| t.track_id).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(on(&named, 1), (0..100).map(|f| (f, 0)).collect::<Vec<_>>());
        assert_eq!(on(&named, 2), (0..100).map(|f| (f, 1)).collect::<Vec<_>>());
    }
}
