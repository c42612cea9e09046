//! An interacting-multiple-model (IMM) filter with two motion modes of a bird: *perched* (the
//! position stays where it is, up to a small drift; velocity and acceleration near zero) and
//! *moving* (the constant-acceleration model of [`super::kalman`]). Small aviary birds spend most
//! of their time perched, often shoulder to shoulder; a single constant-acceleration filter turns
//! the jitter and occlusion bias of their boxes into velocities and wanders between neighbours,
//! while the perched mode holds still, and the mode probabilities switch to the moving model
//! within a few frames of a take-off.
//!
//! Each step mixes the two mode-conditioned filters by the Markov switching probabilities,
//! predicts each with its own model, and after an update re-weighs the modes by how well each
//! predicted the observation (Bar-Shalom's IMM). Gating and assignment use the moment-matched
//! combination. With the perched mode off the filter is exactly the constant-acceleration one.

use super::kalman::{Covariance, Innovation, Kalman3d, MotionModel, State};
use crate::geometry::Camera;
use nalgebra::{Matrix3, Point2, Point3, Vector3};

/// The motion models of one time step and the mode switching probabilities.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeModels {
    /// The constant-acceleration model (the moving mode).
    pub moving: MotionModel,
    /// The perched mode, `None` when it is off.
    pub perched: Option<PerchedModes>,
}

/// The perched mode and how often birds switch between the modes.
#[derive(Debug, Clone, PartialEq)]
pub struct PerchedModes {
    pub model: MotionModel,
    /// Probability per frame that a perched bird starts moving.
    pub p_perched_to_moving: f64,
    /// Probability per frame that a moving bird settles.
    pub p_moving_to_perched: f64,
}

impl ModeModels {
    /// `perched` is `(drift std per frame m, mean perched secs, mean moving secs)`, or `None`.
    pub fn new(dt_secs: f64, jerk_psd_m2_per_s5: f64, perched: Option<(f64, f64, f64)>) -> Self {
        Self {
            moving: MotionModel::new(dt_secs, jerk_psd_m2_per_s5),
            perched: perched.map(|(drift_std_m, perched_secs, moving_secs)| PerchedModes {
                model: MotionModel::stationary(dt_secs, drift_std_m),
                p_perched_to_moving: (dt_secs / perched_secs).clamp(1e-6, 0.5),
                p_moving_to_perched: (dt_secs / moving_secs).clamp(1e-6, 0.5),
            }),
        }
    }

    /// The tracker's models for frames at `fps`, with the jerk PSD `jerk_psd_m2_per_s5` (the
    /// tracker's own, or the encounter scorer's).
    pub fn from_config(cfg: &crate::config::TrackingConfig, fps: f64, jerk_psd_m2_per_s5: f64) -> Self {
        Self::new(
            1.0 / fps,
            jerk_psd_m2_per_s5,
            cfg.perched_mode.then_some((cfg.perched_drift_std_m, cfg.perched_mean_secs, cfg.moving_mean_secs)),
        )
    }

    pub fn dt_secs(&self) -> f64 {
        self.moving.dt_secs
    }
}

/// One bird's filter: the mode-conditioned filters `[perched, moving]` and their probabilities.
#[derive(Debug, Clone, PartialEq)]
pub struct ImmFilter {
    /// `[moving]` with the perched mode off, `[perched, moving]` with it on.
    modes: Vec<Kalman3d>,
    probabilities: Vec<f64>,
    /// The moment-matched combination, kept up to date after every step.
    combined: Kalman3d,
}

/// ln N(ν; 0, S) up to the constant shared by every mode: −½ (d² + ln det S).
fn log_likelihood(inn: &Innovation) -> f64 {
    -0.5 * inn.cost()
}

