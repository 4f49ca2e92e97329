//! Sinusoids: the sway's and the vehicle's motions are sums of them.

/// One sinusoid of the sway or the vehicle's motion.
#[derive(Clone, Copy, Debug)]
pub(super) struct Wave {
    pub(super) amplitude: f64,
    pub(super) omega: f64,
    pub(super) phase: f64,
}

impl Wave {
    /// No motion.
    pub(super) const NONE: Wave = Wave {
        amplitude: 0.0,
        omega: 0.0,
        phase: 0.0,
    };
}

/// The sum of `waves` at `t`.
pub(super) fn sum(waves: &[Wave], t: f64) -> f64 {
    waves
        .iter()
        .map(|w| w.amplitude * (w.omega * t + w.phase).sin())
        .sum()
}
