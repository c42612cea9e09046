//! The birds: sparrow-like bodies made of ellipsoids (body, head, beak, tail, two wings, two legs
//! with one coloured band each — the only identity cue), and their behaviour as a seeded,
//! event-driven simulation: perching, hopping along perches and on the floor, and flying between
//! perches on curved (cubic Bézier) paths that start and end at rest, with flapping wings.
//! Perch slots are reserved, so perched birds never overlap, and a share of flights lands next to
//! another bird, so birds pass and sit close to each other.

use super::config::SynthConfig;
use super::raycast::Ellipsoid;
use super::rng::Rng;
use super::scene::Scene;
use super::texture::{rgb, value_noise2, Rgb};
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use std::f64::consts::{PI, TAU};

/// What a bird is doing (the `state` column of `gt_3d.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activity {
    Perched,
    Hopping,
    Flying,
}

impl Activity {
    pub fn name(&self) -> &'static str {
        match self {
            Activity::Perched => "perched",
            Activity::Hopping => "hopping",
            Activity::Flying => "flying",
        }
    }
}

/// The leg-band colours, by name.
pub const BAND_COLOURS: [(&str, [f64; 3]); 8] = [
    ("red", [0.85, 0.08, 0.08]),
    ("yellow", [0.95, 0.85, 0.1]),
    ("green", [0.1, 0.65, 0.2]),
    ("blue", [0.12, 0.28, 0.9]),
    ("white", [0.96, 0.96, 0.96]),
    ("orange", [1.0, 0.5, 0.05]),
    ("purple", [0.55, 0.15, 0.7]),
    ("pink", [1.0, 0.55, 0.75]),
];

/// A bird's identity and appearance.
#[derive(Debug, Clone, PartialEq)]
pub struct BirdIdentity {
    /// 1-based id (the `bird_id` column of every truth file).
    pub id: usize,
    /// Indices into [`BAND_COLOURS`]: left leg, right leg.
    pub bands: [usize; 2],
    /// Overall brightness factor (tiny individual variation), about 1.
    pub brightness: f64,
    /// Phase of the wing beat, radians.
    pub flap_phase: f64,
}

/// A bird's pose at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BirdPose {
    /// Body centre in the world, metres (the ground-truth point).
    pub position: Point3<f64>,
    /// Heading, radians from +x towards +y.
    pub yaw: f64,
    /// Nose-up pitch, radians.
    pub pitch: f64,
    pub activity: Activity,
    /// Wing angle above the horizontal while flying, radians; `None` when folded.
    pub wing_angle: Option<f64>,
}

/// Which part of a bird an ellipsoid is (decides its colour).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Part {
    Body,
    Head,
    Beak,
    Tail,
    Wing,
    /// A leg with its band colour.
    Leg(usize),
}

/// One ellipsoid of a bird's body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BirdPart {
    pub part: Part,
    pub shape: Ellipsoid,
}

#[derive(Debug, Clone, PartialEq)]
enum Motion {
    Still { at: Point3<f64>, yaw: f64, pitch: f64 },
    Hop { from: Point3<f64>, to: Point3<f64>, height: f64 },
    Fly { path: FlightPath },
}

#[derive(Debug, Clone, PartialEq)]
struct Segment {
    t0: f64,
    t1: f64,
    motion: Motion,
}

/// A flight: a cubic Bézier with an arc-length table, flown with a speed profile that starts and
/// ends at rest (`s(τ) = τ − sin(2πτ)/2π`, peak speed twice the mean).
#[derive(Debug, Clone, PartialEq)]
struct FlightPath {
    ctrl: [Point3<f64>; 4],
    /// Cumulative arc length at `ARC_SAMPLES + 1` evenly spaced parameters.
    arc: Vec<f64>,
}

const ARC_SAMPLES: usize = 48;

impl FlightPath {
    fn new(ctrl: [Point3<f64>; 4]) -> Self {
        let mut arc = vec![0.0];
        let mut prev = ctrl[0];
        for i in 1..=ARC_SAMPLES {
            let p = bezier(&ctrl, i as f64 / ARC_SAMPLES as f64);
            arc.push(arc[i - 1] + (p - prev).norm());
            prev = p;
        }
        Self { ctrl, arc }
    }

