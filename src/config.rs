//! The daemon's config (interface §2): TOML parsed into a raw struct (`deny_unknown_fields`
//! everywhere, defaults from named constants), then converted into a validated [`Config`] whose
//! errors name the file, the dotted key and, where known, the line and column.
//!
//! Relative paths in the file (`dbc`, `file`) are taken relative to the config file's folder.

use crate::calibration::Calibration;
use crate::estimator::{self, EstimatorConfig};
use crate::frame::SerialProtocol;
use crate::frame::dbc::{CanSignals, DbcDecoder};
use crate::frame::kvh::KvhSettings;
use crate::frame::stim300::Stim300Settings;
use crate::frame::text::TextSettings;
use crate::physics;
use crate::sim::Grade;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Where `gyrolatd` looks without `--config`.
pub const DEFAULT_CONFIG_PATH: &str = "/etc/gyrolat/gyrolatd.toml";
/// Default `[source] protocol`.
pub const DEFAULT_PROTOCOL: Protocol = Protocol::Kvh1750;
/// Default `[source] baud`: the KVH 1750's and STIM300's default.
pub const DEFAULT_BAUD: u32 = 921_600;
/// Default `[source] speed`.
pub const DEFAULT_SPEED: f64 = 1.0;
/// Default `[source] latitude_deg` (Kyiv, the paper's site).
pub const DEFAULT_SIM_LATITUDE_DEG: f64 = 50.45;
/// Default `[source] grade`.
pub const DEFAULT_SIM_GRADE: Grade = Grade::Navigation;
/// Default `[source] rate_hz`.
pub const DEFAULT_SIM_RATE_HZ: f64 = 1000.0;
/// Default `[source] seed`.
pub const DEFAULT_SIM_SEED: u64 = 1;
/// Highest sample rate the simulator accepts, Hz.
pub const MAX_SIM_RATE_HZ: f64 = 100_000.0;
/// Default `[publish] socket`.
pub const DEFAULT_SOCKET: &str = "/run/gyrolat/gyrolat.sock";
/// Default `[publish] socket_mode`.
pub const DEFAULT_SOCKET_MODE: &str = "0660";
/// Default `[publish] interval_s`.
pub const DEFAULT_INTERVAL_S: f64 = 1.0;
/// Default `[publish] max_clients`.
pub const DEFAULT_MAX_CLIENTS: usize = 64;
/// Default `[log] level`.
pub const DEFAULT_LOG_LEVEL: &str = "info";
/// Default `[log] summary_s`: a one-line summary in the log this often.
pub const DEFAULT_SUMMARY_S: f64 = 60.0;
/// Default `[checks] stale_s`: no valid frame for this long is `no_data` with `stale`.
pub const DEFAULT_STALE_S: f64 = 1.0;

/// `[source] kind`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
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

/// `[source] protocol`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// KVH 1750 / 1775.
    Kvh1750,
    /// Sensonor STIM300.
    Stim300,
    /// Text lines.
    Text,
    /// A candump log (replay only), decoded with the DBC.
    Candump,
}

/// The file as written, with every default filled in.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawConfig {
    /// `[source]`.
    pub source: RawSource,
    /// `[calibration]`.
    pub calibration: RawCalibration,
    /// `[averaging]`.
    pub averaging: RawAveraging,
    /// `[convergence]`.
    pub convergence: RawConvergence,
    /// `[sensor]`.
    pub sensor: RawSensor,
    /// `[checks]`.
    pub checks: RawChecks,
    /// `[publish]`.
    pub publish: RawPublish,
    /// `[log]`.
    pub log: RawLog,
}

/// `[source]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct RawSource {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kind: Option<SourceKind>,
    pub protocol: Protocol,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub device: Option<PathBuf>,
    pub baud: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interface: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dbc: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    pub speed: f64,
    pub latitude_deg: f64,
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub heading_deg: f64,
    pub grade: Grade,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    pub seed: u64,
    pub kvh1750: KvhSettings,
    pub stim300: Stim300Settings,
    pub text: TextSettings,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub can_signals: Option<CanSignals>,
}

