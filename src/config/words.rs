//! The keys of the config that are not the daemon's own numbers (those are `keys.rs`'s): text,
//! paths, integers, switches, `[calibration]`'s vectors and matrices, and every key of the
//! protocol sections. Each once: its dotted key, its type as INTERFACE.md §2 writes it, its
//! default, what it may be, and what it means. Together with the number table it is every key
//! of the file; `tests.rs` holds both to INTERFACE.md §2 and to the raw tables, both ways.
//!
//! Each default is written once, here: a constant for each of the daemon's own (which
//! `raw.rs`' defaults, `source.rs` and the tool's arguments read), or in the table the off value
//! (`""`, `false`) of a key that turns something on, which `raw.rs` takes from it. The protocol
//! sections' are the core's (`Default` of `KvhSettings` and the others, whose serde form is the
//! file's), which the table reads. The enums of the choices (`kind`, `protocol`, `positions`)
//! are here too, so that the file's tables (`raw.rs`) and the per-kind check (`source.rs`)
//! stand on this one.

use super::check::grouped;
use crate::estimator::EstimatorConfig;
use crate::frame::dbc::CanSignals;
use crate::frame::kvh::KvhSettings;
use crate::frame::stim300::Stim300Settings;
use crate::frame::text::TextSettings;
use crate::sim::Grade;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::sync::LazyLock;

/// Default `[publish] socket`.
pub const DEFAULT_SOCKET: &str = "/run/gyrolat/gyrolat.sock";
/// Default `[publish] socket_mode`.
pub const DEFAULT_SOCKET_MODE: &str = "0660";
/// Default `[publish] max_clients`.
pub const DEFAULT_MAX_CLIENTS: usize = 64;
/// The most clients `[publish] max_clients` may allow.
pub(super) const MAX_CLIENTS: usize = 65_536;
/// The longest `[publish] socket`, bytes: `sockaddr_un` holds 108 with the terminating NUL.
pub(super) const MAX_SOCKET_PATH: usize = 107;
/// Default `[publish] control_group`: the group whose members may send `reset`, besides root
/// and the daemon's own user (the package creates it, empty).
pub(super) const DEFAULT_CONTROL_GROUP: &str = "gyrolat-admin";
/// Default `[log] level`.
pub const DEFAULT_LOG_LEVEL: &str = "info";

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

/// Default `[source] protocol`.
pub const DEFAULT_PROTOCOL: Protocol = Protocol::Kvh1750;
/// Default `[source] baud`: the KVH 1750's and STIM300's default.
pub const DEFAULT_BAUD: u32 = 921_600;
/// Default `[source] grade`.
pub const DEFAULT_SIM_GRADE: Grade = Grade::Navigation;
/// Default `[source] seed`.
pub const DEFAULT_SIM_SEED: u64 = 1;
/// Default `[nmea] baud`: a common rate of gyrocompasses' NMEA outputs.
pub(super) const DEFAULT_NMEA_BAUD: u32 = 38_400;
/// Default `[nmea] talker`: "heading, north-seeking gyro", as gyrocompasses send.
pub(super) const DEFAULT_NMEA_TALKER: &str = "HE";

/// `[calibration]`'s default matrices: no correction.
pub(super) const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
/// `[calibration]`'s default biases.
pub(super) const NO_BIAS: [f64; 3] = [0.0; 3];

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

impl PositionsMode {
    /// The estimator's default (`EstimatorConfig::multi_position`), as the file says it.
    pub(super) fn default_of_the_estimator() -> PositionsMode {
        if EstimatorConfig::default().multi_position {
            PositionsMode::Auto
        } else {
            PositionsMode::Single
        }
    }
}

/// The type of a key's value, as INTERFACE.md §2's type column names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Type {
    /// A TOML string of words (a name, a choice, a filter).
    Text,
    /// A TOML string that is a file or folder.
    Path,
    /// A TOML integer.
    Integer,
    /// A TOML float (the protocol sections' rates, which the core checks).
    Float,
    /// `true` or `false`.
    Boolean,
    /// Three floats.
    Vector,
    /// Three rows of three floats.
    Matrix,
}