    fn length(&self) -> f64 {
        self.arc[ARC_SAMPLES]
    }

    /// Bézier parameter at a fraction of the arc length.
    fn param_at(&self, fraction: f64) -> f64 {
        let target = fraction.clamp(0.0, 1.0) * self.length();
        let i = self.arc.partition_point(|&a| a < target).clamp(1, ARC_SAMPLES);
        let (a0, a1) = (self.arc[i - 1], self.arc[i]);
        let local = if a1 > a0 { (target - a0) / (a1 - a0) } else { 0.0 };
        ((i - 1) as f64 + local) / ARC_SAMPLES as f64
    }
}

fn bezier(c: &[Point3<f64>; 4], t: f64) -> Point3<f64> {
    let u = 1.0 - t;
    Point3::from(
        c[0].coords * (u * u * u)
            + c[1].coords * (3.0 * u * u * t)
            + c[2].coords * (3.0 * u * t * t)
            + c[3].coords * (t * t * t),
    )
}

fn bezier_tangent(c: &[Point3<f64>; 4], t: f64) -> Vector3<f64> {
    let u = 1.0 - t;
    (c[1] - c[0]) * (3.0 * u * u) + (c[2] - c[1]) * (6.0 * u * t) + (c[3] - c[2]) * (3.0 * t * t)
}

fn ease(tau: f64) -> f64 {
    tau - (TAU * tau).sin() / TAU
}

/// A bird: identity and its whole timeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Bird {
    pub identity: BirdIdentity,
    segments: Vec<Segment>,
}

/// Where a bird is between moves.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Place {
    Slot { line: usize, index: usize },
    Floor,
}

impl Bird {
    /// The pose at time `t` seconds (clamped to the simulated span).
    pub fn pose(&self, t: f64, cfg: &SynthConfig) -> BirdPose {
        let seg = segment_at(&self.segments, t);
        let position = segment_position(seg, t);
        match &seg.motion {
            Motion::Still { yaw, pitch, .. } => {
                BirdPose { position, yaw: *yaw, pitch: *pitch, activity: Activity::Perched, wing_angle: None }
            }
            Motion::Hop { from, to, .. } => {
                let d = to - from;
                BirdPose { position, yaw: d.y.atan2(d.x), pitch: 0.2, activity: Activity::Hopping, wing_angle: None }
            }
            Motion::Fly { path } => {
                let v = bezier_tangent(&path.ctrl, path.param_at(ease(segment_tau(seg, t))));
                let horizontal = (v.x * v.x + v.y * v.y).sqrt();
                let pitch = (0.5 * v.z.atan2(horizontal)).clamp(-0.5, 0.5);
                let beat = TAU * cfg.bird.flap_hz * t + self.identity.flap_phase;
                BirdPose {
                    position,
                    yaw: v.y.atan2(v.x),
                    pitch,
                    activity: Activity::Flying,
                    wing_angle: Some(0.35 + 0.95 * beat.sin()),
                }
            }
        }
    }
}