/// The single Gaussian with the mean and covariance of the mixture Σ wᵢ N(xᵢ, Pᵢ) (weights
/// summing to 1): the IMM's mixing and its combined estimate.
fn moment_match(modes: &[Kalman3d], weights: &[f64]) -> Kalman3d {
    let mut state = State::zeros();
    for (m, &w) in modes.iter().zip(weights) {
        state += m.state * w;
    }
    let mut covariance = Covariance::zeros();
    for (m, &w) in modes.iter().zip(weights) {
        let d = m.state - state;
        covariance += (m.covariance + d * d.transpose()) * w;
    }
    Kalman3d { state, covariance: (covariance + covariance.transpose()) * 0.5 }
}

impl ImmFilter {
    /// A filter at rest at `position`; with the perched mode on, a new bird starts perched and
    /// moving with equal probability.
    pub fn new(
        position: &Point3<f64>,
        position_std_m: f64,
        velocity_std: f64,
        acceleration_std: f64,
        models: &ModeModels,
    ) -> Self {
        let moving = Kalman3d::new(position, position_std_m, velocity_std, acceleration_std);
        let (modes, probabilities) = if models.perched.is_some() {
            (vec![moving.clone(), moving.clone()], vec![0.5, 0.5])
        } else {
            (vec![moving.clone()], vec![1.0])
        };
        Self { modes, probabilities, combined: moving }
    }

    /// The combined estimate (what gap closing and the outputs see).
    pub fn combined(&self) -> &Kalman3d {
        &self.combined
    }

    pub fn position(&self) -> Point3<f64> {
        self.combined.position()
    }

    pub fn velocity(&self) -> Vector3<f64> {
        self.combined.velocity()
    }

    /// Probability that the bird is perched (0 with the perched mode off).
    pub fn perched_probability(&self) -> f64 {
        if self.modes.len() == 2 {
            self.probabilities[0]
        } else {
            0.0
        }
    }

    fn recombine(&mut self) {
        self.combined =
            if self.modes.len() == 1 { self.modes[0].clone() } else { moment_match(&self.modes, &self.probabilities) };
    }

    /// One prediction step: mixing of the modes, then each mode's own prediction.
    pub fn predict(&mut self, models: &ModeModels) {
        let Some(perched) = models.perched.as_ref().filter(|_| self.modes.len() == 2) else {
            self.modes[0].predict(&models.moving);
            self.recombine();
            return;
        };
        let (a, b) = (perched.p_perched_to_moving, perched.p_moving_to_perched);
        // transition[i][j]: from mode i to mode j (0 perched, 1 moving).
        let transition = [[1.0 - a, a], [b, 1.0 - b]];
        let mu = &self.probabilities;
        let c: Vec<f64> = (0..2).map(|j| (0..2).map(|i| transition[i][j] * mu[i]).sum()).collect();
        let mut mixed = Vec::with_capacity(2);
        for j in 0..2 {
            if c[j] <= 0.0 {
                mixed.push(self.modes[j].clone());
                continue;
            }
            let w: Vec<f64> = (0..2).map(|i| transition[i][j] * mu[i] / c[j]).collect();
            mixed.push(moment_match(&self.modes, &w));
        }
        mixed[0].predict(&perched.model);
        mixed[1].predict(&models.moving);
        self.modes = mixed;
        self.probabilities = c;
        self.recombine();
    }

    /// Scales the moving mode's acceleration (coasting, see [`Kalman3d::damp_acceleration`]).
    pub fn damp_acceleration(&mut self, factor: f64) {
        if let Some(moving) = self.modes.last_mut() {
            moving.damp_acceleration(factor);
        }
        self.recombine();
    }

    /// The gating quantities of an observation against the mixture of the modes: it passes the
    /// gate when it passes any mode's (a take-off lies far outside the perched mode's gate but
    /// inside the moving mode's), its distance is that best mode's, and its cost is the negative
    /// log of the mixture likelihood Σ μⱼ N(νⱼ; 0, Sⱼ) (twice, as [`Innovation::cost`]).
    fn mixture(&self, innovation: impl Fn(&Kalman3d) -> Option<Innovation>) -> Option<Innovation> {
        if self.modes.len() == 1 {
            return innovation(&self.modes[0]);
        }
        let per_mode: Vec<Innovation> = self.modes.iter().map(&innovation).collect::<Option<_>>()?;
        self.mix(&per_mode)
    }

