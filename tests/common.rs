//! Shared helpers: paths of reference material and small synthetic scenes.

#![allow(dead_code)]

use aviary::geometry::{Camera, LensModel};
use nalgebra::{Matrix3, Point3, Vector3};
use std::path::PathBuf;

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared` beside the checkout.
pub fn shared() -> PathBuf {
    repo().join("../shared")
}

pub fn calib_ref() -> PathBuf {
    shared().join("reference/calib")
}

/// A fresh temporary folder.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// An empty folder for a fixture the tests of one run share, `target/tmp/fixtures/<name>`:
/// emptied at the first use in each run, so fixtures neither pile up (a static is never dropped,
/// so a shared `TempDir` would stay behind) nor carry over from an earlier run.
/// Copies the folder `from` (recursively) into `to`.
pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

pub fn fixture_dir(name: &str) -> std::path::PathBuf {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fixtures").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("fixture folder");
    dir
}

/// Generates the synthetic aviary `config` describes into `dir`, rendering with one sample per
/// pixel (fast; the tests do not need anti-aliased frames).
pub fn generate_quick(dir: &std::path::Path, mut config: aviary::synth::SynthConfig) {
    config.render.static_samples = 1;
    config.render.bird_samples = 1;
    aviary::synth::generate(dir, &config, &|_| {}).expect("generate");
}

/// A synthetic aviary without video (calibration, truth, simulated detections) at `dir`.
pub fn detections_scene(dir: &std::path::Path, seed: u64, birds: usize, secs: f64) {
    let config =
        aviary::synth::SynthConfig { seed, birds, duration_secs: secs, render_video: false, ..Default::default() };
    aviary::synth::generate(dir, &config, &|_| {}).expect("generate");
}

/// A camera looking at `target` from `eye` (z up in the world), GoPro-like intrinsics.
pub fn look_at(name: &str, eye: Point3<f64>, target: Point3<f64>, model: LensModel) -> Camera {
    let forward = (target - eye).normalize();
    let up = Vector3::z();
    let right = forward.cross(&up).normalize();
    let down = forward.cross(&right);
    // Rows of R are the camera axes expressed in the world.
    let r = Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
    let t = -(r * eye.coords);
    let k = Matrix3::new(700.0, 0.0, 960.0, 0.0, 705.0, 540.0, 0.0, 0.0, 1.0);
    let mut cam = Camera::new(name, 1920, 1080, k);
    cam.model = model;
    cam.dist = match model {
        LensModel::Standard => vec![-0.25, 0.08, 0.0005, -0.0003, -0.01],
        LensModel::Fisheye => vec![0.05, -0.01, 0.002, -0.0005],
    };
    cam.rvec = aviary::geometry::camera::rvec_from_rotation(&r);
    cam.tvec = t;
    cam
}

/// Five cameras high in the corners and mid-walls of a 2.44 × 4.572 × 2.44 m enclosure.
pub fn enclosure_rig(model: LensModel) -> Vec<Camera> {
    let centre = Point3::new(1.22, 2.286, 1.0);
    let eyes = [
        Point3::new(0.1, 0.1, 2.3),
        Point3::new(2.34, 0.1, 2.3),
        Point3::new(0.1, 4.47, 2.3),
        Point3::new(2.34, 4.47, 2.3),
        Point3::new(1.22, 0.05, 2.35),
    ];
    eyes.iter().enumerate().map(|(i, e)| look_at(&format!("cam{}", i + 1), *e, centre, model)).collect()
}

/// A small seeded generator (xorshift) so tests need no RNG crate.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}
