//! The file as written (INTERFACE.md §2): one struct per table, `deny_unknown_fields` everywhere,
//! so serde rejects unknown keys with their position.
//!
//! `[source]` keeps every key an `Option`: which keys were written is what the per-kind check
//! reads (`source.rs`), and the defaults of a source depend on its kind, so they are filled in
//! there. The other tables fill their defaults here: their numbers from the table of
//! `keys.rs`, the rest from `words.rs`.

use super::keys::NUMBERS;
use super::words::{
    DEFAULT_CONTROL_GROUP, DEFAULT_LOG_LEVEL, DEFAULT_MAX_CLIENTS, DEFAULT_NMEA_BAUD,
    DEFAULT_NMEA_TALKER, DEFAULT_SOCKET, DEFAULT_SOCKET_MODE, IDENTITY, NO_BIAS, PositionsMode,
    Protocol, SourceKind, WORDS,
};
use crate::frame::dbc::CanSignals;
use crate::frame::kvh::KvhSettings;
use crate::frame::stim300::Stim300Settings;
use crate::frame::text::TextSettings;
use crate::sim::Grade;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The whole file. Serialised, it is also the printed effective config (with a `[source]`
/// rebuilt from the validated source, so that it holds only what that source reads).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawConfig {
    pub source: RawSource,
    pub calibration: RawCalibration,
    pub averaging: RawAveraging,
    pub convergence: RawConvergence,
    pub sensor: RawSensor,
    pub checks: RawChecks,
    pub publish: RawPublish,
    pub log: RawLog,
    pub record: RawRecord,
    pub state: RawState,
    pub nmea: RawNmea,
    pub gnss: RawGnss,
    pub metrics: RawMetrics,
}

/// `[source]`: the keys of every kind in one flat table, as the file has them; `None` where a
/// key is not written. `source::KEYS` says which kind reads which.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawSource {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kind: Option<SourceKind>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub protocol: Option<Protocol>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub device: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baud: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interface: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dbc: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latitude_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roll_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pitch_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grade: Option<Grade>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gyro_turn_on_bias_deg_h: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel_turn_on_bias_m_s2: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kvh1750: Option<KvhSettings>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stim300: Option<Stim300Settings>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub text: Option<TextSettings>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub can_signals: Option<CanSignals>,
}

/// `[calibration]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawCalibration {
    pub gyro_bias_deg_h: [f64; 3],
    pub gyro_matrix: [[f64; 3]; 3],
    pub accel_bias_m_s2: [f64; 3],
    pub accel_matrix: [[f64; 3]; 3],
}

impl Default for RawCalibration {
    fn default() -> Self {
        RawCalibration {
            gyro_bias_deg_h: NO_BIAS,
            gyro_matrix: IDENTITY,
            accel_bias_m_s2: NO_BIAS,
            accel_matrix: IDENTITY,
        }
    }
}

/// `[averaging]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawAveraging {
    pub window_s: f64,
    pub block_s: f64,
    pub min_duration_s: f64,
    pub positions: PositionsMode,
    pub max_move_s: f64,
}

impl Default for RawAveraging {
    fn default() -> Self {
        RawAveraging {
            window_s: NUMBERS.averaging.window_s.default,
            block_s: NUMBERS.averaging.block_s.default,
            min_duration_s: NUMBERS.averaging.min_duration_s.default,
            positions: PositionsMode::default_of_the_estimator(),
            max_move_s: NUMBERS.averaging.max_move_s.default,
        }
    }
}

/// `[convergence]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawConvergence {
    pub target_sigma_deg: f64,
}

impl Default for RawConvergence {
    fn default() -> Self {
        RawConvergence {
            target_sigma_deg: NUMBERS.target_sigma_deg.default,
        }
    }
}

/// `[sensor]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawSensor {
    pub gyro_arw_deg_rt_h: f64,
    pub gyro_bias_instability_deg_h: f64,
    pub accel_vrw_m_s_rt_h: f64,
    pub accel_bias_instability_m_s2: f64,
    pub gyro_turn_on_bias_deg_h: f64,
    pub accel_turn_on_bias_m_s2: f64,
}

