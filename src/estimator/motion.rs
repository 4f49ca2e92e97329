//! Motion detection (physics §8).
//!
//! Quasi-static disturbances (wind sway, people boarding, an idling engine) are zero-mean: the
//! attitude wanders by a fraction of a degree and comes back. Real motion (a turn, driving, a
//! crane) is not. The detector therefore looks at what a disturbance cannot do:
//!
//! - **rotation**: the angle turned, `|∫(ω − ω_e) dt|`, over any span of the last
//!   [`HORIZON_S`] seconds, with `ω_e` the Earth rate as last estimated. Sway of ±0.05° turns
//!   by at most 0.1°; a 30° turn by 30°.
//! - **acceleration**: the mean specific force of the latest sub-block against its mean over
//!   the horizon. A tilt or a push changes it; vibration averages out.
//!
//! Thresholds are the configured ones, raised to six times the sensor's own noise over the
//! same span so that a noisy IMU does not see motion in its noise.

use super::window::Accum;
use nalgebra::Vector3;
use std::collections::VecDeque;

/// How far back the detector looks, seconds.
pub const HORIZON_S: f64 = 10.0;
/// Sub-block length, seconds: the detector's time step (shorter if the block is shorter).
pub const SUB_BLOCK_S: f64 = 0.1;
/// Thresholds never fall below this many standard deviations of the sensor noise.
const NOISE_SIGMAS: f64 = 6.0;

/// Thresholds and noise figures the detector works with, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionConfig {
    /// Angle turned that counts as motion, rad.
    pub angle_rad: f64,
    /// Change of mean specific force that counts as motion, m/s².
    pub accel_m_s2: f64,
    /// Gyro angle random walk, rad/√s.
    pub gyro_arw: f64,
    /// Accelerometer velocity random walk, m/s/√s.
    pub accel_vrw: f64,
}

/// The sliding record of recent sub-blocks.
#[derive(Clone, Debug)]
pub struct MotionDetector {
    config: MotionConfig,
    recent: VecDeque<Accum>,
    capacity: usize,
    /// Running sums of `recent` (seconds, `Σ f dt`), kept as entries come and go so the push
    /// test is O(1).
    recent_weight: f64,
    recent_accel: Vector3<f64>,
}

impl MotionDetector {
    /// A detector stepping every `sub_s` seconds.
    pub fn new(config: MotionConfig, sub_s: f64) -> Self {
        let capacity = ((HORIZON_S / sub_s).ceil() as usize).max(1);
        MotionDetector {
            config,
            recent: VecDeque::with_capacity(capacity + 1),
            capacity,
            recent_weight: 0.0,
            recent_accel: Vector3::zeros(),
        }
    }

    /// Checks one completed sub-block against the recent ones; `earth_rate` is the body-axes
    /// Earth rate to take out of the gyro (rad/s). Returns true for motion, and then forgets
    /// the past, so that motion is only reported again if it goes on.
    pub fn check(&mut self, sub: &Accum, earth_rate: &Vector3<f64>) -> bool {
        let moving = self.turned_too_far(sub, earth_rate) || self.pushed(sub);
        if moving {
            self.clear();
        } else {
            if self.recent.len() == self.capacity
                && let Some(old) = self.recent.pop_front()
            {
                self.recent_weight -= old.weight;
                self.recent_accel -= old.accel;
            }
            self.recent_weight += sub.weight;
            self.recent_accel += sub.accel;
            self.recent.push_back(*sub);
        }
        moving
    }

    /// Forgets the recent past (after a reset).
    pub fn clear(&mut self) {
        self.recent.clear();
        self.recent_weight = 0.0;
        self.recent_accel = Vector3::zeros();
    }

    /// Whether the body turned by more than the threshold over the latest 1, 2, 4, … sub-blocks
    /// and over the whole horizon. A turn shows over every span that holds it, so spans of
    /// doubling length catch slow and fast turns alike at O(log n) per sub-block.
    fn turned_too_far(&self, sub: &Accum, earth_rate: &Vector3<f64>) -> bool {
        let mut angle = sub.gyro - earth_rate * sub.weight;
        let mut span = sub.weight;
        let check = |angle: &Vector3<f64>, span: f64| {
            let threshold = self
                .config
                .angle_rad
                .max(NOISE_SIGMAS * self.config.gyro_arw * span.sqrt());
            angle.norm_squared() > threshold * threshold
        };
        if check(&angle, span) {
            return true;
        }
        let n = self.recent.len();
        let mut next = 1;
        for (i, past) in self.recent.iter().rev().enumerate() {
            angle += past.gyro - earth_rate * past.weight;
            span += past.weight;
            if i + 1 == next || i + 1 == n {
                if check(&angle, span) {
                    return true;
                }
                next *= 2;
            }
        }
        false
    }

    fn pushed(&self, sub: &Accum) -> bool {
        if self.recent_weight <= 0.0 || sub.weight <= 0.0 {
            return false;
        }
        let past_mean = self.recent_accel / self.recent_weight;
        // Noise of the difference of two means over sub.weight and the past's seconds.
        let noise = self.config.accel_vrw * (1.0 / sub.weight + 1.0 / self.recent_weight).sqrt();
        let threshold = self.config.accel_m_s2.max(NOISE_SIGMAS * noise);
        (sub.accel_mean() - past_mean).norm() > threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> MotionConfig {
        MotionConfig {
            angle_rad: 0.5f64.to_radians(),
            accel_m_s2: 0.2,
            gyro_arw: 0.0,
            accel_vrw: 0.0,
        }
    }

    fn sub(rate: Vector3<f64>, f: Vector3<f64>) -> Accum {
        let mut a = Accum::default();
        a.add(0.1, &rate, &f);
        a
    }

    #[test]
    fn slow_turn_is_caught_by_the_integral() {
        // 0.2 °/s: 0.02° per sub-block, far under the threshold, 0.5° after 2.5 s.
        let mut d = MotionDetector::new(config(), 0.1);
        let up = Vector3::new(0.0, 0.0, 9.8);
        let rate = Vector3::new(0.0, 0.0, 0.2f64.to_radians());
        let first = (0..100).position(|_| d.check(&sub(rate, up), &Vector3::zeros()));
        assert!(matches!(first, Some(24..=25)), "{first:?}");
    }

    #[test]
    fn sway_is_not_motion() {
        // ±0.05° at 0.5 Hz about x: the rate is large but the angle comes back.
        let mut d = MotionDetector::new(config(), 0.1);
        let w = 2.0 * std::f64::consts::PI * 0.5;
        for k in 0..1000 {
            let t = k as f64 * 0.1;
            let rate = 0.05f64.to_radians() * w * (w * (t + 0.05)).cos();
            let tilt = 0.05f64.to_radians() * (w * (t + 0.05)).sin();
            let f = Vector3::new(0.0, -9.8 * tilt, 9.8);
            assert!(
                !d.check(&sub(Vector3::new(rate, 0.0, 0.0), f), &Vector3::zeros()),
                "{k}"
            );
        }
    }

    #[test]
    fn a_push_is_motion() {
        let mut d = MotionDetector::new(config(), 0.1);
        let up = Vector3::new(0.0, 0.0, 9.8);
        for _ in 0..20 {
            assert!(!d.check(&sub(Vector3::zeros(), up), &Vector3::zeros()));
        }
        assert!(d.check(
            &sub(Vector3::zeros(), up + Vector3::new(0.5, 0.0, 0.0)),
            &Vector3::zeros()
        ));
    }
}