/// The ellipsoids of a bird in a pose (scaled to `body_length_m`).
pub fn bird_parts(pose: &BirdPose, identity: &BirdIdentity, body_length_m: f64) -> Vec<BirdPart> {
    let s = body_length_m / 0.15;
    let r_body = Rotation3::from_axis_angle(&Vector3::z_axis(), pose.yaw).into_inner()
        * Rotation3::from_axis_angle(&Vector3::y_axis(), -pose.pitch).into_inner();
    let place = |offset: Vector3<f64>, local_rot: Matrix3<f64>, radii: Vector3<f64>| {
        Ellipsoid::new(pose.position + r_body * (offset * s), r_body * local_rot, radii * s)
    };
    let id = Matrix3::identity();
    let v = Vector3::new;
    let mut parts = vec![
        BirdPart { part: Part::Body, shape: place(v(0.0, 0.0, 0.0), id, v(0.052, 0.03, 0.03)) },
        BirdPart { part: Part::Head, shape: place(v(0.05, 0.0, 0.024), id, v(0.021, 0.019, 0.02)) },
        BirdPart { part: Part::Beak, shape: place(v(0.072, 0.0, 0.02), id, v(0.011, 0.005, 0.005)) },
        BirdPart {
            part: Part::Tail,
            shape: place(
                v(-0.07, 0.0, -0.004),
                Rotation3::from_axis_angle(&Vector3::y_axis(), 0.25).into_inner(),
                v(0.036, 0.016, 0.004),
            ),
        },
    ];
    for side in [1.0, -1.0] {
        let wing = match pose.wing_angle {
            Some(angle) => {
                let rot = Rotation3::from_axis_angle(&Vector3::x_axis(), side * angle).into_inner();
                let centre = v(0.008, side * 0.022, 0.014) + rot * v(0.0, side * 0.052, 0.0);
                place(centre, rot, v(0.03, 0.052, 0.004))
            }
            None => place(v(-0.012, side * 0.021, 0.008), id, v(0.048, 0.011, 0.02)),
        };
        parts.push(BirdPart { part: Part::Wing, shape: wing });
    }
    for (k, side) in [1.0, -1.0].into_iter().enumerate() {
        let leg = if pose.activity == Activity::Flying {
            place(v(-0.02, side * 0.008, -0.028), id, v(0.003, 0.003, 0.01))
        } else {
            // Legs stay vertical in the world while the body pitches.
            let upright = Rotation3::from_axis_angle(&Vector3::y_axis(), pose.pitch).into_inner();
            place(v(0.005, side * 0.011, -0.038), upright, v(0.0035, 0.0035, 0.014))
        };
        parts.push(BirdPart { part: Part::Leg(identity.bands[k]), shape: leg });
    }
    parts
}

/// The colour of a bird's surface at a point of a part (unit-sphere coordinates `u`).
pub fn bird_colour(part: Part, u: &Vector3<f64>, brightness: f64) -> Rgb {
    let c = match part {
        Part::Body => {
            if u.z > 0.1 {
                let streak = value_noise2(u.x * 5.0, u.y * 9.0, 17);
                if streak > 0.62 {
                    rgb(0.2, 0.14, 0.09)
                } else {
                    rgb(0.5, 0.36, 0.22)
                }
            } else if u.z < -0.35 {
                rgb(0.68, 0.62, 0.52)
            } else {
                rgb(0.58, 0.5, 0.4)
            }
        }
        Part::Head => {
            let eye = Vector3::new(0.55, 0.75 * u.y.signum(), 0.35).normalize();
            if u.dot(&eye) > 0.965 {
                rgb(0.03, 0.03, 0.03)
            } else if u.z > 0.45 {
                rgb(0.45, 0.42, 0.4)
            } else if u.x > 0.3 && u.z < 0.0 {
                rgb(0.15, 0.12, 0.1)
            } else {
                rgb(0.62, 0.56, 0.48)
            }
        }
        Part::Beak => rgb(0.25, 0.22, 0.2),
        Part::Tail => rgb(0.3, 0.22, 0.15),
        Part::Wing => {
            if (u.x - 0.2).abs() < 0.035 && u.z > 0.0 {
                rgb(0.72, 0.68, 0.6)
            } else if value_noise2(u.x * 6.0, u.y * 3.0, 23) > 0.55 {
                rgb(0.16, 0.11, 0.07)
            } else {
                rgb(0.52, 0.36, 0.2)
            }
        }
        Part::Leg(band) => {
            if u.z > -0.15 && u.z < 0.55 {
                let c = BAND_COLOURS[band.min(BAND_COLOURS.len() - 1)].1;
                return rgb(c[0], c[1], c[2]);
            }
            rgb(0.6, 0.45, 0.4)
        }
    };
    // Real sparrows read as dull grey-brown on the footage: desaturate and darken a little.
    let grey = (c.x + c.y + c.z) / 3.0;
    (c * 0.75 + Vector3::repeat(grey) * 0.25) * (0.85 * brightness)
}