impl Default for RawSource {
    fn default() -> Self {
        RawSource {
            kind: None,
            protocol: DEFAULT_PROTOCOL,
            device: None,
            baud: DEFAULT_BAUD,
            interface: None,
            dbc: None,
            file: None,
            speed: DEFAULT_SPEED,
            latitude_deg: DEFAULT_SIM_LATITUDE_DEG,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            heading_deg: 0.0,
            grade: DEFAULT_SIM_GRADE,
            rate_hz: None,
            seed: DEFAULT_SIM_SEED,
            kvh1750: KvhSettings::default(),
            stim300: Stim300Settings::default(),
            text: TextSettings::default(),
            can_signals: None,
        }
    }
}

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `[calibration]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct RawCalibration {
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
#[allow(missing_docs)]
pub struct RawAveraging {
    pub window_s: f64,
    pub block_s: f64,
    pub min_duration_s: f64,
}

impl Default for RawAveraging {
    fn default() -> Self {
        RawAveraging {
            window_s: estimator::DEFAULT_WINDOW_S,
            block_s: estimator::DEFAULT_BLOCK_S,
            min_duration_s: estimator::DEFAULT_MIN_DURATION_S,
        }
    }
}

/// `[convergence]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct RawConvergence {
    pub target_sigma_deg: f64,
}

impl Default for RawConvergence {
    fn default() -> Self {
        RawConvergence {
            target_sigma_deg: estimator::DEFAULT_TARGET_SIGMA_DEG,
        }
    }
}

/// `[sensor]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct RawSensor {
    pub gyro_arw_deg_rt_h: f64,
    pub gyro_bias_instability_deg_h: f64,
    pub accel_vrw_m_s_rt_h: f64,
    pub accel_bias_instability_m_s2: f64,
}

impl Default for RawSensor {
    fn default() -> Self {
        RawSensor {
            gyro_arw_deg_rt_h: estimator::DEFAULT_GYRO_ARW_DEG_RT_H,
            gyro_bias_instability_deg_h: estimator::DEFAULT_GYRO_BIAS_INSTABILITY_DEG_H,
            accel_vrw_m_s_rt_h: estimator::DEFAULT_ACCEL_VRW_M_S_RT_H,
            accel_bias_instability_m_s2: estimator::DEFAULT_ACCEL_BIAS_INSTABILITY_M_S2,
        }
    }
}

/// `[checks]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct RawChecks {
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
            earth_rate_tolerance_deg_h: estimator::DEFAULT_EARTH_RATE_TOLERANCE_DEG_H,
            gravity_tolerance_m_s2: estimator::DEFAULT_GRAVITY_TOLERANCE_M_S2,
            height_m: 0.0,
            settle_s: estimator::DEFAULT_SETTLE_S,
            motion_deg: estimator::DEFAULT_MOTION_DEG,
            motion_m_s2: estimator::DEFAULT_MOTION_M_S2,
            stale_s: DEFAULT_STALE_S,
        }
    }
}

/// `[publish]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct RawPublish {
    pub socket: PathBuf,
    pub socket_mode: String,
    pub interval_s: f64,
    pub max_clients: usize,
}

impl Default for RawPublish {
    fn default() -> Self {
        RawPublish {
            socket: DEFAULT_SOCKET.into(),
            socket_mode: DEFAULT_SOCKET_MODE.into(),
            interval_s: DEFAULT_INTERVAL_S,
            max_clients: DEFAULT_MAX_CLIENTS,
        }
    }
}

/// `[log]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct RawLog {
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

/// A DBC file, loaded and checked against the signal mapping.
#[derive(Clone, Debug)]
pub struct CanSpec {
    /// Where it was read from.
    pub dbc_path: PathBuf,
    /// Its text.
    pub dbc_text: String,
    /// `[source.can_signals]`.
    pub signals: CanSignals,
    /// The IMU message rate to pair messages by when the DBC gives no cycle time (`rate_hz`).
    pub rate_hz: Option<f64>,
}

