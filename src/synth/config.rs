//! Every parameter of the synthetic aviary in one documented struct. These are properties of the
//! simulated world (sizes, speeds, rates), not engine thresholds, so they live here and not in
//! `crate::config`. A generated project records the values it used in `synth.toml`.

use serde::{Deserialize, Serialize};

/// The whole simulation: scene, cameras, birds, detector model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Seed of every random choice (scene layout, textures, birds, detector noise). Same seed →
    /// bit-identical files. Default 1.
    pub seed: u64,
    /// Number of birds. Default 20 (the real enclosures hold about 20).
    pub birds: usize,
    /// Length of the scene, seconds. Default 10.
    pub duration_secs: f64,
    /// Frame rate, frames per second. Default 30 (the study's GoPros).
    pub fps: f64,
    /// Number of cameras, 1–8; the first five are the study's layout. Default 5.
    pub cameras: usize,
    /// Render and write the videos. Off: only the CSV ground truth, calibration and simulated
    /// detections (boxes from a sparse depth test), for minutes-long tracking scenes.
    pub render_video: bool,
    /// Image width, pixels. Default 1920 (GoPro 1080p). Smaller sizes scale the intrinsics.
    pub width_px: u32,
    /// Image height, pixels. Default 1080.
    pub height_px: u32,
    pub scene: SceneConfig,
    pub lens: LensConfig,
    pub render: RenderConfig,
    pub bird: BirdConfig,
    pub detector: DetectorSimConfig,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            birds: 20,
            duration_secs: 10.0,
            fps: 30.0,
            cameras: 5,
            render_video: true,
            width_px: 1920,
            height_px: 1080,
            scene: SceneConfig::default(),
            lens: LensConfig::default(),
            render: RenderConfig::default(),
            bird: BirdConfig::default(),
            detector: DetectorSimConfig::default(),
        }
    }
}

impl SynthConfig {
    /// Number of frames of the scene.
    pub fn frame_count(&self) -> usize {
        (self.duration_secs * self.fps).round().max(1.0) as usize
    }
}

/// The enclosure and its furniture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// Inner extent along x (the short side), metres. Default 2.44 (8 ft, the study's enclosures).
    pub width_m: f64,
    /// Extent along y (the long side), metres. Default 4.572 (15 ft).
    pub length_m: f64,
    /// Height, metres. Default 2.44 (8 ft).
    pub height_m: f64,
    /// Side of the square frame tubes, metres. Default 0.04.
    pub bar_m: f64,
    /// Height of the mid-wall horizontal rail, metres. Default 1.22 (half the height).
    pub mid_rail_m: f64,
    /// Door in the front wall (y = 0): its two posts' x positions, metres. Default 0.73 and 1.70
    /// (as estimated on the encl4 footage: a 0.97 m door about centred on the wall).
    pub door_x_m: [f64; 2],
    /// Height of the door's header bar, metres. Default 2.0.
    pub door_top_m: f64,
    /// Wire mesh ("hardware cloth") pitch, metres. Default 0.0127 (1/2 inch).
    pub mesh_pitch_m: f64,
    /// Wire thickness, metres. Default 0.0012.
    pub mesh_wire_m: f64,
    /// Number of branch perches. Default 4.
    pub branches: usize,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            width_m: 2.44,
            length_m: 4.572,
            height_m: 2.44,
            bar_m: 0.04,
            mid_rail_m: 1.22,
            door_x_m: [0.73, 1.70],
            door_top_m: 2.0,
            mesh_pitch_m: 0.0127,
            mesh_wire_m: 0.0012,
            branches: 4,
        }
    }
}

/// GoPro-like lens: OpenCV's fisheye (equidistant) model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LensConfig {
    /// Focal length at 1920 px width, pixels (scaled with the width). Default 880: about 120°
    /// horizontal and 70° vertical field of view, like a GoPro's wide mode.
    pub focal_px: f64,
    /// Fisheye coefficients k1..k4 (OpenCV order). Default [0.03, 0.006, -0.002, 0.0004]: mild
    /// departure from the equidistant projection, monotonic far beyond the image corners.
    pub fisheye_k: [f64; 4],
    /// Per-camera random spread of the focal length, as a fraction. Default 0.02.
    pub focal_spread: f64,
    /// Per-camera random offset of the principal point from the image centre, pixels at 1920
    /// width. Default 8.
    pub principal_spread_px: f64,
}

impl Default for LensConfig {
    fn default() -> Self {
        Self { focal_px: 880.0, fisheye_k: [0.03, 0.006, -0.002, 0.0004], focal_spread: 0.02, principal_spread_px: 8.0 }
    }
}

/// Image formation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Rays per pixel for the static scene (1 or 4; the static scene is rendered once per camera).
    /// Default 4.
    pub static_samples: u32,
    /// Rays per pixel on birds (1 or 4). Default 4.
    pub bird_samples: u32,
    /// Standard deviation of the per-frame sensor noise, 8-bit levels. Default 1.5.
    pub noise_std: f64,
    /// Without video, a bird's visibility is sampled on at most this many pixels per box side
    /// (every pixel when the box is smaller). Default 12.
    pub no_video_grid: u32,
    /// Write lossless PNG frame folders (`frames/<cam>/%06d.png`) instead of MP4: exact pixels for
    /// evaluation, about ten times the disk space. Default off.
    pub png_frames: bool,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self { static_samples: 4, bird_samples: 4, noise_std: 1.5, no_video_grid: 12, png_frames: false }
    }
}