/// Simulates every bird over the configured duration.
pub fn simulate(cfg: &SynthConfig, scene: &Scene) -> Vec<Bird> {
    let mut rng = Rng::stream(cfg.seed, &[0xB1D5]);
    let n = cfg.birds;
    let duration = cfg.duration_secs.max(1.0 / cfg.fps) + 1.0;
    // Identities: band pairs in a shuffled order, as a researcher would choose them for the band
    // reader — leaving out a pair that shows the same readable colours as a bird's before it
    // (blue–red after red–blue, since the reader does not know the legs apart; white–red after
    // red–red when white is unreadable) while there are enough.
    let mut pairs: Vec<[usize; 2]> =
        (0..BAND_COLOURS.len()).flat_map(|a| (0..BAND_COLOURS.len()).map(move |b| [a, b])).collect();
    rng.shuffle(&mut pairs);
    let unreadable = crate::track::bands::colour_list(&cfg.detector.band_unreadable_colours);
    let shows = |p: &[usize; 2]| {
        let mut seen: Vec<usize> =
            p.iter().copied().filter(|&c| !unreadable.iter().any(|u| u == BAND_COLOURS[c].0)).collect();
        seen.sort_unstable();
        seen.dedup();
        seen
    };
    // Two readable colours first (a bird showing one colour is only told from another wearing
    // that colour when the other's second band is seen), then one, then the rest.
    let mut two: Vec<[usize; 2]> = Vec::new();
    let mut one: Vec<[usize; 2]> = Vec::new();
    let mut alike: Vec<[usize; 2]> = Vec::new();
    for p in pairs {
        if two.iter().chain(&one).any(|q| shows(q) == shows(&p)) {
            alike.push(p);
        } else if shows(&p).len() == 2 {
            two.push(p);
        } else {
            one.push(p);
        }
    }
    two.extend(one);
    two.extend(alike);
    let pairs = two;
    let identities: Vec<BirdIdentity> = (0..n)
        .map(|i| BirdIdentity {
            id: i + 1,
            bands: pairs[i % pairs.len()],
            brightness: 1.0 + 0.04 * rng.range(-1.0, 1.0),
            flap_phase: rng.range(0.0, TAU),
        })
        .collect();

    let mut sim = Sim {
        cfg,
        scene,
        occupied: scene.perches.iter().map(|l| vec![None; l.points.len()]).collect(),
        held: Vec::new(),
        floor: vec![None; n],
    };
    let mut places = Vec::new();
    let mut positions = Vec::new();
    let mut segments: Vec<Vec<Segment>> = vec![Vec::new(); n];
    let mut next_event = vec![0.0; n];
    for b in 0..n {
        let (place, pos) = if rng.chance(cfg.bird.floor_probability) {
            sim.floor_spot(&mut rng, b, None)
        } else {
            sim.free_slot(&mut rng, b, None).unwrap_or_else(|| sim.floor_spot(&mut rng, b, None))
        };
        places.push(place);
        positions.push(pos);
        let stay = rng.exponential(cfg.bird.perch_mean_secs).max(0.3);
        segments[b].push(Segment { t0: 0.0, t1: stay, motion: still(pos, &place, scene, &mut rng) });
        next_event[b] = stay;
    }

    loop {
        let (b, t) = match next_event.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)) {
            Some((b, &t)) if t < duration => (b, t),
            _ => break,
        };
        let from = positions[b];
        let place = places[b];
        let on_floor = matches!(place, Place::Floor);
        let hop_p = if on_floor { 0.7 } else { cfg.bird.hop_probability };
        let mut moved = None;
        if rng.chance(hop_p) {
            moved = sim.hop_target(&mut rng, b, &place, &from);
        }
        let (motion, new_place, new_pos, dur) = match moved {
            Some((np, pos)) => {
                let motion = Motion::Hop { from, to: pos, height: 0.04 };
                (motion, np, pos, cfg.bird.hop_secs)
            }
            None => {
                let separation = cfg.bird.min_flight_separation_m;
                let plan = |rng: &mut Rng, sim: &mut Sim| {
                    let (np, pos) = sim.flight_target(rng, b, &from, &positions);
                    let path = sim.flight_path(rng, &from, &pos);
                    let peak = rng
                        .range(cfg.bird.flight_speed_mps[0], cfg.bird.flight_speed_mps[1])
                        .min(2.0 + 2.5 * path.length());
                    let dur = (2.0 * path.length() / peak.max(0.5)).max(0.1);
                    (path, np, pos, dur)
                };
                if separation > 0.0 {
                    let mut clear = None;
                    for _ in 0..16 {
                        let (path, np, pos, dur) = plan(&mut rng, &mut sim);
                        if flight_is_clear(&segments, b, &path, t, dur, separation, cfg.fps) {
                            clear = Some((Motion::Fly { path }, np, pos, dur));
                            break;
                        }
                        // Give the target back (and the floor spot the bird stands on).
                        sim.release(b, &np);
                        if matches!(place, Place::Floor) {
                            sim.floor[b] = Some(from);
                        }
                    }
                    match clear {
                        Some(c) => c,
                        None => {
                            // Wait on the spot and try again.
                            let wait = 0.3;
                            if let Some(last) = segments[b].last_mut() {
                                last.t1 = t + wait;
                            }
                            next_event[b] = t + wait;
                            continue;
                        }
                    }
                } else {
                    let (path, np, pos, dur) = plan(&mut rng, &mut sim);
                    (Motion::Fly { path }, np, pos, dur)
                }
            }
        };
        // A move from the floor to the floor has already replaced the bird's one floor spot;
        // releasing the old one would drop the new. Kept as it was without the separation
        // option, so the scenes measured so far stay as they were.
        let keeps_floor = matches!(place, Place::Floor) && matches!(new_place, Place::Floor);
        if !(keeps_floor && cfg.bird.min_flight_separation_m > 0.0) {
            sim.release(b, &place);
        }
        segments[b].push(Segment { t0: t, t1: t + dur, motion });
        let mean =
            if matches!(new_place, Place::Floor) { 0.25 * cfg.bird.perch_mean_secs } else { cfg.bird.perch_mean_secs };
        let stay = rng.exponential(mean).max(0.25);
        segments[b].push(Segment {
            t0: t + dur,
            t1: t + dur + stay,
            motion: still(new_pos, &new_place, scene, &mut rng),
        });
        places[b] = new_place;
        positions[b] = new_pos;
        next_event[b] = t + dur + stay;
    }
    identities.into_iter().zip(segments).map(|(identity, segments)| Bird { identity, segments }).collect()
}

