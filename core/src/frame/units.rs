//! The unit factors the decoders convert device units to SI with.

/// Standard gravity, m/s², the conversion factor from g (the one constant of
/// [`crate::physics::STANDARD_GRAVITY`]).
pub(super) const STANDARD_GRAVITY_M_S2: f64 = crate::physics::STANDARD_GRAVITY;

/// Degrees to radians.
pub(crate) const DEG: f64 = std::f64::consts::PI / 180.0;