impl CanSpec {
    /// A fresh decoder (the DBC was checked when the config was loaded).
    pub fn decoder(&self) -> DbcDecoder {
        DbcDecoder::new(&self.dbc_text, &self.signals, self.rate_hz)
            .expect("the DBC and signals were validated when the config was loaded")
    }
}

/// What a replay file holds.
#[derive(Clone, Debug)]
pub enum ReplayInput {
    /// Raw bytes of a serial protocol.
    Serial(SerialProtocol),
    /// A candump log, decoded with a DBC.
    Candump(Box<CanSpec>),
}

/// The simulator's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SimulatorConfig {
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// Roll, pitch, heading, degrees.
    pub attitude_deg: [f64; 3],
    /// Sensor grade.
    pub grade: Grade,
    /// Samples per second.
    pub rate_hz: f64,
    /// Simulated seconds per wall-clock second; 0 = as fast as possible.
    pub speed: f64,
    /// RNG seed.
    pub seed: u64,
    /// Height, metres.
    pub height_m: f64,
}

/// A validated `[source]`.
#[derive(Clone, Debug)]
pub enum SourceConfig {
    /// A serial port.
    Serial {
        /// The device path.
        device: PathBuf,
        /// Baud rate.
        baud: u32,
        /// What the device speaks.
        protocol: SerialProtocol,
    },
    /// SocketCAN.
    Can {
        /// Interface name, e.g. `can0`.
        interface: String,
        /// The DBC and mapping.
        can: CanSpec,
    },
    /// A recorded capture.
    Replay {
        /// The file.
        file: PathBuf,
        /// 1.0 = recorded pace; 0 = as fast as possible.
        speed: f64,
        /// How to read it.
        input: ReplayInput,
    },
    /// The built-in IMU model.
    Simulator(SimulatorConfig),
}

/// A validated `[publish]`.
#[derive(Clone, Debug, PartialEq)]
pub struct PublishConfig {
    /// Socket path.
    pub socket: PathBuf,
    /// Socket file permissions.
    pub socket_mode: u32,
    /// Time between reports.
    pub interval: Duration,
    /// Most clients at once.
    pub max_clients: usize,
}

/// The validated config.
#[derive(Clone, Debug)]
pub struct Config {
    /// The file it came from.
    pub path: PathBuf,
    /// Where samples come from.
    pub source: SourceConfig,
    /// Applied after decoding.
    pub calibration: Calibration,
    /// The estimator's settings.
    pub estimator: EstimatorConfig,
    /// The socket.
    pub publish: PublishConfig,
    /// No valid frame for this long: `no_data`, `stale`.
    pub stale: Duration,
    /// The `tracing` filter (`[log] level`; `RUST_LOG` overrides it).
    pub log_level: String,
    /// Time between summary log lines; `None` for none.
    pub summary: Option<Duration>,
    /// How a capture in this config's protocol is read (`gyrolat replay --file`, or the
    /// replay source): its serial protocol, or candump with its DBC.
    pub capture: Option<ReplayInput>,
    /// The file as read, with the defaults filled in: the effective config.
    pub raw: RawConfig,
}

/// An invalid config: the file, the dotted key, the position where known, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", self.render())]
pub struct ConfigError {
    /// The config file.
    pub file: PathBuf,
    /// The dotted key, e.g. `averaging.block_s`.
    pub key: Option<String>,
    /// Line and column, 1-based.
    pub position: Option<(usize, usize)>,
    /// What is wrong.
    pub message: String,
}

impl ConfigError {
    fn render(&self) -> String {
        let mut s = self.file.display().to_string();
        if let Some((line, col)) = self.position {
            s += &format!(":{line}:{col}");
        }
        s += ": ";
        if let Some(key) = &self.key {
            s += key;
            s += ": ";
        }
        s + &self.message
    }
}

