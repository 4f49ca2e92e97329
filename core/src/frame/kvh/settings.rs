//! The KVH's output settings, config `[source.kvh1750]`: what the frame's fields hold, which the
//! frame itself does not say.

use serde::{Deserialize, Serialize};

use crate::frame::settings::{SettingsError, check_rate};
use crate::frame::units::{DEG, STANDARD_GRAVITY_M_S2};

/// Default `rotation`: delta angles in radians, the KVH factory setting.
pub(super) const DEFAULT_ROTATION: KvhRotation = KvhRotation::DeltaRad;
/// Default `acceleration`: g.
pub(super) const DEFAULT_ACCELERATION: KvhAcceleration = KvhAcceleration::G;
/// Default `rate_hz`: 1000 samples/s (the most 921600 baud carries).
pub(super) const DEFAULT_RATE_HZ: f64 = 1000.0;

/// What the rotation fields hold (a device setting, `=rotfmt` and `=rotunits`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
pub enum KvhRotation {
    /// Delta angle per sample, rad.
    #[serde(rename = "delta_rad")]
    DeltaRad,
    /// Delta angle per sample, degrees.
    #[serde(rename = "delta_deg")]
    DeltaDeg,
    /// Angular rate, rad/s.
    #[serde(rename = "rate_rad_s")]
    RateRadS,
    /// Angular rate, °/s.
    #[serde(rename = "rate_deg_s")]
    RateDegS,
}

/// What the acceleration fields hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
pub enum KvhAcceleration {
    /// Specific force in g (+1 g on the axis pointing up).
    #[serde(rename = "g")]
    G,
    /// Delta velocity per sample, m/s.
    #[serde(rename = "delta_m_s")]
    DeltaMS,
}

/// The device's output settings, config `[source.kvh1750]` (INTERFACE.md §2).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct KvhSettings {
    /// `rotation`: `"delta_rad"` | `"delta_deg"` | `"rate_rad_s"` | `"rate_deg_s"`.
    pub rotation: KvhRotation,
    /// `acceleration`: `"g"` | `"delta_m_s"`.
    pub acceleration: KvhAcceleration,
    /// `rate_hz`: the output rate. The sample interval of Formats A and C, whose 7-bit sequence
    /// cannot say it, and the divisor of delta angles and velocities.
    pub rate_hz: f64,
}

impl Default for KvhSettings {
    fn default() -> Self {
        KvhSettings {
            rotation: DEFAULT_ROTATION,
            acceleration: DEFAULT_ACCELERATION,
            rate_hz: DEFAULT_RATE_HZ,
        }
    }
}

impl KvhSettings {
    /// Checks the values serde cannot: `rate_hz` finite and positive.
    pub(crate) fn validate(&self) -> Result<(), SettingsError> {
        check_rate("rate_hz", self.rate_hz)
    }

    /// Factor from the rotation field to rad/s.
    pub(super) fn gyro_scale(&self) -> f64 {
        match self.rotation {
            KvhRotation::DeltaRad => self.rate_hz,
            KvhRotation::DeltaDeg => self.rate_hz * DEG,
            KvhRotation::RateRadS => 1.0,
            KvhRotation::RateDegS => DEG,
        }
    }

    /// Factor from the acceleration field to m/s².
    pub(super) fn accel_scale(&self) -> f64 {
        match self.acceleration {
            KvhAcceleration::G => STANDARD_GRAVITY_M_S2,
            KvhAcceleration::DeltaMS => self.rate_hz,
        }
    }
}