    /// The mixture of the modes' innovations (one per mode, in order).
    fn mix(&self, per_mode: &[Innovation]) -> Option<Innovation> {
        if let [one] = per_mode {
            return Some(*one);
        }
        let best = per_mode.iter().min_by(|a, b| a.mahalanobis_sq.total_cmp(&b.mahalanobis_sq))?;
        let terms: Vec<f64> =
            per_mode.iter().zip(&self.probabilities).map(|(inn, &p)| p.max(1e-300).ln() - 0.5 * inn.cost()).collect();
        let max = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let log_mixture = max + terms.iter().map(|t| (t - max).exp()).sum::<f64>().ln();
        let cost = -2.0 * log_mixture;
        cost.is_finite().then_some(Innovation {
            mahalanobis_sq: best.mahalanobis_sq,
            ln_det: cost - best.mahalanobis_sq,
            distance: best.distance,
        })
    }

    pub fn innovation_3d(&self, observed: &Point3<f64>, std_m: f64) -> Option<Innovation> {
        self.mixture(|m| m.innovation_3d(observed, std_m))
    }

    /// As [`Self::innovation_3d`] with a full measurement covariance.
    pub fn innovation_3d_cov(&self, observed: &Point3<f64>, r: &Matrix3<f64>) -> Option<Innovation> {
        self.mixture(|m| m.innovation_3d_cov(observed, r))
    }

    /// As [`Self::update_3d`] with a full measurement covariance.
    pub fn update_3d_cov(&mut self, observed: &Point3<f64>, r: &Matrix3<f64>) -> bool {
        self.update_with(|m| m.innovation_3d_cov(observed, r), |m| m.update_3d_cov(observed, r))
    }

    pub fn innovation_pixel(&self, camera: &Camera, pixel: &Point2<f64>, std_px: f64) -> Option<Innovation> {
        self.mixture(|m| m.innovation_pixel(camera, pixel, std_px))
    }

    /// Each mode's [`Kalman3d::pixel_gate`] in one camera, for gating many pixels of it
    /// ([`Self::innovation_gated`]); `None` when a mode's prediction does not project.
    pub fn pixel_gates(&self, camera: &Camera, std_px: f64) -> Option<Vec<super::kalman::PixelGate>> {
        self.modes.iter().map(|m| m.pixel_gate(camera, std_px)).collect()
    }

    /// [`Self::innovation_pixel`] of a pixel from the camera's gates (the same values).
    pub fn innovation_gated(&self, gates: &[super::kalman::PixelGate], pixel: &Point2<f64>) -> Option<Innovation> {
        let per_mode: Vec<Innovation> = gates.iter().map(|g| g.innovation(pixel)).collect::<Option<_>>()?;
        self.mix(&per_mode)
    }

    /// Updates every mode and re-weighs them by their likelihoods; false (state unchanged) when
    /// no mode could take the observation.
    fn update_with(
        &mut self,
        innovation: impl Fn(&Kalman3d) -> Option<Innovation>,
        update: impl Fn(&mut Kalman3d) -> bool,
    ) -> bool {
        let mut next = self.modes.clone();
        let mut log_l = Vec::with_capacity(next.len());
        for m in next.iter_mut() {
            let Some(inn) = innovation(m) else { return false };
            if !update(m) {
                return false;
            }
            log_l.push(log_likelihood(&inn));
        }
        let max = log_l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let weights: Vec<f64> = self.probabilities.iter().zip(&log_l).map(|(p, l)| p * (l - max).exp()).collect();
        let total: f64 = weights.iter().sum();
        if !(total.is_finite() && total > 0.0) {
            return false;
        }
        // A floor keeps a mode from dying out completely (it must be able to come back).
        let floor = 1e-4;
        let mut probabilities: Vec<f64> = weights.iter().map(|w| (w / total).max(floor)).collect();
        let norm: f64 = probabilities.iter().sum();
        probabilities.iter_mut().for_each(|p| *p /= norm);
        self.modes = next;
        self.probabilities = probabilities;
        self.recombine();
        true
    }