/// A validation failure before the file and position are attached.
struct Invalid {
    key: String,
    message: String,
}

fn invalid(key: impl Into<String>, message: impl Into<String>) -> Invalid {
    Invalid {
        key: key.into(),
        message: message.into(),
    }
}

impl Config {
    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            key: None,
            position: None,
            message: format!("cannot read the config: {e}"),
        })?;
        Config::parse(&text, path)
    }

    /// Validates config text; `path` names it in errors and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let error = |key: Option<String>, position, message: String| ConfigError {
            file: path.to_path_buf(),
            key,
            position,
            message,
        };
        let de = toml::Deserializer::parse(text).map_err(|e| {
            error(
                None,
                e.span().map(|s| line_col(text, s.start)),
                e.message().to_owned(),
            )
        })?;
        let raw: RawConfig = serde_path_to_error::deserialize(de).map_err(|e| {
            let mut key = e.path().to_string();
            let inner = e.inner();
            let message = inner.message().to_owned();
            // For an unknown key the path may stop at its table; name the key itself.
            if let Some(name) = message
                .strip_prefix("unknown field `")
                .and_then(|rest| rest.split('`').next())
                && key.rsplit('.').next() != Some(name)
            {
                key = if key == "." || key.is_empty() {
                    name.to_owned()
                } else {
                    format!("{key}.{name}")
                };
            }
            let position = inner
                .span()
                .map(|s| line_col(text, s.start))
                .or_else(|| locate(text, &key));
            error(Some(key).filter(|k| k != "."), position, message)
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        validate(raw, path, base).map_err(|i| {
            let position = locate(text, &i.key);
            error(Some(i.key), position, i.message)
        })
    }

    /// The effective config as TOML: the file with every default filled in.
    pub fn effective_toml(&self) -> String {
        toml::to_string(&self.raw).unwrap_or_else(|e| format!("# cannot print the config: {e}\n"))
    }
}