impl Default for RawSensor {
    fn default() -> Self {
        RawSensor {
            gyro_arw_deg_rt_h: NUMBERS.sensor.gyro_arw_deg_rt_h.default,
            gyro_bias_instability_deg_h: NUMBERS.sensor.gyro_bias_instability_deg_h.default,
            accel_vrw_m_s_rt_h: NUMBERS.sensor.accel_vrw_m_s_rt_h.default,
            accel_bias_instability_m_s2: NUMBERS.sensor.accel_bias_instability_m_s2.default,
            gyro_turn_on_bias_deg_h: NUMBERS.sensor.gyro_turn_on_bias_deg_h.default,
            accel_turn_on_bias_m_s2: NUMBERS.sensor.accel_turn_on_bias_m_s2.default,
        }
    }
}

/// `[checks]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawChecks {
    pub earth_rate_tolerance_deg_h: f64,
    pub gravity_tolerance_m_s2: f64,
    pub height_m: f64,
    pub settle_s: f64,
    pub motion_deg: f64,
    pub motion_m_s2: f64,
    pub stale_s: f64,
}

impl Default for RawChecks {
    fn default() -> Self {
        RawChecks {
            earth_rate_tolerance_deg_h: NUMBERS.checks.earth_rate_tolerance_deg_h.default,
            gravity_tolerance_m_s2: NUMBERS.checks.gravity_tolerance_m_s2.default,
            height_m: NUMBERS.checks.height_m.default,
            settle_s: NUMBERS.checks.settle_s.default,
            motion_deg: NUMBERS.checks.motion_deg.default,
            motion_m_s2: NUMBERS.checks.motion_m_s2.default,
            stale_s: NUMBERS.checks.stale_s.default,
        }
    }
}

/// `[publish]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawPublish {
    pub socket: PathBuf,
    pub socket_mode: String,
    pub interval_s: f64,
    pub max_clients: usize,
    pub control_group: String,
}

impl Default for RawPublish {
    fn default() -> Self {
        RawPublish {
            socket: DEFAULT_SOCKET.into(),
            socket_mode: DEFAULT_SOCKET_MODE.into(),
            interval_s: NUMBERS.publish_interval_s.default,
            max_clients: DEFAULT_MAX_CLIENTS,
            control_group: DEFAULT_CONTROL_GROUP.into(),
        }
    }
}

/// `[record]`: off while `dir` is empty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawRecord {
    pub dir: PathBuf,
    pub max_mib: f64,
}

impl Default for RawRecord {
    fn default() -> Self {
        RawRecord {
            dir: WORDS.record_dir.text().into(),
            max_mib: NUMBERS.max_mib.default,
        }
    }
}

/// `[state]`: off while `file` is empty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawState {
    pub file: PathBuf,
    pub resume_s: f64,
}

impl Default for RawState {
    fn default() -> Self {
        RawState {
            file: WORDS.state_file.text().into(),
            resume_s: NUMBERS.resume_s.default,
        }
    }
}

/// `[nmea]`: off while `device` is empty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawNmea {
    pub device: PathBuf,
    pub baud: u32,
    pub talker: String,
    pub interval_s: f64,
}

impl Default for RawNmea {
    fn default() -> Self {
        RawNmea {
            device: WORDS.nmea.device.text().into(),
            baud: DEFAULT_NMEA_BAUD,
            talker: DEFAULT_NMEA_TALKER.into(),
            interval_s: NUMBERS.nmea_interval_s.default,
        }
    }
}

/// `[metrics]`: off while `textfile` is empty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawMetrics {
    pub textfile: PathBuf,
    pub interval_s: f64,
}

impl Default for RawMetrics {
    fn default() -> Self {
        RawMetrics {
            textfile: WORDS.metrics_textfile.text().into(),
            interval_s: NUMBERS.metrics_interval_s.default,
        }
    }
}

/// `[gnss]`: off while `gpsd` is empty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawGnss {
    pub gpsd: String,
    pub allow_remote: bool,
}

impl Default for RawGnss {
    fn default() -> Self {
        RawGnss {
            gpsd: WORDS.gpsd.text(),
            allow_remote: WORDS.allow_remote.flag(),
        }
    }
}

/// `[log]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawLog {
    pub level: String,
    pub summary_s: f64,
}

impl Default for RawLog {
    fn default() -> Self {
        RawLog {
            level: DEFAULT_LOG_LEVEL.into(),
            summary_s: NUMBERS.summary_s.default,
        }
    }
}
