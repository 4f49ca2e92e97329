//! The file as written (INTERFACE.md §2): one struct per table, `deny_unknown_fields` everywhere,
//! so serde rejects unknown keys with their position.
//!
//! `[source]` keeps every key an `Option`: which keys were written is what the per-kind check
//! reads (`source.rs`), and the defaults of a source depend on its kind, so they are filled in
//! there. The other tables fill their defaults here, from named constants.

use crate::frame::dbc::CanSignals;
use crate::frame::kvh::KvhSettings;
use crate::frame::stim300::Stim300Settings;
use crate::frame::text::TextSettings;
use crate::physics::{Datasheet, STANDARD_GRAVITY};
use crate::sim::Grade;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Default `[publish] socket`.
pub const DEFAULT_SOCKET: &str = "/run/gyrolat/gyrolat.sock";
/// Default `[publish] socket_mode`.
pub const DEFAULT_SOCKET_MODE: &str = "0660";
/// Default `[publish] interval_s`.
pub const DEFAULT_INTERVAL_S: f64 = 1.0;
/// Default `[publish] max_clients`.
pub const DEFAULT_MAX_CLIENTS: usize = 64;
/// Default `[publish] control_group`: the group whose members may send `reset`, besides root
/// and the daemon's own user (the package creates it, empty).
pub(super) const DEFAULT_CONTROL_GROUP: &str = "gyrolat-admin";
/// Default `[log] level`.
pub const DEFAULT_LOG_LEVEL: &str = "info";
/// Default `[log] summary_s`: a one-line summary in the log this often.
pub const DEFAULT_SUMMARY_S: f64 = 60.0;
/// Default `[record] max_mib`: the recordings kept, at most, MiB (at 5 kHz of KVH, 180 kB/s,
/// about 25 minutes).
pub(super) const DEFAULT_RECORD_MAX_MIB: f64 = 256.0;
/// Default `[checks] stale_s`: no valid frame for this long is `no_data` with `stale`.
pub const DEFAULT_STALE_S: f64 = 1.0;

// The estimator's keys. `EstimatorConfig::default()` in the core holds the same figures in SI
// for an embedder; `tests.rs` checks that the two agree.
/// Default `[averaging] window_s`.
const DEFAULT_WINDOW_S: f64 = 300.0;
/// Default `[averaging] block_s`.
const DEFAULT_BLOCK_S: f64 = 1.0;
/// Default `[averaging] min_duration_s`.
const DEFAULT_MIN_DURATION_S: f64 = 30.0;
/// Default `[averaging] max_move_s`: a move longer than this starts afresh.
const DEFAULT_MAX_MOVE_S: f64 = 120.0;
/// Default `[convergence] target_sigma_deg`.
const DEFAULT_TARGET_SIGMA_DEG: f64 = 0.1;
/// Default `[sensor]` noise figures: a KVH 1750 class FOG.
const DEFAULT_DATASHEET: Datasheet = Datasheet::TACTICAL;
/// Default `[sensor] gyro_turn_on_bias_deg_h`: a tactical FOG's bias repeatability.
const DEFAULT_GYRO_TURN_ON_BIAS_DEG_H: f64 = 1.0;
/// Default `[sensor] accel_turn_on_bias_m_s2`: 1 mg.
const DEFAULT_ACCEL_TURN_ON_BIAS_M_S2: f64 = 0.001 * STANDARD_GRAVITY;
/// Default `[checks] earth_rate_tolerance_deg_h`.
const DEFAULT_EARTH_RATE_TOLERANCE_DEG_H: f64 = 1.0;
/// Default `[checks] gravity_tolerance_m_s2`.
const DEFAULT_GRAVITY_TOLERANCE_M_S2: f64 = 0.05;
/// Default `[checks] settle_s`.
const DEFAULT_SETTLE_S: f64 = 5.0;
/// Default `[checks] motion_deg`: an attitude change that is motion, not sway.
const DEFAULT_MOTION_DEG: f64 = 0.5;
/// Default `[checks] motion_m_s2`: a change of mean specific force that is motion.
const DEFAULT_MOTION_M_S2: f64 = 0.2;

/// `[source] kind`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// A serial port.
    Serial,
    /// SocketCAN.
    Can,
    /// A recorded capture.
    Replay,
    /// The built-in IMU model.
    Simulator,
}