    /// Updates with a triangulated position.
    pub fn update_3d(&mut self, observed: &Point3<f64>, std_m: f64) -> bool {
        self.update_with(|m| m.innovation_3d(observed, std_m), |m| m.update_3d(observed, std_m))
    }

    /// Updates with one camera's pixel.
    pub fn update_pixel(&mut self, camera: &Camera, pixel: &Point2<f64>, std_px: f64) -> bool {
        self.update_with(|m| m.innovation_pixel(camera, pixel, std_px), |m| m.update_pixel(camera, pixel, std_px))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn models() -> ModeModels {
        ModeModels::new(1.0 / 30.0, 2000.0, Some((0.002, 2.5, 1.0)))
    }

    /// Deterministic pseudo-noise in [-1, 1].
    fn noise(i: usize, axis: usize) -> f64 {
        (((i * 7919 + axis * 104_729) % 1000) as f64 / 500.0) - 1.0
    }

    #[test]
    fn a_perched_bird_is_held_still_and_a_take_off_switches_to_the_moving_mode() {
        let m = models();
        let perch = Point3::new(1.0, 2.0, 1.5);
        let mut imm = ImmFilter::new(&perch, 0.015, 3.0, 10.0, &m);
        let mut ca = Kalman3d::new(&perch, 0.015, 3.0, 10.0);
        let mut worst_imm: f64 = 0.0;
        let mut worst_ca: f64 = 0.0;
        for i in 1..150 {
            imm.predict(&m);
            ca.predict(&m.moving);
            // Box-centre jitter of ±1.5 cm.
            let obs = perch + Vector3::new(noise(i, 0), noise(i, 1), noise(i, 2)) * 0.015;
            assert!(imm.update_3d(&obs, 0.015));
            assert!(ca.update_3d(&obs, 0.015));
            if i > 30 {
                worst_imm = worst_imm.max((imm.position() - perch).norm());
                worst_ca = worst_ca.max((ca.position() - perch).norm());
            }
        }
        assert!(imm.perched_probability() > 0.9, "perched probability {}", imm.perched_probability());
        assert!(worst_imm < worst_ca, "perched {worst_imm} m vs constant acceleration {worst_ca} m");
        // Ten frames coasting: the perched estimate stays on the perch.
        let mut coast = imm.clone();
        for _ in 0..10 {
            coast.predict(&m);
        }
        assert!((coast.position() - perch).norm() < 0.01);
        // Take-off at 3 m/s along x.
        let mut last = perch;
        for i in 1..=15 {
            imm.predict(&m);
            last = perch + Vector3::new(3.0 * i as f64 / 30.0, 0.0, 0.0);
            assert!(imm.update_3d(&last, 0.015));
        }
        assert!(imm.perched_probability() < 0.1, "perched probability {}", imm.perched_probability());
        assert!((imm.position() - last).norm() < 0.03);
        assert!((imm.velocity().x - 3.0).abs() < 0.6, "velocity {}", imm.velocity());
    }

    #[test]
    fn with_the_perched_mode_off_it_is_the_constant_acceleration_filter() {
        let m = ModeModels::new(1.0 / 30.0, 2000.0, None);
        let start = Point3::new(0.5, 0.5, 0.5);
        let mut imm = ImmFilter::new(&start, 0.015, 3.0, 10.0, &m);
        let mut ca = Kalman3d::new(&start, 0.015, 3.0, 10.0);
        for i in 1..40 {
            imm.predict(&m);
            ca.predict(&m.moving);
            let obs = start + Vector3::new(0.1 * i as f64, noise(i, 1) * 0.01, 0.0);
            assert!(imm.update_3d(&obs, 0.015));
            assert!(ca.update_3d(&obs, 0.015));
        }
        assert_eq!(imm.combined(), &ca);
        assert_eq!(imm.perched_probability(), 0.0);
        assert!(!imm.update_3d(&Point3::new(f64::NAN, 0.0, 0.0), 0.015));
    }
}