impl Type {
    /// INTERFACE.md's word for it.
    pub(crate) fn doc(self) -> &'static str {
        match self {
            Type::Text => "string",
            Type::Path => "path",
            Type::Integer => "integer",
            Type::Float => "float",
            Type::Boolean => "boolean",
            Type::Vector => "3 floats",
            Type::Matrix => "3 × 3 floats, rows",
        }
    }
}

/// One key of the file that is not one of the daemon's numbers.
#[derive(Clone, Debug)]
pub(crate) struct Word {
    /// The dotted key, `publish.socket`.
    pub key: &'static str,
    /// Its type.
    pub ty: Type,
    /// Its value when the file does not write it, as the effective config prints it (TOML);
    /// `None`: none, the key is required by the kinds that read it, or optional and unset.
    pub default: Option<toml::Value>,
    /// What it may be, in a few words (what `--check-config` shows beside it); written from
    /// the bound's constant where the check has one.
    pub values: Cow<'static, str>,
    /// What it means, in a few words.
    pub help: &'static str,
}

impl Word {
    /// The default of a text or path key; "" where it has none.
    pub(crate) fn text(&self) -> String {
        match &self.default {
            Some(toml::Value::String(s)) => s.clone(),
            _ => String::new(),
        }
    }

    /// The default of a switch.
    pub(crate) fn flag(&self) -> bool {
        matches!(self.default, Some(toml::Value::Boolean(true)))
    }
}

/// A word of the table.
fn w(
    key: &'static str,
    ty: Type,
    default: Option<toml::Value>,
    values: impl Into<Cow<'static, str>>,
    help: &'static str,
) -> Word {
    Word {
        key,
        ty,
        default,
        values: values.into(),
        help,
    }
}

/// `v` as the file writes it.
fn value(v: impl serde::Serialize) -> Option<toml::Value> {
    toml::Value::try_from(v).ok()
}

/// A protocol section's word, its default the field of the core's `settings` (as the file
/// writes them) that the key's last part names; `None` where it is not written (an optional
/// signal left unset).
fn setting(
    settings: &Option<toml::Value>,
    key: &'static str,
    ty: Type,
    values: impl Into<Cow<'static, str>>,
    help: &'static str,
) -> Word {
    let name = key.rsplit('.').next().unwrap_or(key);
    let default = settings.as_ref().and_then(|t| t.get(name)).cloned();
    w(key, ty, default, values, help)
}

/// `[source]`'s words.
#[derive(Debug)]
pub(crate) struct Source {
    pub kind: Word,
    pub protocol: Word,
    pub device: Word,
    pub baud: Word,
    pub interface: Word,
    pub dbc: Word,
    pub file: Word,
    pub grade: Word,
    pub seed: Word,
}

/// `[publish]`'s words.
#[derive(Debug)]
pub(crate) struct Publish {
    pub socket: Word,
    pub socket_mode: Word,
    pub max_clients: Word,
    pub control_group: Word,
}

/// `[nmea]`'s words.
#[derive(Debug)]
pub(crate) struct Nmea {
    pub device: Word,
    pub baud: Word,
    pub talker: Word,
}

/// The table: a field a key, and the protocol sections', which the core's settings check, as
/// one list.
#[derive(Debug)]
pub(crate) struct Words {
    pub source: Source,
    /// `[source.kvh1750]`, `[source.stim300]`, `[source.text]`, `[source.can_signals]`.
    pub protocols: Vec<Word>,
    pub calibration: Calibration,
    pub positions: Word,
    pub publish: Publish,
    pub log_level: Word,
    pub record_dir: Word,
    pub state_file: Word,
    pub nmea: Nmea,
    pub gpsd: Word,
    pub allow_remote: Word,
    pub metrics_textfile: Word,
}

