//! `[source]`: one flat table in the file (INTERFACE.md §2), read as one source per kind.
//!
//! Which sources read which key is written once, in [`KEYS`]. A written key that this source
//! does not read is an error naming the key, who reads it and what this source is, e.g.
//! `source.device: a key of kind = "serial", but this source is kind = "simulator"`. The
//! protocol sections (`[source.kvh1750]`, `[source.stim300]`, `[source.text]`,
//! `[source.can_signals]`) are allowed for every kind ("sections for protocols not in use are
//! allowed and ignored") and checked when the source uses them.
//!
//! `protocol` is a key of the serial, replay and simulator kinds; for the simulator it says how
//! `gyrolat replay --config` and `gyrolat simulate --config` read and write captures of it. A
//! CAN source has no `protocol`: it decodes through its DBC, and its captures are candump logs.
//! `dbc` belongs to whatever decodes through a DBC: a CAN source, and a replay or simulator with
//! `protocol = "candump"`.

use super::check::{Invalid, invalid, show};
use super::keys::NUMBERS;
use super::raw::RawSource;
use super::words::{
    COUNTER, DEFAULT_BAUD, DEFAULT_PROTOCOL, DEFAULT_SIM_GRADE, DEFAULT_SIM_SEED, Protocol,
    SourceKind, WORDS,
};
use crate::Sample;
use crate::frame::dbc::{CanSignals, DbcDecoder, DbcError, DbcMapping};
use crate::frame::stim300::Stim300Error;
use crate::frame::{CaptureDecoder, Emit, SerialProtocol, write_candump};
use crate::physics;
use crate::sim::{Grade, ImuSpec};
use std::path::{Path, PathBuf};

/// Longest Linux network interface name (`IFNAMSIZ` 16 with the terminating NUL).
const MAX_INTERFACE_LEN: usize = 15;

/// Who reads a `[source]` key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Reader {
    /// Every source: `kind` itself and the protocol sections.
    Any,
    /// Sources of this kind.
    Kind(SourceKind),
    /// Sources that decode CAN frames through a DBC: `kind = "can"`, and a replay or
    /// simulator with `protocol = "candump"`.
    Dbc,
}

use Reader::{Any, Dbc, Kind};
use SourceKind::{Can, Replay, Serial, Simulator};

/// Which sources read each `[source]` key: the one place that says it, in the order of
/// [`RawSource`] (and of INTERFACE.md §2). The unit tests keep it equal to the keys of `RawSource`.
pub(super) const KEYS: [(&str, &[Reader]); 21] = [
    ("kind", &[Any]),
    ("protocol", &[Kind(Serial), Kind(Replay), Kind(Simulator)]),
    ("device", &[Kind(Serial)]),
    ("baud", &[Kind(Serial)]),
    ("interface", &[Kind(Can)]),
    ("dbc", &[Dbc]),
    ("file", &[Kind(Replay)]),
    ("speed", &[Kind(Replay), Kind(Simulator)]),
    ("latitude_deg", &[Kind(Simulator)]),
    ("roll_deg", &[Kind(Simulator)]),
    ("pitch_deg", &[Kind(Simulator)]),
    ("heading_deg", &[Kind(Simulator)]),
    ("grade", &[Kind(Simulator)]),
    // The simulator's sample rate; through a DBC, the message rate when it has no cycle time.
    ("rate_hz", &[Dbc, Kind(Simulator)]),
    ("seed", &[Kind(Simulator)]),
    ("gyro_turn_on_bias_deg_h", &[Kind(Simulator)]),
    ("accel_turn_on_bias_m_s2", &[Kind(Simulator)]),
    ("kvh1750", &[Any]),
    ("stim300", &[Any]),
    ("text", &[Any]),
    ("can_signals", &[Any]),
];

/// The readers of `key`; none for a name that is not a key.
fn readers(key: &str) -> &'static [Reader] {
    KEYS.iter()
        .find(|(k, _)| *k == key)
        .map_or(&[], |(_, r)| *r)
}

/// Whether a source of `kind` speaking `protocol` reads a key of these readers.
fn reads(readers: &[Reader], kind: SourceKind, protocol: Protocol) -> bool {
    readers.iter().any(|r| match *r {
        Any => true,
        Kind(k) => k == kind,
        Dbc => kind == Can || protocol == Protocol::Candump,
    })
}