/// Birds: size and behaviour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BirdConfig {
    /// Body length from beak to tail tip, metres. Default 0.15 (a house sparrow).
    pub body_length_m: f64,
    /// Flight peak speed range, metres per second. Default 2–6 (flights start and end at rest).
    pub flight_speed_mps: [f64; 2],
    /// Mean time perched between moves, seconds (exponential). Default 2.5.
    pub perch_mean_secs: f64,
    /// Probability that a move is a hop along the perch (or on the floor) rather than a flight.
    /// Default 0.35.
    pub hop_probability: f64,
    /// Duration of one hop, seconds. Default 0.2.
    pub hop_secs: f64,
    /// Probability that a flight goes to a free perch next to another bird (flocking: makes
    /// birds pass and sit close to each other). Default 0.4.
    pub follow_probability: f64,
    /// Probability that a flight lands on the floor (foraging). Default 0.25.
    pub floor_probability: f64,
    /// Wing-beat frequency, hertz. Default 15.
    pub flap_hz: f64,
    /// Minimum distance between perched birds, metres. Default 0.11.
    pub perch_spacing_m: f64,
    /// Flights keep at least this distance from every other bird at every frame of the video
    /// (from the other birds' flights, hops and perches already planned), metres; a flight
    /// that cannot be planned clear (16 tries of target and path) waits 0.3 s and tries again.
    /// Default 0 = off: flights ignore the other birds, so a bird can fly through a perched one
    /// (on a 300 s, 20-bird scene their centres came within 5 cm 8.8 times a minute). Keep it at
    /// or under `perch_spacing_m` (a bird lands next to a perched one at that spacing). When on,
    /// a bird hopping from one floor spot to another also keeps the new spot reserved (off, the
    /// hop gives it up and another bird can land on it — kept so that earlier scenes stay as they
    /// were).
    pub min_flight_separation_m: f64,
}

impl Default for BirdConfig {
    fn default() -> Self {
        Self {
            body_length_m: 0.15,
            flight_speed_mps: [2.0, 6.0],
            perch_mean_secs: 2.5,
            hop_probability: 0.35,
            hop_secs: 0.2,
            follow_probability: 0.4,
            floor_probability: 0.25,
            flap_hz: 15.0,
            perch_spacing_m: 0.11,
            min_flight_separation_m: 0.0,
        }
    }
}

/// The simulated detector: what a trained YOLO model does on this footage, as rates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorSimConfig {
    /// Birds less visible than this fraction are never detected. Default 0.15.
    pub min_visible_fraction: f64,
    /// Birds whose box is smaller than this on its shorter side are never detected, pixels at
    /// 1920 width. Default 6.
    pub min_box_px: f64,
    /// Probability of missing a fully visible bird. Default 0.05.
    pub miss_rate: f64,
    /// Extra miss probability per unit of occluded fraction (a half-hidden bird is missed with
    /// `miss_rate + 0.5 · miss_rate_occluded`). Default 0.4.
    pub miss_rate_occluded: f64,
    /// Mean number of false positives per camera and frame (Poisson). Default 0.3.
    pub false_positives_per_frame: f64,
    /// Box-edge jitter: standard deviation as a fraction of the box side. Default 0.05.
    pub jitter_fraction: f64,
    /// Box-edge jitter added to the above, pixels. Default 0.7.
    pub jitter_px: f64,
    /// Two birds whose boxes overlap by at least this IoU… Default 0.1.
    pub merge_iou: f64,
    /// …are reported as one merged box with this probability. Default 0.5.
    pub merge_probability: f64,
    /// The simulated band reader (`detections/<camera>_bands.csv`): probability that a box
    /// shows each band colour of each bird inside it. Default 0.12, about what reading the
    /// colours inside the boxes of rendered video gives (see README, *Identity by leg bands*).
    pub band_read_probability: f64,
    /// The simulated band reader: probability that a box (a false positive included) also
    /// shows a colour none of its birds wears, drawn among the readable ones. Default 0.01.
    pub band_misread_probability: f64,
    /// The simulated band reader never reports these colours, comma-separated. Default "white"
    /// (on rendered video a white band looks like the wing bar).
    pub band_unreadable_colours: String,
}

impl Default for DetectorSimConfig {
    fn default() -> Self {
        Self {
            min_visible_fraction: 0.15,
            min_box_px: 6.0,
            miss_rate: 0.05,
            miss_rate_occluded: 0.4,
            false_positives_per_frame: 0.3,
            jitter_fraction: 0.05,
            jitter_px: 0.7,
            merge_iou: 0.1,
            merge_probability: 0.5,
            band_read_probability: 0.12,
            band_misread_probability: 0.01,
            band_unreadable_colours: "white".into(),
        }
    }
}