/// The table, built once (the protocol sections' defaults are computed from the core's).
pub(crate) static WORDS: LazyLock<Words> = LazyLock::new(Words::new);

impl Source {
    fn new() -> Source {
        use Type::*;
        Source {
            kind: w(
                "source.kind",
                Text,
                None,
                "\"serial\", \"can\", \"replay\" or \"simulator\"",
                "where the samples come from",
            ),
            protocol: w(
                "source.protocol",
                Text,
                value(DEFAULT_PROTOCOL),
                "\"kvh1750\", \"stim300\", \"text\"; a replay or simulator also \"candump\"",
                "the device's format",
            ),
            device: w(
                "source.device",
                Path,
                None,
                "a serial device",
                "the IMU's port",
            ),
            baud: w(
                "source.baud",
                Integer,
                value(DEFAULT_BAUD),
                "1 … 4 294 967 295",
                "the port's baud rate",
            ),
            interface: w(
                "source.interface",
                Text,
                None,
                "1 to 15 characters, no / or space",
                "the SocketCAN interface",
            ),
            dbc: w(
                "source.dbc",
                Path,
                None,
                "a DBC file",
                "the IMU's CAN messages",
            ),
            file: w(
                "source.file",
                Path,
                None,
                "a file that opens",
                "the capture to replay",
            ),
            grade: w(
                "source.grade",
                Text,
                value(DEFAULT_SIM_GRADE),
                "\"ideal\", \"navigation\", \"tactical\" or \"mems\"",
                "the simulated sensor's noise",
            ),
            seed: w(
                "source.seed",
                Integer,
                value(DEFAULT_SIM_SEED),
                "≥ 0",
                "the simulator's random seed",
            ),
        }
    }
}

/// `[source.can_signals] counter`, which a DBC refusal names.
pub(crate) const COUNTER: &str = "source.can_signals.counter";

/// The protocol sections' keys, their defaults the core's: `[source.kvh1750]`,
/// `[source.stim300]`, `[source.text]` and `[source.can_signals]`, in that order.
fn protocols() -> Vec<Word> {
    let mut all = kvh1750();
    all.extend(stim300());
    all.extend(text());
    all.extend(can_signals());
    all
}

/// A protocol section's rate, which the core checks.
const RATE: &str = "> 0 and ≤ 100 000";

/// `[source.kvh1750]`.
fn kvh1750() -> Vec<Word> {
    use Type::*;
    let k = value(KvhSettings::default());
    vec![
        setting(
            &k,
            "source.kvh1750.rotation",
            Text,
            "\"delta_rad\", \"delta_deg\", \"rate_rad_s\" or \"rate_deg_s\"",
            "what the rotation fields hold",
        ),
        setting(
            &k,
            "source.kvh1750.acceleration",
            Text,
            "\"g\" or \"delta_m_s\"",
            "what the acceleration fields hold",
        ),
        setting(
            &k,
            "source.kvh1750.rate_hz",
            Float,
            RATE,
            "the output rate, Hz",
        ),
    ]
}

/// `[source.stim300]`.
fn stim300() -> Vec<Word> {
    use Type::*;
    let s = value(Stim300Settings::default());
    vec![
        setting(
            &s,
            "source.stim300.gyro_output",
            Text,
            "\"rate\" or \"increment\"",
            "what the gyro fields hold",
        ),
        setting(
            &s,
            "source.stim300.accel_output",
            Text,
            "\"acceleration\" or \"increment\"",
            "what the accelerometer fields hold",
        ),
        setting(
            &s,
            "source.stim300.accel_range_g",
            Integer,
            "5, 10, 30 or 80",
            "the accelerometers' range, g",
        ),
        setting(
            &s,
            "source.stim300.rate_hz",
            Float,
            RATE,
            "the output rate, Hz",
        ),
    ]
}