impl SourceKind {
    /// The name the file uses.
    pub fn as_str(self) -> &'static str {
        match self {
            SourceKind::Serial => "serial",
            SourceKind::Can => "can",
            SourceKind::Replay => "replay",
            SourceKind::Simulator => "simulator",
        }
    }
}

/// `[source] protocol`, and `gyrolat simulate --protocol`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// KVH 1750 / 1775 frames.
    Kvh1750,
    /// Sensonor STIM300 datagrams.
    Stim300,
    /// Text lines.
    Text,
    /// A candump log (replays, and the simulator's captures), decoded with the DBC.
    Candump,
}

impl Protocol {
    /// The name the file uses.
    pub fn as_str(self) -> &'static str {
        match self {
            Protocol::Kvh1750 => "kvh1750",
            Protocol::Stim300 => "stim300",
            Protocol::Text => "text",
            Protocol::Candump => "candump",
        }
    }
}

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

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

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
            gyro_bias_deg_h: [0.0; 3],
            gyro_matrix: IDENTITY,
            accel_bias_m_s2: [0.0; 3],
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
            window_s: DEFAULT_WINDOW_S,
            block_s: DEFAULT_BLOCK_S,
            min_duration_s: DEFAULT_MIN_DURATION_S,
            positions: PositionsMode::Auto,
            max_move_s: DEFAULT_MAX_MOVE_S,
        }
    }
}

/// `[averaging] positions`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum PositionsMode {
    /// Keep still positions across the vehicle's moves and combine them: a turn cancels the
    /// horizontal gyro bias.
    Auto,
    /// Every move starts afresh (one position at a time).
    Single,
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
            target_sigma_deg: DEFAULT_TARGET_SIGMA_DEG,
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
            gyro_arw_deg_rt_h: DEFAULT_DATASHEET.gyro_arw_deg_rt_h,
            gyro_bias_instability_deg_h: DEFAULT_DATASHEET.gyro_bias_instability_deg_h,
            accel_vrw_m_s_rt_h: DEFAULT_DATASHEET.accel_vrw_m_s_rt_h,
            accel_bias_instability_m_s2: DEFAULT_DATASHEET.accel_bias_instability_m_s2,
            gyro_turn_on_bias_deg_h: DEFAULT_GYRO_TURN_ON_BIAS_DEG_H,
            accel_turn_on_bias_m_s2: DEFAULT_ACCEL_TURN_ON_BIAS_M_S2,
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
            earth_rate_tolerance_deg_h: DEFAULT_EARTH_RATE_TOLERANCE_DEG_H,
            gravity_tolerance_m_s2: DEFAULT_GRAVITY_TOLERANCE_M_S2,
            height_m: 0.0,
            settle_s: DEFAULT_SETTLE_S,
            motion_deg: DEFAULT_MOTION_DEG,
            motion_m_s2: DEFAULT_MOTION_M_S2,
            stale_s: DEFAULT_STALE_S,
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
            interval_s: DEFAULT_INTERVAL_S,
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
            dir: PathBuf::new(),
            max_mib: DEFAULT_RECORD_MAX_MIB,
        }
    }
}

/// Default `[state] resume_s`: a checkpoint this young goes on (a restart, an upgrade, a
/// watchdog's kill), an older one is only shown (`restored`).
pub(super) const DEFAULT_RESUME_S: f64 = 120.0;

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
            file: PathBuf::new(),
            resume_s: DEFAULT_RESUME_S,
        }
    }
}

/// Default `[nmea] baud`: a common rate of gyrocompasses' NMEA outputs.
pub(super) const DEFAULT_NMEA_BAUD: u32 = 38_400;
/// Default `[nmea] talker`: "heading, north-seeking gyro", as gyrocompasses send.
pub(super) const DEFAULT_NMEA_TALKER: &str = "HE";
/// Default `[nmea] interval_s`.
pub(super) const DEFAULT_NMEA_INTERVAL_S: f64 = 1.0;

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
            device: PathBuf::new(),
            baud: DEFAULT_NMEA_BAUD,
            talker: DEFAULT_NMEA_TALKER.into(),
            interval_s: DEFAULT_NMEA_INTERVAL_S,
        }
    }
}

/// `[gnss]`: off while `gpsd` is empty.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawGnss {
    pub gpsd: String,
    pub allow_remote: bool,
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
            summary_s: DEFAULT_SUMMARY_S,
        }
    }
}
