//! The STIM300's output settings, config `[source.stim300]`: what the fields hold and the part's
//! accelerometer range, which the datagram itself does not say.

use serde::{Deserialize, Serialize};

use super::wire::{GYRO_INCREMENT_DEG_PER_LSB, GYRO_RATE_DEG_S_PER_LSB};
use crate::frame::settings::{SettingsError, check_rate};
use crate::frame::units::{DEG, STANDARD_GRAVITY_M_S2};

/// Default `gyro_output`.
pub(super) const DEFAULT_GYRO_OUTPUT: GyroOutput = GyroOutput::Rate;
/// Default `accel_output`.
pub(super) const DEFAULT_ACCEL_OUTPUT: AccelOutput = AccelOutput::Acceleration;
/// Default `accel_range_g`: 10 g, the most common part number.
pub(super) const DEFAULT_ACCEL_RANGE: AccelRange = AccelRange::G10;
/// Default `rate_hz`: 2000 samples/s, the factory setting.
pub(super) const DEFAULT_RATE_HZ: f64 = 2000.0;

/// What the gyro fields hold (a device setting).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
pub enum GyroOutput {
    /// Angular rate, 2^-14 °/s per LSB.
    #[serde(rename = "rate")]
    Rate,
    /// Angle increment per sample, 2^-21 ° per LSB.
    #[serde(rename = "increment")]
    Increment,
}

/// What the accelerometer fields hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
pub enum AccelOutput {
    /// Acceleration (specific force), scale by range.
    #[serde(rename = "acceleration")]
    Acceleration,
    /// Velocity increment per sample, scale by range.
    #[serde(rename = "increment")]
    Increment,
}

/// The accelerometer range of the part, g; it sets the scale. Written as the number in config.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(try_from = "u32", into = "u32")]
pub enum AccelRange {
    /// ±5 g.
    G5,
    /// ±10 g.
    G10,
    /// ±30 g.
    G30,
    /// ±80 g.
    G80,
}

impl TryFrom<u32> for AccelRange {
    type Error = String;
    fn try_from(g: u32) -> Result<Self, String> {
        match g {
            5 => Ok(AccelRange::G5),
            10 => Ok(AccelRange::G10),
            30 => Ok(AccelRange::G30),
            80 => Ok(AccelRange::G80),
            _ => Err(format!(
                "accelerometer range must be 5, 10, 30 or 80 g, not {g}"
            )),
        }
    }
}

impl From<AccelRange> for u32 {
    fn from(r: AccelRange) -> u32 {
        match r {
            AccelRange::G5 => 5,
            AccelRange::G10 => 10,
            AccelRange::G30 => 30,
            AccelRange::G80 => 80,
        }
    }
}

impl AccelRange {
    /// Acceleration scale, g per LSB: 2^-20, 2^-19, 2^-18, 2^-16 (datasheet).
    pub(crate) fn g_per_lsb(self) -> f64 {
        match self {
            AccelRange::G5 => 1.0 / 1_048_576.0,
            AccelRange::G10 => 1.0 / 524_288.0,
            AccelRange::G30 => 1.0 / 262_144.0,
            AccelRange::G80 => 1.0 / 65_536.0,
        }
    }

    /// Velocity-increment scale, m/s per LSB per sample: 2^-23, 2^-22, 2^-21, 2^-19.
    pub(crate) fn m_s_per_lsb(self) -> f64 {
        match self {
            AccelRange::G5 => 1.0 / 8_388_608.0,
            AccelRange::G10 => 1.0 / 4_194_304.0,
            AccelRange::G30 => 1.0 / 2_097_152.0,
            AccelRange::G80 => 1.0 / 524_288.0,
        }
    }
}

/// Config `[source.stim300]` (INTERFACE.md §2).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Stim300Settings {
    /// `gyro_output`: `"rate"` | `"increment"`.
    pub gyro_output: GyroOutput,
    /// `accel_output`: `"acceleration"` | `"increment"`.
    pub accel_output: AccelOutput,
    /// `accel_range_g`: 5 | 10 | 30 | 80.
    pub accel_range_g: AccelRange,
    /// `rate_hz`: the output rate; `dt_s` and the divisor of increments.
    pub rate_hz: f64,
}

impl Default for Stim300Settings {
    fn default() -> Self {
        Stim300Settings {
            gyro_output: DEFAULT_GYRO_OUTPUT,
            accel_output: DEFAULT_ACCEL_OUTPUT,
            accel_range_g: DEFAULT_ACCEL_RANGE,
            rate_hz: DEFAULT_RATE_HZ,
        }
    }
}

impl Stim300Settings {
    /// Checks the values serde cannot: `rate_hz` finite and positive.
    pub(crate) fn validate(&self) -> Result<(), SettingsError> {
        check_rate("rate_hz", self.rate_hz)
    }

    /// Factor from a gyro LSB to rad/s.
    pub(super) fn gyro_scale(&self) -> f64 {
        match self.gyro_output {
            GyroOutput::Rate => GYRO_RATE_DEG_S_PER_LSB * DEG,
            GyroOutput::Increment => GYRO_INCREMENT_DEG_PER_LSB * DEG * self.rate_hz,
        }
    }

    /// Factor from an accelerometer LSB to m/s².
    pub(super) fn accel_scale(&self) -> f64 {
        match self.accel_output {
            AccelOutput::Acceleration => self.accel_range_g.g_per_lsb() * STANDARD_GRAVITY_M_S2,
            AccelOutput::Increment => self.accel_range_g.m_s_per_lsb() * self.rate_hz,
        }
    }
}