/// `[source.text]`.
fn text() -> Vec<Word> {
    use Type::*;
    let t = value(TextSettings::default());
    vec![
        setting(
            &t,
            "source.text.gyro_unit",
            Text,
            "\"rad/s\", \"deg/s\" or \"deg/h\"",
            "the gyro columns' unit",
        ),
        setting(
            &t,
            "source.text.accel_unit",
            Text,
            "\"m/s2\" or \"g\"",
            "the accelerometer columns' unit",
        ),
    ]
}

/// `[source.can_signals]`.
fn can_signals() -> Vec<Word> {
    use Type::*;
    let c = value(CanSignals::default());
    vec![
        setting(
            &c,
            "source.can_signals.gyro_x",
            Text,
            "MESSAGE.SIGNAL",
            "the gyro signals, in one message",
        ),
        setting(
            &c,
            "source.can_signals.gyro_y",
            Text,
            "MESSAGE.SIGNAL",
            "the gyro signals, in one message",
        ),
        setting(
            &c,
            "source.can_signals.gyro_z",
            Text,
            "MESSAGE.SIGNAL",
            "the gyro signals, in one message",
        ),
        setting(
            &c,
            "source.can_signals.accel_x",
            Text,
            "MESSAGE.SIGNAL",
            "the accelerometer signals, in one message",
        ),
        setting(
            &c,
            "source.can_signals.accel_y",
            Text,
            "MESSAGE.SIGNAL",
            "the accelerometer signals, in one message",
        ),
        setting(
            &c,
            "source.can_signals.accel_z",
            Text,
            "MESSAGE.SIGNAL",
            "the accelerometer signals, in one message",
        ),
        setting(
            &c,
            COUNTER,
            Text,
            "a signal in both messages; unset = none",
            "the sample counter",
        ),
        setting(
            &c,
            "source.can_signals.status",
            Text,
            "a signal; unset = none",
            "the device's status word",
        ),
        setting(
            &c,
            "source.can_signals.status_fault_mask",
            Integer,
            "≥ 0",
            "status bits that say a fault when set",
        ),
        setting(
            &c,
            "source.can_signals.status_valid_mask",
            Integer,
            "≥ 0",
            "status bits that must be set for a valid sample",
        ),
    ]
}

/// `[calibration]`'s words.
#[derive(Debug)]
pub(crate) struct Calibration {
    pub gyro_bias_deg_h: Word,
    pub gyro_matrix: Word,
    pub accel_bias_m_s2: Word,
    pub accel_matrix: Word,
}

/// `[calibration]`'s keys, their defaults the raw table's (no correction).
fn calibration() -> Calibration {
    use Type::*;
    Calibration {
        gyro_bias_deg_h: w(
            "calibration.gyro_bias_deg_h",
            Vector,
            value(NO_BIAS),
            "finite",
            "gyro bias, °/h",
        ),
        gyro_matrix: w(
            "calibration.gyro_matrix",
            Matrix,
            value(IDENTITY),
            "finite, invertible",
            "gyro scale and misalignment",
        ),
        accel_bias_m_s2: w(
            "calibration.accel_bias_m_s2",
            Vector,
            value(NO_BIAS),
            "finite",
            "accelerometer bias, m/s²",
        ),
        accel_matrix: w(
            "calibration.accel_matrix",
            Matrix,
            value(IDENTITY),
            "finite, invertible",
            "accelerometer scale and misalignment",
        ),
    }
}