/// `"a"`, `"a or b"`, `"a, b or c"`.
fn or_list(names: &[String]) -> String {
    match names {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// The error for a written key this source does not read.
fn not_read(key: &str, by: &[Reader], kind: SourceKind, protocol: Protocol) -> Invalid {
    let mut kinds: Vec<SourceKind> = by
        .iter()
        .filter_map(|r| match *r {
            Kind(k) => Some(k),
            Dbc => Some(Can),
            Any => None,
        })
        .collect();
    kinds.sort();
    kinds.dedup();
    let names: Vec<String> = kinds.iter().map(|k| format!("{:?}", k.as_str())).collect();
    let mut of = format!("kind = {}", or_list(&names));
    let mut this = format!("kind = {:?}", kind.as_str());
    if by.contains(&Dbc) {
        of += ", or of protocol = \"candump\"";
        if reads(readers("protocol"), kind, protocol) {
            this += &format!(" with protocol = {:?}", protocol.as_str());
        }
    }
    invalid(
        format!("source.{key}"),
        format!("a key of {of}, but this source is {this}"),
    )
}

/// Every written key must be one this source reads; the first one that is not is reported, in
/// the order of [`KEYS`] (the order of INTERFACE.md §2).
fn check_keys(s: &RawSource, kind: SourceKind, protocol: Protocol) -> Result<(), Invalid> {
    // The written keys are the ones that serialise: every field is an `Option` skipped when
    // `None`, under the name serde read it by.
    let written = toml::Table::try_from(s)
        .map_err(|e| invalid("source", format!("cannot list the keys: {e}")))?;
    match KEYS
        .iter()
        .find(|(key, by)| written.contains_key(*key) && !reads(by, kind, protocol))
    {
        Some((key, by)) => Err(not_read(key, by, kind, protocol)),
        None => Ok(()),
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
    /// The mapping resolved from the three above when the config was loaded; private, so a
    /// `CanSpec` only exists with a DBC that maps.
    mapping: Box<DbcMapping>,
}

/// Equal when read from the same path with the same text, signals and rate: the mapping
/// follows from those.
impl PartialEq for CanSpec {
    fn eq(&self, other: &CanSpec) -> bool {
        self.dbc_path == other.dbc_path
            && self.dbc_text == other.dbc_text
            && self.signals == other.signals
            && self.rate_hz == other.rate_hz
    }
}

impl CanSpec {
    /// A DBC's text read from `dbc_path`, mapped through `signals`; `rate_hz` pairs messages
    /// when the DBC gives no cycle time.
    pub fn new(
        dbc_path: PathBuf,
        dbc_text: String,
        signals: CanSignals,
        rate_hz: Option<f64>,
    ) -> Result<CanSpec, DbcError> {
        let mapping = Box::new(DbcMapping::new(&dbc_text, &signals, rate_hz)?);
        Ok(CanSpec {
            dbc_path,
            dbc_text,
            signals,
            rate_hz,
            mapping,
        })
    }

    /// The same DBC and signals at another message rate (`None`: the DBC's cycle time).
    pub fn at_rate(&self, rate_hz: Option<f64>) -> Result<CanSpec, DbcError> {
        CanSpec::new(
            self.dbc_path.clone(),
            self.dbc_text.clone(),
            self.signals.clone(),
            rate_hz,
        )
    }

    /// The mapping.
    pub fn mapping(&self) -> &DbcMapping {
        &self.mapping
    }

    /// A fresh decoder.
    pub fn decoder(&self) -> DbcDecoder {
        DbcDecoder::from_mapping(DbcMapping::clone(&self.mapping))
    }
}

/// How a capture is read and written: what a replay file holds, what `gyrolat simulate` writes,
/// or how a capture of a live source is.
#[derive(Clone, Debug, PartialEq)]
pub enum ReplayInput {
    /// Raw bytes of a serial protocol.
    Serial(SerialProtocol),
    /// A candump log, decoded with a DBC.
    Candump(Box<CanSpec>),
}

impl ReplayInput {
    /// A fresh decoder of such captures (counts at zero).
    pub fn decoder(&self) -> CaptureDecoder {
        match self {
            ReplayInput::Serial(p) => CaptureDecoder::serial(p),
            ReplayInput::Candump(can) => CaptureDecoder::candump(DbcMapping::clone(&can.mapping)),
        }
    }

    /// Appends sample number `n` in this form, with `emit`'s choices; an error only for a
    /// STIM300 datagram identifier no layout knows.
    pub fn encode(
        &self,
        n: u64,
        sample: &Sample,
        emit: &Emit,
        out: &mut Vec<u8>,
    ) -> Result<(), Stim300Error> {
        match self {
            ReplayInput::Serial(p) => p.encode(n, sample, emit, out),
            ReplayInput::Candump(can) => {
                write_candump(&can.mapping, n, sample, emit, out);
                Ok(())
            }
        }
    }
}

/// The simulator's settings, in the file's units.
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
    /// The simulated IMU's turn-on biases, 1σ per axis, drawn from the seed: gyro °/h,
    /// accelerometer m/s² (a power-up's, as `[sensor]` describes them for a real IMU).
    pub turn_on_bias: (f64, f64),
    /// Height, metres (`[checks] height_m`).
    pub height_m: f64,
    /// How captures of this config are read and written (`protocol`).
    pub capture: ReplayInput,
}

/// A validated `[source]`: the keys its kind reads, with their defaults, and the settings of
/// the protocol it speaks.
#[derive(Clone, Debug, PartialEq)]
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
        can: Box<CanSpec>,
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

impl SourceConfig {
    /// `[source] kind`.
    pub fn kind(&self) -> SourceKind {
        match self {
            SourceConfig::Serial { .. } => Serial,
            SourceConfig::Can { .. } => Can,
            SourceConfig::Replay { .. } => Replay,
            SourceConfig::Simulator(_) => Simulator,
        }
    }

    /// How a capture of this source is read (`gyrolat replay --file`, the replay source): a
    /// serial source's protocol, a CAN source's candump logs through its DBC, a replay's own
    /// input, the simulator's `protocol`.
    pub fn capture(&self) -> ReplayInput {
        match self {
            SourceConfig::Serial { protocol, .. } => ReplayInput::Serial(protocol.clone()),
            SourceConfig::Can { can, .. } => ReplayInput::Candump(can.clone()),
            SourceConfig::Replay { input, .. } => input.clone(),
            SourceConfig::Simulator(sim) => sim.capture.clone(),
        }
    }

    /// Validates `[source]`; `height_m` is `[checks] height_m` (the simulator's), `base` the
    /// folder relative paths are taken from.
    pub(super) fn validate(
        s: &RawSource,
        height_m: f64,
        base: &Path,
    ) -> Result<SourceConfig, Invalid> {
        let kind = s.kind.ok_or_else(|| {
            invalid(
                WORDS.source.kind.key,
                "missing: one of \"serial\", \"can\", \"replay\", \"simulator\"",
            )
        })?;
        let protocol = s.protocol.unwrap_or(DEFAULT_PROTOCOL);
        check_keys(s, kind, protocol)?;
        Ok(match kind {
            Serial => {
                let device = s.device.clone().ok_or_else(|| {
                    invalid(
                        WORDS.source.device.key,
                        "missing: the serial device, e.g. \"/dev/ttyUSB0\"",
                    )
                })?;
                let baud = s.baud.unwrap_or(DEFAULT_BAUD);
                if baud == 0 {
                    return Err(invalid(
                        WORDS.source.baud.key,
                        "must be a positive baud rate, e.g. 921600",
                    ));
                }
                SourceConfig::Serial {
                    device,
                    baud,
                    protocol: serial_protocol(s, protocol, "a serial port")?,
                }
            }
            Can => {
                let interface = s.interface.clone().ok_or_else(|| {
                    invalid(
                        WORDS.source.interface.key,
                        "missing: the CAN interface, e.g. \"can0\"",
                    )
                })?;
                if interface.is_empty()
                    || interface.len() > MAX_INTERFACE_LEN
                    || interface.contains(['/', ' '])
                {
                    return Err(invalid(
                        WORDS.source.interface.key,
                        format!("{interface:?} is not an interface name"),
                    ));
                }
                SourceConfig::Can {
                    interface,
                    can: Box::new(can_spec(s, s.rate_hz, base)?),
                }
            }
            Replay => {
                let file = resolve(
                    base,
                    s.file.as_ref().ok_or_else(|| {
                        invalid(WORDS.source.file.key, "missing: the capture to replay")
                    })?,
                );
                if let Err(e) = std::fs::File::open(&file) {
                    return Err(invalid(
                        WORDS.source.file.key,
                        format!("cannot open {}: {e}", file.display()),
                    ));
                }
                let speed = speed(s)?;
                SourceConfig::Replay {
                    file,
                    speed,
                    input: capture(s, protocol, s.rate_hz, base, "a replay")?,
                }
            }
            Simulator => SourceConfig::Simulator(simulator(s, protocol, height_m, base)?),
        })
    }

    /// The source as a config file's `[source]` section, with its protocol's section, as
    /// `gyrolatd` reads it back (what `gyrolat probe --toml` prints): the same table as the
    /// effective config's ([`super::Config::effective_toml`]).
    /// `Err` says why it cannot be written (a path that is not UTF-8).
    pub fn to_toml(&self) -> Result<String, String> {
        #[derive(serde::Serialize)]
        struct Section {
            source: RawSource,
        }
        toml::to_string(&Section {
            source: self.to_raw(),
        })
        .map_err(|e| e.to_string())
    }

    /// The source as a `[source]` table: its kind's keys with their values (defaults filled
    /// in, paths resolved) and the section of the protocol it speaks, nothing of other kinds.
    pub(super) fn to_raw(&self) -> RawSource {
        let mut raw = RawSource {
            kind: Some(self.kind()),
            ..RawSource::default()
        };
        match self {
            SourceConfig::Serial {
                device,
                baud,
                protocol,
            } => {
                raw.device = Some(device.clone());
                raw.baud = Some(*baud);
                put_serial(&mut raw, protocol);
            }
            SourceConfig::Can { interface, can } => {
                raw.interface = Some(interface.clone());
                put_can(&mut raw, can);
            }
            SourceConfig::Replay { file, speed, input } => {
                raw.file = Some(file.clone());
                raw.speed = Some(*speed);
                put_capture(&mut raw, input);
            }
            SourceConfig::Simulator(sim) => {
                let [roll, pitch, heading] = sim.attitude_deg;
                raw.latitude_deg = Some(sim.latitude_deg);
                raw.roll_deg = Some(roll);
                raw.pitch_deg = Some(pitch);
                raw.heading_deg = Some(heading);
                raw.grade = Some(sim.grade);
                raw.speed = Some(sim.speed);
                raw.seed = Some(sim.seed);
                raw.gyro_turn_on_bias_deg_h = Some(sim.turn_on_bias.0);
                raw.accel_turn_on_bias_m_s2 = Some(sim.turn_on_bias.1);
                raw.rate_hz = Some(sim.rate_hz);
                put_capture(&mut raw, &sim.capture);
            }
        }
        raw
    }
}

impl SimulatorConfig {
    /// The simulated IMU: the grade's noise, with this power-up's turn-on biases drawn from the
    /// seed.
    pub fn imu(&self) -> ImuSpec {
        ImuSpec::grade(self.grade).with_turn_on(
            physics::deg_h_to_rad_s(self.turn_on_bias.0),
            self.turn_on_bias.1,
            self.seed,
        )
    }
}

/// The simulator's keys, with their defaults; `height_m` is `[checks] height_m`.
fn simulator(
    s: &RawSource,
    protocol: Protocol,
    height_m: f64,
    base: &Path,
) -> Result<SimulatorConfig, Invalid> {
    let k = &NUMBERS.source;
    let latitude_deg = k.latitude_deg.or_default(s.latitude_deg)?;
    let attitude_deg = [
        k.roll_deg.or_default(s.roll_deg)?,
        k.pitch_deg.or_default(s.pitch_deg)?,
        k.heading_deg.or_default(s.heading_deg)?,
    ];
    let rate_hz = k.rate_hz.or_default(s.rate_hz)?;
    let speed = speed(s)?;
    let turn_on_bias = (
        k.gyro_turn_on_bias_deg_h
            .or_default(s.gyro_turn_on_bias_deg_h)?,
        k.accel_turn_on_bias_m_s2
            .or_default(s.accel_turn_on_bias_m_s2)?,
    );
    Ok(SimulatorConfig {
        latitude_deg,
        attitude_deg,
        grade: s.grade.unwrap_or(DEFAULT_SIM_GRADE),
        rate_hz,
        speed,
        seed: s.seed.unwrap_or(DEFAULT_SIM_SEED),
        turn_on_bias,
        height_m,
        // A candump capture's rate is the DBC's cycle time, which an explicit `rate_hz` must
        // not contradict (the default must not either: it is no one's word).
        capture: capture(s, protocol, s.rate_hz, base, "a simulator")?,
    })
}

/// `protocol` and its section.
fn put_serial(raw: &mut RawSource, protocol: &SerialProtocol) {
    match protocol {
        SerialProtocol::Kvh1750(k) => {
            raw.protocol = Some(Protocol::Kvh1750);
            raw.kvh1750 = Some(k.clone());
        }
        SerialProtocol::Stim300(st) => {
            raw.protocol = Some(Protocol::Stim300);
            raw.stim300 = Some(st.clone());
        }
        SerialProtocol::Text(t) => {
            raw.protocol = Some(Protocol::Text);
            raw.text = Some(t.clone());
        }
    }
}

/// `dbc`, `rate_hz` and `[source.can_signals]`.
fn put_can(raw: &mut RawSource, can: &CanSpec) {
    raw.dbc = Some(can.dbc_path.clone());
    raw.rate_hz = can.rate_hz;
    raw.can_signals = Some(can.signals.clone());
}

/// `protocol` and what it reads.
fn put_capture(raw: &mut RawSource, input: &ReplayInput) {
    match input {
        ReplayInput::Serial(p) => put_serial(raw, p),
        ReplayInput::Candump(can) => {
            raw.protocol = Some(Protocol::Candump);
            put_can(raw, can);
        }
    }
}

/// A path of the file, relative to `base` (the config's folder) unless absolute; made absolute
/// so that the printed effective config reads the same file from anywhere.
pub(super) fn resolve(base: &Path, p: &Path) -> PathBuf {
    let joined = base.join(p);
    std::path::absolute(&joined).unwrap_or(joined)
}

/// How a replay or the simulator reads captures: candump through the DBC, or a serial protocol.
/// `rate_hz` is the message rate for a DBC without cycle times.
fn capture(
    s: &RawSource,
    protocol: Protocol,
    rate_hz: Option<f64>,
    base: &Path,
    what: &str,
) -> Result<ReplayInput, Invalid> {
    Ok(match protocol {
        Protocol::Candump => ReplayInput::Candump(Box::new(can_spec(s, rate_hz, base)?)),
        _ => ReplayInput::Serial(serial_protocol(s, protocol, what)?),
    })
}

/// A serial `protocol` with its section, checked; `what` names the source in the error for
/// `"candump"`.
fn serial_protocol(
    s: &RawSource,
    protocol: Protocol,
    what: &str,
) -> Result<SerialProtocol, Invalid> {
    let serial = match protocol {
        Protocol::Kvh1750 => SerialProtocol::Kvh1750(s.kvh1750.clone().unwrap_or_default()),
        Protocol::Stim300 => SerialProtocol::Stim300(s.stim300.clone().unwrap_or_default()),
        Protocol::Text => SerialProtocol::Text(s.text.clone().unwrap_or_default()),
        Protocol::Candump => {
            return Err(invalid(
                WORDS.source.protocol.key,
                format!(
                    "\"candump\" is for replays; {what} speaks \"kvh1750\", \"stim300\" or \"text\""
                ),
            ));
        }
    };
    serial
        .validate()
        .map_err(|e| invalid(format!("source.{}.{}", protocol.as_str(), e.key), e.message))?;
    Ok(serial)
}

/// `dbc`, read and mapped through `[source.can_signals]`; `rate_hz` (the key's value, or the
/// simulator's rate) is the message rate for a DBC without cycle times.
fn can_spec(s: &RawSource, rate_hz: Option<f64>, base: &Path) -> Result<CanSpec, Invalid> {
    let dbc = s.dbc.as_ref().ok_or_else(|| {
        invalid(
            WORDS.source.dbc.key,
            "missing: the DBC file describing the IMU's CAN messages",
        )
    })?;
    let dbc_path = resolve(base, dbc);
    let dbc_text = std::fs::read_to_string(&dbc_path).map_err(|e| {
        invalid(
            WORDS.source.dbc.key,
            format!("cannot read {}: {e}", dbc_path.display()),
        )
    })?;
    let signals = s.can_signals.clone().ok_or_else(|| {
        invalid(
            "source.can_signals",
            "missing: map gyro_x … accel_z to \"MESSAGE.SIGNAL\" names of the DBC",
        )
    })?;
    if let Some(r) = rate_hz {
        NUMBERS.source.rate_hz.check(r)?;
    }
    CanSpec::new(dbc_path.clone(), dbc_text, signals, rate_hz).map_err(|e| match &e {
        DbcError::Name { key, .. }
        | DbcError::NoMessage { key, .. }
        | DbcError::NoSignal { key, .. }
        | DbcError::Unit { key, .. }
        | DbcError::Split { key, .. }
        | DbcError::Layout { key, .. } => {
            invalid(format!("source.can_signals.{key}"), e.to_string())
        }
        DbcError::Counter { .. } => invalid(COUNTER, e.to_string()),
        DbcError::Period { .. } | DbcError::RateContradicts { .. } => {
            invalid(NUMBERS.source.rate_hz.key, e.to_string())
        }
        _ => invalid(WORDS.source.dbc.key, format!("{}: {e}", dbc_path.display())),
    })
}

/// `speed`: 0 (as fast as possible) or within its range.
fn speed(s: &RawSource) -> Result<f64, Invalid> {
    let n = &NUMBERS.source.speed;
    let v = s.speed.unwrap_or(n.default);
    let (lo, hi) = n.range;
    if v == 0.0 || (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(invalid(
            n.key,
            format!(
                "must be 0 (as fast as possible) or between {lo} and {hi}, not {}",
                show(v)
            ),
        ))
    }
}