fn validate(raw: RawConfig, path: &Path, base: &Path) -> Result<Config, Invalid> {
    let s = &raw.source;
    let kind = s.kind.ok_or_else(|| {
        invalid(
            "source.kind",
            "missing: one of \"serial\", \"can\", \"replay\", \"simulator\"",
        )
    })?;
    let resolve = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        }
    };
    let serial_protocol = |what: &str| -> Result<SerialProtocol, Invalid> {
        Ok(match s.protocol {
            Protocol::Kvh1750 => {
                s.kvh1750
                    .validate()
                    .map_err(|e| invalid(format!("source.kvh1750.{}", e.key), e.message))?;
                SerialProtocol::Kvh1750(s.kvh1750.clone())
            }
            Protocol::Stim300 => {
                s.stim300
                    .validate()
                    .map_err(|e| invalid(format!("source.stim300.{}", e.key), e.message))?;
                SerialProtocol::Stim300(s.stim300.clone())
            }
            Protocol::Text => SerialProtocol::Text(s.text.clone()),
            Protocol::Candump => {
                return Err(invalid(
                    "source.protocol",
                    format!(
                        "\"candump\" is for replays; {what} speaks \"kvh1750\", \"stim300\" or \"text\""
                    ),
                ));
            }
        })
    };
    let can_spec = || -> Result<CanSpec, Invalid> {
        let dbc = s.dbc.as_ref().ok_or_else(|| {
            invalid(
                "source.dbc",
                "missing: the DBC file describing the IMU's CAN messages",
            )
        })?;
        let dbc_path = resolve(dbc);
        let dbc_text = std::fs::read_to_string(&dbc_path).map_err(|e| {
            invalid(
                "source.dbc",
                format!("cannot read {}: {e}", dbc_path.display()),
            )
        })?;
        let signals = s.can_signals.clone().ok_or_else(|| {
            invalid(
                "source.can_signals",
                "missing: map gyro_x … accel_z to \"MESSAGE.SIGNAL\" names of the DBC",
            )
        })?;
        if let Some(r) = s.rate_hz {
            positive("source.rate_hz", r)?;
        }
        DbcDecoder::new(&dbc_text, &signals, s.rate_hz).map_err(|e| {
            use crate::frame::dbc::DbcError as E;
            match &e {
                E::Name { key, .. }
                | E::NoMessage { key, .. }
                | E::NoSignal { key, .. }
                | E::Unit { key, .. }
                | E::Split { key, .. }
                | E::Layout { key, .. } => {
                    invalid(format!("source.can_signals.{key}"), e.to_string())
                }
                E::Counter { .. } => invalid("source.can_signals.counter", e.to_string()),
                E::Period { .. } => invalid("source.rate_hz", e.to_string()),
                _ => invalid("source.dbc", format!("{}: {e}", dbc_path.display())),
            }
        })?;
        Ok(CanSpec {
            dbc_path,
            dbc_text,
            signals,
            rate_hz: s.rate_hz,
        })
    };
    let source = match kind {
        SourceKind::Serial => {
            let device = s.device.clone().ok_or_else(|| {
                invalid(
                    "source.device",
                    "missing: the serial device, e.g. \"/dev/ttyUSB0\"",
                )
            })?;
            if s.baud == 0 {
                return Err(invalid(
                    "source.baud",
                    "must be a positive baud rate, e.g. 921600",
                ));
            }
            SourceConfig::Serial {
                device,
                baud: s.baud,
                protocol: serial_protocol("a serial port")?,
            }
        }
        SourceKind::Can => {
            let interface = s.interface.clone().ok_or_else(|| {
                invalid(
                    "source.interface",
                    "missing: the CAN interface, e.g. \"can0\"",
                )
            })?;
            if interface.is_empty() || interface.len() > 15 || interface.contains(['/', ' ']) {
                return Err(invalid(
                    "source.interface",
                    format!("{interface:?} is not an interface name"),
                ));
            }
            SourceConfig::Can {
                interface,
                can: can_spec()?,
            }
        }
        SourceKind::Replay => {
            let file = resolve(
                s.file
                    .as_ref()
                    .ok_or_else(|| invalid("source.file", "missing: the capture to replay"))?,
            );
            if let Err(e) = std::fs::File::open(&file) {
                return Err(invalid(
                    "source.file",
                    format!("cannot open {}: {e}", file.display()),
                ));
            }
            non_negative("source.speed", s.speed)?;
            let input = match s.protocol {
                Protocol::Candump => ReplayInput::Candump(Box::new(can_spec()?)),
                _ => ReplayInput::Serial(serial_protocol("a replay")?),
            };
            SourceConfig::Replay {
                file,
                speed: s.speed,
                input,
            }
        }
        SourceKind::Simulator => {
            if !(-90.0..=90.0).contains(&s.latitude_deg) {
                return Err(invalid(
                    "source.latitude_deg",
                    format!("must be within -90…90, not {}", s.latitude_deg),
                ));
            }
            finite("source.roll_deg", s.roll_deg)?;
            finite("source.pitch_deg", s.pitch_deg)?;
            finite("source.heading_deg", s.heading_deg)?;
            let rate_hz = s.rate_hz.unwrap_or(DEFAULT_SIM_RATE_HZ);
            positive("source.rate_hz", rate_hz)?;
            if rate_hz > MAX_SIM_RATE_HZ {
                return Err(invalid(
                    "source.rate_hz",
                    format!("at most {MAX_SIM_RATE_HZ} Hz"),
                ));
            }
            non_negative("source.speed", s.speed)?;
            SourceConfig::Simulator(SimulatorConfig {
                latitude_deg: s.latitude_deg,
                attitude_deg: [s.roll_deg, s.pitch_deg, s.heading_deg],
                grade: s.grade,
                rate_hz,
                speed: s.speed,
                seed: s.seed,
                height_m: raw.checks.height_m,
            })
        }
    };

    let capture = match &source {
        SourceConfig::Serial { protocol, .. } => Some(ReplayInput::Serial(protocol.clone())),
        SourceConfig::Can { can, .. } => Some(ReplayInput::Candump(Box::new(can.clone()))),
        SourceConfig::Replay { input, .. } => Some(input.clone()),
        SourceConfig::Simulator(_) => match s.protocol {
            Protocol::Candump => can_spec().ok().map(|c| ReplayInput::Candump(Box::new(c))),
            _ => serial_protocol("a capture").ok().map(ReplayInput::Serial),
        },
    };

    let c = &raw.calibration;
    for (key, v) in [
        ("calibration.gyro_bias_deg_h", c.gyro_bias_deg_h),
        ("calibration.accel_bias_m_s2", c.accel_bias_m_s2),
    ] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(invalid(key, "must be three finite numbers"));
        }
    }
    for (key, m) in [
        ("calibration.gyro_matrix", c.gyro_matrix),
        ("calibration.accel_matrix", c.accel_matrix),
    ] {
        let mat = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
        if !mat.iter().all(|x| x.is_finite()) || mat.determinant().abs() < 1e-6 {
            return Err(invalid(
                key,
                "must be an invertible 3×3 matrix of finite numbers (rows)",
            ));
        }
    }
    let calibration = Calibration::from_config(
        c.gyro_bias_deg_h,
        c.gyro_matrix,
        c.accel_bias_m_s2,
        c.accel_matrix,
    );

    let a = &raw.averaging;
    positive("averaging.block_s", a.block_s)?;
    non_negative("averaging.window_s", a.window_s)?;
    non_negative("averaging.min_duration_s", a.min_duration_s)?;
    let min_window = estimator::MIN_BLOCKS as f64 * a.block_s;
    if a.window_s > 0.0 && a.window_s < min_window {
        return Err(invalid(
            "averaging.window_s",
            format!(
                "must be 0 (since the last reset) or at least {} × block_s = {min_window} s",
                estimator::MIN_BLOCKS
            ),
        ));
    }
    if a.window_s > 0.0 && a.min_duration_s > a.window_s {
        return Err(invalid(
            "averaging.min_duration_s",
            format!(
                "{} s is longer than the window ({} s): it could never be met",
                a.min_duration_s, a.window_s
            ),
        ));
    }
    positive(
        "convergence.target_sigma_deg",
        raw.convergence.target_sigma_deg,
    )?;
    let se = &raw.sensor;
    non_negative("sensor.gyro_arw_deg_rt_h", se.gyro_arw_deg_rt_h)?;
    non_negative(
        "sensor.gyro_bias_instability_deg_h",
        se.gyro_bias_instability_deg_h,
    )?;
    non_negative("sensor.accel_vrw_m_s_rt_h", se.accel_vrw_m_s_rt_h)?;
    non_negative(
        "sensor.accel_bias_instability_m_s2",
        se.accel_bias_instability_m_s2,
    )?;
    let ch = &raw.checks;
    positive(
        "checks.earth_rate_tolerance_deg_h",
        ch.earth_rate_tolerance_deg_h,
    )?;
    positive("checks.gravity_tolerance_m_s2", ch.gravity_tolerance_m_s2)?;
    finite("checks.height_m", ch.height_m)?;
    non_negative("checks.settle_s", ch.settle_s)?;
    positive("checks.motion_deg", ch.motion_deg)?;
    positive("checks.motion_m_s2", ch.motion_m_s2)?;
    positive("checks.stale_s", ch.stale_s)?;
    let estimator = EstimatorConfig {
        window_s: a.window_s,
        block_s: a.block_s,
        min_duration_s: a.min_duration_s,
        target_sigma: raw.convergence.target_sigma_deg.to_radians(),
        gyro_arw: physics::arw_deg_rt_h_to_rad_rt_s(se.gyro_arw_deg_rt_h),
        gyro_bias_instability: physics::deg_h_to_rad_s(se.gyro_bias_instability_deg_h),
        accel_vrw: physics::vrw_m_s_rt_h_to_m_s_rt_s(se.accel_vrw_m_s_rt_h),
        accel_bias_instability: se.accel_bias_instability_m_s2,
        earth_rate_tolerance: physics::deg_h_to_rad_s(ch.earth_rate_tolerance_deg_h),
        gravity_tolerance: ch.gravity_tolerance_m_s2,
        height_m: ch.height_m,
        settle_s: ch.settle_s,
        motion_angle: ch.motion_deg.to_radians(),
        motion_accel: ch.motion_m_s2,
    };

    let p = &raw.publish;
    if p.socket.as_os_str().is_empty() {
        return Err(invalid("publish.socket", "must be a path"));
    }
    // sockaddr_un holds 108 bytes with the terminating NUL.
    if p.socket.as_os_str().len() > 107 {
        return Err(invalid(
            "publish.socket",
            "longer than the 107 bytes a Unix socket path may have",
        ));
    }
    let socket_mode = u32::from_str_radix(&p.socket_mode, 8)
        .ok()
        .filter(|m| *m <= 0o777 && !p.socket_mode.is_empty())
        .ok_or_else(|| {
            invalid(
                "publish.socket_mode",
                format!("{:?} is not an octal mode like \"0660\"", p.socket_mode),
            )
        })?;
    if socket_mode & 0o600 != 0o600 {
        return Err(invalid(
            "publish.socket_mode",
            "the owner needs read and write (0600) to serve it",
        ));
    }
    positive("publish.interval_s", p.interval_s)?;
    if p.max_clients == 0 {
        return Err(invalid("publish.max_clients", "must be at least 1"));
    }
    if !is_log_filter(&raw.log.level) {
        return Err(invalid(
            "log.level",
            format!(
                "{:?} is not a level (error, warn, info, debug, trace) or filter",
                raw.log.level
            ),
        ));
    }
    non_negative("log.summary_s", raw.log.summary_s)?;
    Ok(Config {
        path: path.to_path_buf(),
        source,
        calibration,
        estimator,
        publish: PublishConfig {
            socket: p.socket.clone(),
            socket_mode,
            interval: Duration::from_secs_f64(p.interval_s),
            max_clients: p.max_clients,
        },
        stale: Duration::from_secs_f64(ch.stale_s),
        log_level: raw.log.level.clone(),
        summary: (raw.log.summary_s > 0.0).then(|| Duration::from_secs_f64(raw.log.summary_s)),
        capture,
        raw,
    })
}