impl Words {
    fn new() -> Words {
        use Type::*;
        let off = || value("");
        Words {
            source: Source::new(),
            protocols: protocols(),
            calibration: calibration(),
            positions: w(
                "averaging.positions",
                Text,
                value(PositionsMode::default_of_the_estimator()),
                "\"auto\" or \"single\"",
                "keep still positions across turns and combine them, or start afresh",
            ),
            publish: Publish {
                socket: w(
                    "publish.socket",
                    Path,
                    value(DEFAULT_SOCKET),
                    format!("not empty, at most {MAX_SOCKET_PATH} bytes"),
                    "the Unix socket",
                ),
                socket_mode: w(
                    "publish.socket_mode",
                    Text,
                    value(DEFAULT_SOCKET_MODE),
                    "octal, at most 0777, with 0600",
                    "the socket file's permissions",
                ),
                max_clients: w(
                    "publish.max_clients",
                    Integer,
                    value(DEFAULT_MAX_CLIENTS),
                    format!("1 … {}", grouped(MAX_CLIENTS)),
                    "most clients at once",
                ),
                control_group: w(
                    "publish.control_group",
                    Text,
                    value(DEFAULT_CONTROL_GROUP),
                    "a group name; \"\" = nobody else",
                    "who may send reset besides root and the daemon's user",
                ),
            },
            log_level: w(
                "log.level",
                Text,
                value(DEFAULT_LOG_LEVEL),
                "a level or a filter of target=level directives",
                "what is logged",
            ),
            record_dir: w(
                "record.dir",
                Path,
                off(),
                "a folder; \"\" = off",
                "where the raw bytes are recorded",
            ),
            state_file: w(
                "state.file",
                Path,
                off(),
                "a file; \"\" = off",
                "where the window is kept across restarts",
            ),
            nmea: Nmea {
                device: w(
                    "nmea.device",
                    Path,
                    off(),
                    "a serial port; \"\" = off",
                    "where HDT and THS go",
                ),
                baud: w(
                    "nmea.baud",
                    Integer,
                    value(DEFAULT_NMEA_BAUD),
                    "1 … 4 294 967 295",
                    "its baud rate",
                ),
                talker: w(
                    "nmea.talker",
                    Text,
                    value(DEFAULT_NMEA_TALKER),
                    "two upper-case letters or digits",
                    "the sentences' talker",
                ),
            },
            gpsd: w(
                "gnss.gpsd",
                Text,
                off(),
                "host:port; \"\" = off",
                "the gpsd to cross-check with",
            ),
            allow_remote: w(
                "gnss.allow_remote",
                Boolean,
                value(false),
                "true or false",
                "allow a gpsd that is not loopback",
            ),
            metrics_textfile: w(
                "metrics.textfile",
                Path,
                off(),
                "a file ending in .prom; \"\" = off",
                "node_exporter's textfile the daemon writes",
            ),
        }
    }

    /// Every word, in INTERFACE.md §2's order of tables.
    pub(crate) fn all(&self) -> Vec<&Word> {
        let (so, p, n) = (&self.source, &self.publish, &self.nmea);
        let mut all = vec![
            &so.kind,
            &so.protocol,
            &so.device,
            &so.baud,
            &so.interface,
            &so.dbc,
            &so.file,
            &so.grade,
            &so.seed,
        ];
        all.extend(&self.protocols);
        let c = &self.calibration;
        all.extend([
            &c.gyro_bias_deg_h,
            &c.gyro_matrix,
            &c.accel_bias_m_s2,
            &c.accel_matrix,
            &self.positions,
            &p.socket,
            &p.socket_mode,
            &p.max_clients,
            &p.control_group,
            &self.log_level,
            &self.record_dir,
            &self.state_file,
            &n.device,
            &n.baud,
            &n.talker,
            &self.gpsd,
            &self.allow_remote,
            &self.metrics_textfile,
        ]);
        all
    }

    /// The word at `dotted`, if it is one of the table's.
    pub(crate) fn get(&self, dotted: &str) -> Option<&Word> {
        self.all().into_iter().find(|w| w.key == dotted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_word_once() {
        let all = WORDS.all();
        for (i, a) in all.iter().enumerate() {
            assert!(
                all[i + 1..].iter().all(|b| b.key != a.key),
                "{} twice",
                a.key
            );
        }
        // The one protocol key a refusal of `source.rs` names by its text.
        assert!(WORDS.get(COUNTER).is_some());
    }
}