/// The segment a bird is in at time `t` (the last one after its end).
fn segment_at(segments: &[Segment], t: f64) -> &Segment {
    let i = segments.partition_point(|s| s.t1 < t).min(segments.len() - 1);
    &segments[i]
}

/// How far through its segment a bird is at time `t`, 0–1.
fn segment_tau(seg: &Segment, t: f64) -> f64 {
    if seg.t1 > seg.t0 {
        ((t - seg.t0) / (seg.t1 - seg.t0)).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Where a bird on segment `seg` is at time `t`.
fn segment_position(seg: &Segment, t: f64) -> Point3<f64> {
    let tau = segment_tau(seg, t);
    match &seg.motion {
        Motion::Still { at, .. } => *at,
        Motion::Hop { from, to, height } => {
            let mut p = from + (to - from) * tau;
            p.z += 4.0 * height * tau * (1.0 - tau);
            p
        }
        Motion::Fly { path } => bezier(&path.ctrl, path.param_at(ease(tau))),
    }
}

/// Whether bird `b` flying `path` over `[t0, t0 + dur]`, then sitting at its end, stays at least
/// `separation` from every other bird at every video frame until the others' plans end.
fn flight_is_clear(
    segments: &[Vec<Segment>],
    b: usize,
    path: &FlightPath,
    t0: f64,
    dur: f64,
    separation: f64,
    fps: f64,
) -> bool {
    let planned_until =
        segments.iter().enumerate().filter(|(c, _)| *c != b).filter_map(|(_, s)| s.last()).map(|s| s.t1);
    let end = planned_until.fold(t0 + dur, f64::max);
    let flight = Segment { t0, t1: t0 + dur, motion: Motion::Fly { path: path.clone() } };
    // After landing the bird sits at the path's end (`segment_position` clamps to it).
    let own = |t: f64| segment_position(&flight, t);
    let first = (t0 * fps).ceil() as i64;
    let last = (end * fps).floor() as i64;
    (first..=last).all(|k| {
        let t = k as f64 / fps;
        let p = own(t);
        segments.iter().enumerate().all(|(c, s)| {
            // After another bird's plan ends it will plan its next move later, around this one.
            c == b
                || s.last().is_none_or(|l| l.t1 < t)
                || (segment_position(segment_at(s, t), t) - p).norm() >= separation
        })
    })
}

fn still(at: Point3<f64>, place: &Place, scene: &Scene, rng: &mut Rng) -> Motion {
    let yaw = match place {
        Place::Slot { line, .. } => {
            scene.perches[*line].heading + if rng.chance(0.5) { 0.0 } else { PI } + 0.3 * rng.normal()
        }
        Place::Floor => rng.range(-PI, PI),
    };
    let pitch = if matches!(place, Place::Floor) { 0.15 } else { 0.35 };
    Motion::Still { at, yaw, pitch }
}

struct Sim<'a> {
    cfg: &'a SynthConfig,
    scene: &'a Scene,
    /// Which bird holds each perch slot.
    occupied: Vec<Vec<Option<usize>>>,
    /// The held slots as (bird, line, index), so spacing checks cost O(birds), not O(slots).
    held: Vec<(usize, usize, usize)>,
    /// Floor positions held by birds on (or flying to) the floor.
    floor: Vec<Option<Point3<f64>>>,
}

impl Sim<'_> {
    fn release(&mut self, b: usize, place: &Place) {
        match place {
            Place::Slot { line, index } => {
                if self.occupied[*line][*index] == Some(b) {
                    self.occupied[*line][*index] = None;
                    self.held.retain(|h| *h != (b, *line, *index));
                }
            }
            Place::Floor => self.floor[b] = None,
        }
    }

    fn slot_free(&self, line: usize, index: usize, b: usize) -> bool {
        let p = self.scene.perches[line].points[index];
        let spacing = self.cfg.bird.perch_spacing_m;
        self.occupied[line][index].is_none_or(|o| o == b)
            && self.held.iter().all(|&(o, li, si)| {
                o == b || (li, si) == (line, index) || (self.scene.perches[li].points[si] - p).norm() >= spacing
            })
            && self.floor.iter().enumerate().all(|(o, q)| o == b || q.is_none_or(|q| (q - p).norm() >= spacing))
    }

    /// A free perch slot, optionally near a point; reserves it.
    fn free_slot(
        &mut self,
        rng: &mut Rng,
        b: usize,
        near: Option<(&Point3<f64>, f64)>,
    ) -> Option<(Place, Point3<f64>)> {
        let mut candidates = Vec::new();
        for (li, line) in self.scene.perches.iter().enumerate() {
            for (si, p) in line.points.iter().enumerate() {
                if near.is_some_and(|(q, r)| (p - q).norm() > r) {
                    continue;
                }
                candidates.push((li, si));
            }
        }
        rng.shuffle(&mut candidates);
        let (li, si) = candidates.into_iter().find(|&(li, si)| self.slot_free(li, si, b))?;
        self.occupied[li][si] = Some(b);
        self.held.push((b, li, si));
        Some((Place::Slot { line: li, index: si }, self.scene.perches[li].points[si]))
    }

    fn floor_ok(&self, p: &Point3<f64>, b: usize) -> bool {
        let spacing = self.cfg.bird.perch_spacing_m;
        let [[x0, x1], [y0, y1]] = self.scene.floor_area;
        p.x >= x0
            && p.x <= x1
            && p.y >= y0
            && p.y <= y1
            && self.scene.bowls.iter().all(|bw| ((p.x - bw.x).powi(2) + (p.y - bw.y).powi(2)).sqrt() > bw.r + 0.06)
            && self.floor.iter().enumerate().all(|(o, q)| o == b || q.is_none_or(|q| (q - p).norm() >= spacing))
            && !self.scene.primitives.iter().any(|pr| pr.shape.contains(p, 0.05))
    }

    /// A free floor spot (near a point, or near a bowl, or anywhere); reserves it.
    fn floor_spot(&mut self, rng: &mut Rng, b: usize, near: Option<&Point3<f64>>) -> (Place, Point3<f64>) {
        let [[x0, x1], [y0, y1]] = self.scene.floor_area;
        let z = 0.05 * self.cfg.bird.body_length_m / 0.15;
        let mut p = Point3::new((x0 + x1) / 2.0, (y0 + y1) / 2.0, z);
        for attempt in 0..200 {
            let centre = match near {
                Some(q) if attempt < 100 => Some((q.x, q.y, 0.35)),
                _ if !self.scene.bowls.is_empty() && rng.chance(0.6) => {
                    let bw = self.scene.bowls[rng.below(self.scene.bowls.len())];
                    Some((bw.x, bw.y, bw.r + 0.3))
                }
                _ => None,
            };
            p = match centre {
                Some((cx, cy, r)) => Point3::new(cx + rng.range(-r, r), cy + rng.range(-r, r), z),
                None => Point3::new(rng.range(x0, x1), rng.range(y0, y1), z),
            };
            if self.floor_ok(&p, b) {
                break;
            }
        }
        self.floor[b] = Some(p);
        (Place::Floor, p)
    }

    fn hop_target(
        &mut self,
        rng: &mut Rng,
        b: usize,
        place: &Place,
        from: &Point3<f64>,
    ) -> Option<(Place, Point3<f64>)> {
        match place {
            Place::Slot { line, index } => {
                let len = self.scene.perches[*line].points.len();
                let mut options = Vec::new();
                if *index > 0 {
                    options.push(index - 1);
                }
                if index + 1 < len {
                    options.push(index + 1);
                }
                rng.shuffle(&mut options);
                let si = options.into_iter().find(|&si| self.slot_free(*line, si, b))?;
                self.occupied[*line][si] = Some(b);
                self.held.push((b, *line, si));
                Some((Place::Slot { line: *line, index: si }, self.scene.perches[*line].points[si]))
            }
            Place::Floor => {
                for _ in 0..20 {
                    let a = rng.range(-PI, PI);
                    let d = rng.range(0.05, 0.15);
                    let p = Point3::new(from.x + d * a.cos(), from.y + d * a.sin(), from.z);
                    if self.floor_ok(&p, b) {
                        self.floor[b] = Some(p);
                        return Some((Place::Floor, p));
                    }
                }
                None
            }
        }
    }

    fn flight_target(
        &mut self,
        rng: &mut Rng,
        b: usize,
        from: &Point3<f64>,
        positions: &[Point3<f64>],
    ) -> (Place, Point3<f64>) {
        let cfg = &self.cfg.bird;
        for _ in 0..10 {
            let choice = if positions.len() > 1 && rng.chance(cfg.follow_probability) {
                let mut other = rng.below(positions.len() - 1);
                if other >= b {
                    other += 1;
                }
                let q = positions[other];
                if q.z < 0.2 {
                    Some(self.floor_spot(rng, b, Some(&q)))
                } else {
                    self.free_slot(rng, b, Some((&q, 0.45)))
                }
            } else if rng.chance(cfg.floor_probability) {
                Some(self.floor_spot(rng, b, None))
            } else {
                self.free_slot(rng, b, None)
            };
            if let Some((place, pos)) = choice {
                if (pos - from).norm() >= 0.5 {
                    return (place, pos);
                }
                // Too close for a flight: give the reservation back and choose again.
                self.release(b, &place);
            }
        }
        self.floor_spot(rng, b, None)
    }

    fn flight_path(&self, rng: &mut Rng, from: &Point3<f64>, to: &Point3<f64>) -> FlightPath {
        let s = self.scene;
        let margin = 0.12;
        let clamp = |p: Point3<f64>| {
            Point3::new(
                p.x.clamp(margin, s.width_m - margin),
                p.y.clamp(margin, s.length_m - margin),
                p.z.clamp(0.05, s.height_m - 0.15),
            )
        };
        let d = to - from;
        let horizontal = Vector3::new(d.x, d.y, 0.0);
        let side = if horizontal.norm() > 1e-6 { Vector3::new(-d.y, d.x, 0.0).normalize() } else { Vector3::x() };
        let mut best = None;
        for _ in 0..12 {
            let lift = d.norm() * 0.3;
            let c1 = clamp(
                from + d * 0.25 + Vector3::z() * rng.range(0.1, 0.3 + lift) + side * (0.35 * d.norm() * rng.normal()),
            );
            let c2 = clamp(
                to - d * 0.25 + Vector3::z() * rng.range(0.1, 0.25 + lift) + side * (0.35 * d.norm() * rng.normal()),
            );
            let path = FlightPath::new([*from, c1, c2, *to]);
            let clear = (3..=27).all(|i| {
                let p = bezier(&path.ctrl, i as f64 / 30.0);
                !s.primitives.iter().any(|pr| pr.shape.contains(&p, 0.05))
            });
            best = Some(path);
            if clear {
                break;
            }
        }
        best.expect("at least one candidate path")
    }
}