/// A level (`info`) or a list of `target=level` directives (`info,gyrolat=debug`). Stricter
/// than `EnvFilter`, which takes any word as a target name and so accepts typos.
fn is_log_filter(s: &str) -> bool {
    const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];
    let level = |l: &str| LEVELS.contains(&l.to_ascii_lowercase().as_str());
    !s.is_empty()
        && s.split(',').all(|d| match d.trim().split_once('=') {
            None => level(d.trim()),
            Some((target, l)) => {
                !target.is_empty()
                    && target
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
                    && level(l)
            }
        })
        && tracing_subscriber::EnvFilter::try_new(s).is_ok()
}

fn finite(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, format!("must be a finite number, not {v}")))
    }
}

fn positive(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("must be greater than 0, not {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("must be 0 or more, not {v}")))
    }
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// Where a dotted key is written in the file: the key itself, or the nearest table above it
/// that is written (for a missing key).
fn locate(text: &str, dotted: &str) -> Option<(usize, usize)> {
    let root = toml::de::DeTable::parse(text).ok()?;
    let mut table = root.get_ref();
    let mut found = None;
    for part in dotted.split('.') {
        let Some((k, v)) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part) else {
            break;
        };
        found = Some(k.span().start);
        match v.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    found.map(|o| line_col(text, o))
}
