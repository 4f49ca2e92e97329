//! A DBC file and a `[source.can_signals]` mapping, checked and resolved into the signals a
//! frame is read by: what both the decoder and the encoder need.

use can_dbc::{
    AttributeValue, ByteOrder, Dbc, Message, MessageId, MultiplexIndicator, Signal,
    SignalExtendedValueType, ValueType,
};
use serde::{Deserialize, Serialize};

use super::signal::{Field, Kind, Order};
use crate::frame::can::CanFrame;
use crate::frame::units::{DEG, STANDARD_GRAVITY_M_S2};

/// Default `gyro_x`, matching `config/imu.dbc`.
pub(super) const DEFAULT_GYRO_X: &str = "IMU_RATE.RATE_X";
/// Default `gyro_y`.
pub(super) const DEFAULT_GYRO_Y: &str = "IMU_RATE.RATE_Y";
/// Default `gyro_z`.
pub(super) const DEFAULT_GYRO_Z: &str = "IMU_RATE.RATE_Z";
/// Default `accel_x`.
pub(super) const DEFAULT_ACCEL_X: &str = "IMU_ACCEL.ACCEL_X";
/// Default `accel_y`.
pub(super) const DEFAULT_ACCEL_Y: &str = "IMU_ACCEL.ACCEL_Y";
/// Default `accel_z`.
pub(super) const DEFAULT_ACCEL_Z: &str = "IMU_ACCEL.ACCEL_Z";
/// The message attribute giving the cycle time, ms (Vector's convention).
pub(super) const CYCLE_TIME_ATTRIBUTE: &str = "GenMsgCycleTime";
/// Gyro signal units: rates, and angle increments per sample.
pub(super) const GYRO_UNITS: [&str; 10] = [
    "rad/s", "deg/s", "°/s", "deg/h", "°/h", "rad", "deg", "°", "mrad", "urad",
];
/// Accelerometer signal units: specific force, and velocity increments per sample.
pub(super) const ACCEL_UNITS: [&str; 6] = ["m/s2", "m/s^2", "m/s²", "g", "mg", "m/s"];

/// Config `[source.can_signals]`: `"MESSAGE.SIGNAL"` names from the DBC (INTERFACE.md §2).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct CanSignals {
    /// `gyro_x`.
    pub gyro_x: String,
    /// `gyro_y`.
    pub gyro_y: String,
    /// `gyro_z`.
    pub gyro_z: String,
    /// `accel_x`.
    pub accel_x: String,
    /// `accel_y`.
    pub accel_y: String,
    /// `accel_z`.
    pub accel_z: String,
    /// `counter`: optional; a signal of this name must be in both messages.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub counter: Option<String>,
    /// `status`: optional; the device's status word, in the gyro or the accelerometer message.
    /// A sample is flagged (the `sensor_status` fault) when a bit of `status_fault_mask` is set
    /// or a bit of `status_valid_mask` is clear.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub status: Option<String>,
    /// Bits of `status` that say a fault when set (default 0x77: `config/imu.dbc`'s gyro x/y/z
    /// in bits 0–2, accelerometer x/y/z in bits 4–6).
    pub status_fault_mask: u64,
    /// Bits of `status` that must be set for a valid sample (default none).
    pub status_valid_mask: u64,
}

/// Default `status_fault_mask`.
pub(super) const DEFAULT_STATUS_FAULT_MASK: u64 = 0x77;

impl Default for CanSignals {
    fn default() -> Self {
        CanSignals {
            gyro_x: DEFAULT_GYRO_X.into(),
            gyro_y: DEFAULT_GYRO_Y.into(),
            gyro_z: DEFAULT_GYRO_Z.into(),
            accel_x: DEFAULT_ACCEL_X.into(),
            accel_y: DEFAULT_ACCEL_Y.into(),
            accel_z: DEFAULT_ACCEL_Z.into(),
            counter: None,
            status: None,
            status_fault_mask: DEFAULT_STATUS_FAULT_MASK,
            status_valid_mask: 0,
        }
    }
}

/// Why a DBC and a signal mapping do not make a decoder. `key` is the `[source.can_signals]` key.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DbcError {
    /// The file does not parse.
    #[error("the DBC file does not parse: {0}")]
    Parse(String),
    /// A mapping value that is not `MESSAGE.SIGNAL`.
    #[error("{key}: {value:?} is not \"MESSAGE.SIGNAL\"")]
    Name {
        /// Config key.
        key: &'static str,
        /// Its value.
        value: String,
    },
    /// No message of that name.
    #[error("{key}: the DBC has no message {message:?}")]
    NoMessage {
        /// Config key.
        key: &'static str,
        /// Message name.
        message: String,
    },
    /// No signal of that name in the message.
    #[error("{key}: message {message:?} has no signal {signal:?}")]
    NoSignal {
        /// Config key.
        key: &'static str,
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
    },
    /// The signal's unit is not one we can convert.
    #[error("{key}: signal {signal:?} has unit {unit:?}; expected one of {expected:?}")]
    Unit {
        /// Config key.
        key: &'static str,
        /// Signal name.
        signal: String,
        /// Its unit string.
        unit: String,
        /// The units accepted for this key.
        expected: &'static [&'static str],
    },
    /// The three axes of a triad are not in one message.
    #[error(
        "{key}: in message {found:?}, but {first_key} is in {first:?}; a triad must be in one message"
    )]
    Split {
        /// The config key that strays.
        key: &'static str,
        /// Its message.
        found: String,
        /// The triad's first key.
        first_key: &'static str,
        /// The first key's message.
        first: String,
    },
    /// The counter is not in the gyro or accelerometer message, or not in both.
    #[error("counter: signal {signal:?} must be in both {gyro:?} and {accel:?}")]
    Counter {
        /// Counter signal name.
        signal: String,
        /// Gyro message.
        gyro: String,
        /// Accelerometer message.
        accel: String,
    },
    /// A signal whose layout we cannot decode.
    #[error("{key}: signal {signal:?}: {reason}")]
    Layout {
        /// Config key.
        key: &'static str,
        /// Signal name.
        signal: String,
        /// What is wrong.
        reason: String,
    },
    /// No usable sample period.
    #[error(
        "no sample period: message {message:?} has no positive {CYCLE_TIME_ATTRIBUTE} and no valid rate_hz was given"
    )]
    Period {
        /// The gyro message.
        message: String,
    },
    /// The status signal is in neither the gyro nor the accelerometer message.
    #[error(
        "status: message {message:?} is neither the gyro message {gyro:?} nor the accelerometer one {accel:?}"
    )]
    Status {
        /// The status signal's message.
        message: String,
        /// The gyro message.
        gyro: String,
        /// The accelerometer message.
        accel: String,
    },
    /// An explicit rate contradicts the DBC's cycle time.
    #[error(
        "a rate of {rate_hz} Hz contradicts the DBC's {CYCLE_TIME_ATTRIBUTE} of {cycle_ms} ms ({} Hz): give the DBC's rate or none",
        1e3 / cycle_ms
    )]
    RateContradicts {
        /// The rate given, Hz.
        rate_hz: f64,
        /// The DBC's cycle time, ms.
        cycle_ms: f64,
    },
    /// The gyro and accelerometer messages have different cycle times.
    #[error(
        "{CYCLE_TIME_ATTRIBUTE} differs: {gyro_ms} ms for the gyro message, {accel_ms} ms for the accelerometer one"
    )]
    CycleTime {
        /// Gyro message cycle time, ms.
        gyro_ms: f64,
        /// Accelerometer message cycle time, ms.
        accel_ms: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Quantity {
    Rate,
    Accel,
    Counter,
}

fn unit_to_si(q: Quantity, unit: &str, period_s: f64) -> Option<f64> {
    let per = 1.0 / period_s;
    Some(match (q, unit.trim()) {
        (Quantity::Rate, "rad/s") => 1.0,
        (Quantity::Rate, "deg/s" | "°/s") => DEG,
        (Quantity::Rate, "deg/h" | "°/h") => DEG / 3600.0,
        (Quantity::Rate, "rad") => per,
        (Quantity::Rate, "mrad") => 1e-3 * per,
        (Quantity::Rate, "urad") => 1e-6 * per,
        (Quantity::Rate, "deg" | "°") => DEG * per,
        (Quantity::Accel, "m/s2" | "m/s^2" | "m/s²") => 1.0,
        (Quantity::Accel, "g") => STANDARD_GRAVITY_M_S2,
        (Quantity::Accel, "mg") => 1e-3 * STANDARD_GRAVITY_M_S2,
        (Quantity::Accel, "m/s") => per,
        (Quantity::Counter, _) => 1.0,
        _ => return None,
    })
}

impl Field {
    /// Resolves signal `sig` of message `msg`, named by config key `key`: checks that its
    /// layout can be read (plain, 1 to 64 bits, inside the message, finite factor and offset)
    /// and finds its unit's factor to SI.
    pub(super) fn new(
        key: &'static str,
        q: Quantity,
        dbc: &Dbc,
        msg: &Message,
        sig: &Signal,
        period_s: f64,
    ) -> Result<Field, DbcError> {
        let layout = |reason: String| DbcError::Layout {
            key,
            signal: sig.name.clone(),
            reason,
        };
        if sig.multiplexer_indicator != MultiplexIndicator::Plain {
            return Err(layout("multiplexed signals are not supported".into()));
        }
        let size = sig.size;
        if !(1..=64).contains(&size) {
            return Err(layout(format!("size {size} is not 1 to 64 bits")));
        }
        if sig.start_bit >= 512 {
            return Err(layout(format!(
                "start bit {} is past 64 bytes",
                sig.start_bit
            )));
        }
        let kind = match dbc.extended_value_type_for_signal(msg.id, &sig.name) {
            Some(SignalExtendedValueType::IEEEfloat32Bit) => Kind::F32,
            Some(SignalExtendedValueType::IEEEdouble64bit) => Kind::F64,
            _ if sig.value_type == ValueType::Signed => Kind::Signed,
            _ => Kind::Unsigned,
        };
        match kind {
            Kind::F32 if size != 32 => return Err(layout(format!("a float32 of {size} bits"))),
            Kind::F64 if size != 64 => return Err(layout(format!("a float64 of {size} bits"))),
            Kind::F32 | Kind::F64 if q == Quantity::Counter => {
                return Err(layout("a counter must be an integer".into()));
            }
            _ => {}
        }
        let order = match sig.byte_order {
            ByteOrder::LittleEndian => Order::Intel,
            ByteOrder::BigEndian => Order::Motorola,
        };
        let start = sig.start_bit;
        let last_bit = match order {
            Order::Intel => start + size - 1,
            Order::Motorola => (start / 8) * 8 + (7 - start % 8) + size - 1,
        };
        let needed = usize::try_from(last_bit / 8 + 1).unwrap_or(usize::MAX);
        let msg_len = usize::try_from(msg.size).unwrap_or(usize::MAX);
        if needed > msg_len.min(64) {
            return Err(layout(format!(
                "bits reach byte {} of a {}-byte message",
                needed - 1,
                msg.size
            )));
        }
        if !(sig.factor.is_finite() && sig.factor != 0.0 && sig.offset.is_finite()) {
            return Err(layout(format!(
                "factor {} and offset {} must be finite, factor not 0",
                sig.factor, sig.offset
            )));
        }
        let to_si = unit_to_si(q, &sig.unit, period_s).ok_or_else(|| DbcError::Unit {
            key,
            signal: sig.name.clone(),
            unit: sig.unit.clone(),
            expected: if q == Quantity::Rate {
                &GYRO_UNITS
            } else {
                &ACCEL_UNITS
            },
        })?;
        Ok(Field {
            start: start as u32,
            size: size as u32,
            order,
            kind,
            factor: sig.factor,
            offset: sig.offset,
            to_si,
            needed,
        })
    }
}

/// A mapped message.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Msg {
    pub(super) name: String,
    pub(super) id: u32,
    pub(super) extended: bool,
    /// Its DBC size, bytes.
    pub(super) size: usize,
    /// Bytes a frame must have for the mapped signals.
    pub(super) needed: usize,
}

impl Msg {
    pub(super) fn matches(&self, f: &CanFrame) -> bool {
        f.id() == self.id && f.is_extended() == self.extended
    }
}

/// A DBC file and a `[source.can_signals]` mapping, checked and resolved: what both the decoder
/// and the encoder need.
#[derive(Clone, Debug, PartialEq)]
pub struct DbcMapping {
    pub(super) gyro_msg: Msg,
    pub(super) accel_msg: Msg,
    pub(super) gyro: [Field; 3],
    pub(super) accel: [Field; 3],
    /// The counter in the gyro message, and in the accelerometer message.
    pub(super) counter: Option<(Field, Field)>,
    /// The status word: in the gyro message (else the accelerometer one), and its meaning.
    pub(super) status: Option<Status>,
    pub(super) period_s: f64,
}

/// A mapped status signal.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Status {
    pub(super) field: Field,
    /// In the gyro message (else in the accelerometer one).
    pub(super) in_gyro: bool,
    pub(super) fault_mask: u64,
    pub(super) valid_mask: u64,
}

impl Status {
    /// Whether the raw status word says the sample is good.
    pub(super) fn valid(&self, raw: u64) -> bool {
        raw & self.fault_mask == 0 && raw & self.valid_mask == self.valid_mask
    }
}

fn split_name(key: &'static str, value: &str) -> Result<(String, String), DbcError> {
    match value.split_once('.') {
        Some((m, s)) if !m.is_empty() && !s.is_empty() => Ok((m.to_string(), s.to_string())),
        _ => Err(DbcError::Name {
            key,
            value: value.to_string(),
        }),
    }
}

fn find_message<'a>(dbc: &'a Dbc, key: &'static str, name: &str) -> Result<&'a Message, DbcError> {
    dbc.messages
        .iter()
        .find(|m| m.name == name)
        .ok_or_else(|| DbcError::NoMessage {
            key,
            message: name.to_string(),
        })
}

fn find_signal<'a>(
    key: &'static str,
    msg: &'a Message,
    name: &str,
) -> Result<&'a Signal, DbcError> {
    msg.signals
        .iter()
        .find(|s| s.name == name)
        .ok_or_else(|| DbcError::NoSignal {
            key,
            message: msg.name.clone(),
            signal: name.to_string(),
        })
}

fn cycle_time_ms(dbc: &Dbc, id: MessageId) -> Option<f64> {
    let ms = match dbc.resolved_message_attribute(id, CYCLE_TIME_ATTRIBUTE)? {
        AttributeValue::Uint(v) => *v as f64,
        AttributeValue::Int(v) => *v as f64,
        AttributeValue::Double(v) => *v,
        AttributeValue::String(_) => return None,
    };
    (ms.is_finite() && ms > 0.0).then_some(ms)
}

fn id_parts(id: MessageId) -> (u32, bool) {
    match id {
        MessageId::Standard(id) => (u32::from(id), false),
        MessageId::Extended(id) => (id, true),
    }
}

/// The message and signal `value` ("MESSAGE.SIGNAL") names for `key`.
fn resolve<'a>(
    dbc: &'a Dbc,
    key: &'static str,
    value: &str,
) -> Result<(&'a Message, &'a Signal), DbcError> {
    let (m, sig) = split_name(key, value)?;
    let message = find_message(dbc, key, &m)?;
    Ok((message, find_signal(key, message, &sig)?))
}

/// The message of a triad's three signals, which must all be in it, and the signals.
fn triad<'a>(
    dbc: &'a Dbc,
    keys: [(&'static str, &String); 3],
) -> Result<(&'a Message, [&'a Signal; 3]), DbcError> {
    let [x, y, z] = keys.map(|(key, value)| resolve(dbc, key, value));
    let (xm, xs) = x?;
    let (ym, ys) = y?;
    let (zm, zs) = z?;
    for (i, m) in [(1, ym), (2, zm)] {
        if m.name != xm.name {
            return Err(DbcError::Split {
                key: keys[i].0,
                found: m.name.clone(),
                first_key: keys[0].0,
                first: xm.name.clone(),
            });
        }
    }
    Ok((xm, [xs, ys, zs]))
}

/// The sample period, s: the messages' `GenMsgCycleTime` (which must agree, and agree with
/// `rate_hz` if given), else `1 / rate_hz`.
fn sample_period(
    dbc: &Dbc,
    gm: &Message,
    am: &Message,
    rate_hz: Option<f64>,
) -> Result<f64, DbcError> {
    let gyro_ms = cycle_time_ms(dbc, gm.id);
    let accel_ms = cycle_time_ms(dbc, am.id);
    match (gyro_ms, accel_ms) {
        (Some(g), Some(a)) if (g - a).abs() > 1e-9 * g => Err(DbcError::CycleTime {
            gyro_ms: g,
            accel_ms: a,
        }),
        (Some(ms), _) | (None, Some(ms)) => match rate_hz {
            Some(r) if (r * ms * 1e-3 - 1.0).abs() > 1e-6 => Err(DbcError::RateContradicts {
                rate_hz: r,
                cycle_ms: ms,
            }),
            _ => Ok(ms * 1e-3),
        },
        (None, None) => match rate_hz {
            Some(r) if r.is_finite() && r > 0.0 => Ok(1.0 / r),
            _ => Err(DbcError::Period {
                message: gm.name.clone(),
            }),
        },
    }
}

/// The IMU messages of a mapping, the gyro's and the accelerometers' (maybe one and the same),
/// with the sample period, for resolving the optional signals.
struct Imu<'a> {
    dbc: &'a Dbc,
    gm: &'a Message,
    am: &'a Message,
    period_s: f64,
}

impl Imu<'_> {
    fn field(
        &self,
        key: &'static str,
        q: Quantity,
        m: &Message,
        s: &Signal,
    ) -> Result<Field, DbcError> {
        Field::new(key, q, self.dbc, m, s, self.period_s)
    }

    /// `counter` ("MESSAGE.SIGNAL"), which must be in both messages: its field in each.
    fn counter(&self, value: &str) -> Result<(Field, Field), DbcError> {
        let (gm, am) = (self.gm, self.am);
        let (m, s) = split_name("counter", value)?;
        let not_in_both = || DbcError::Counter {
            signal: s.clone(),
            gyro: gm.name.clone(),
            accel: am.name.clone(),
        };
        find_message(self.dbc, "counter", &m)?;
        if m != gm.name && m != am.name {
            return Err(not_in_both());
        }
        let in_g = gm.signals.iter().find(|x| x.name == s);
        let in_a = am.signals.iter().find(|x| x.name == s);
        match (in_g, in_a) {
            (Some(g), Some(a)) => Ok((
                self.field("counter", Quantity::Counter, gm, g)?,
                self.field("counter", Quantity::Counter, am, a)?,
            )),
            _ => {
                // Name the signal as the message that lacks it would.
                let named = if m == gm.name { gm } else { am };
                let other = if m == gm.name { am } else { gm };
                find_signal("counter", named, &s)?;
                find_signal("counter", other, &s)?;
                Err(not_in_both())
            }
        }
    }

    /// `status` ("MESSAGE.SIGNAL"), in either message, with its masks.
    fn status(&self, value: &str, signals: &CanSignals) -> Result<Status, DbcError> {
        let (m, s) = split_name("status", value)?;
        let named = find_message(self.dbc, "status", &m)?;
        if named.name != self.gm.name && named.name != self.am.name {
            return Err(DbcError::Status {
                message: m,
                gyro: self.gm.name.clone(),
                accel: self.am.name.clone(),
            });
        }
        let sig = find_signal("status", named, &s)?;
        Ok(Status {
            field: self.field("status", Quantity::Counter, named, sig)?,
            in_gyro: named.name == self.gm.name,
            fault_mask: signals.status_fault_mask,
            valid_mask: signals.status_valid_mask,
        })
    }
}

impl DbcMapping {
    /// Parses `dbc_text` and resolves `signals` in it. `rate_hz` is the sample rate to use when
    /// the gyro message has no `GenMsgCycleTime`; where it has one, a `rate_hz` that
    /// contradicts it is an error rather than silently overruled.
    pub fn new(
        dbc_text: &str,
        signals: &CanSignals,
        rate_hz: Option<f64>,
    ) -> Result<DbcMapping, DbcError> {
        let dbc = Dbc::try_from(dbc_text).map_err(|e| DbcError::Parse(e.to_string()))?;
        let (gm, gs) = triad(
            &dbc,
            [
                ("gyro_x", &signals.gyro_x),
                ("gyro_y", &signals.gyro_y),
                ("gyro_z", &signals.gyro_z),
            ],
        )?;
        let (am, a_s) = triad(
            &dbc,
            [
                ("accel_x", &signals.accel_x),
                ("accel_y", &signals.accel_y),
                ("accel_z", &signals.accel_z),
            ],
        )?;
        let period_s = sample_period(&dbc, gm, am, rate_hz)?;
        let imu = Imu {
            dbc: &dbc,
            gm,
            am,
            period_s,
        };

        const GYRO_KEYS: [&str; 3] = ["gyro_x", "gyro_y", "gyro_z"];
        const ACCEL_KEYS: [&str; 3] = ["accel_x", "accel_y", "accel_z"];
        let gyro = [0, 1, 2].map(|i| imu.field(GYRO_KEYS[i], Quantity::Rate, gm, gs[i]));
        let accel = [0, 1, 2].map(|i| imu.field(ACCEL_KEYS[i], Quantity::Accel, am, a_s[i]));
        let [g0, g1, g2] = gyro;
        let [a0, a1, a2] = accel;
        let gyro = [g0?, g1?, g2?];
        let accel = [a0?, a1?, a2?];
        let counter = signals
            .counter
            .as_deref()
            .map(|v| imu.counter(v))
            .transpose()?;
        let status = signals
            .status
            .as_deref()
            .map(|v| imu.status(v, signals))
            .transpose()?;

        let msg = |m: &Message, fields: &[&Field]| {
            let (id, extended) = id_parts(m.id);
            Msg {
                name: m.name.clone(),
                id,
                extended,
                size: usize::try_from(m.size).unwrap_or(64).min(64),
                needed: fields.iter().map(|f| f.needed).max().unwrap_or(0),
            }
        };
        let same = gm.name == am.name;
        let mut g_fields: Vec<&Field> = gyro.iter().collect();
        let mut a_fields: Vec<&Field> = accel.iter().collect();
        if let Some((cg, ca)) = &counter {
            g_fields.push(cg);
            a_fields.push(ca);
        }
        match &status {
            Some(st) if st.in_gyro => g_fields.push(&st.field),
            Some(st) => a_fields.push(&st.field),
            None => {}
        }
        if same {
            g_fields.extend(a_fields.iter().copied());
            a_fields = g_fields.clone();
        }
        Ok(DbcMapping {
            gyro_msg: msg(gm, &g_fields),
            accel_msg: msg(am, &a_fields),
            gyro,
            accel,
            counter,
            status,
            period_s,
        })
    }

    /// The sample period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Gyro and accelerometer signals are in the same message.
    pub(crate) fn single_message(&self) -> bool {
        self.gyro_msg == self.accel_msg
    }

    /// Counter bits (the counter wraps at 2^bits), if a counter is mapped.
    pub(crate) fn counter_bits(&self) -> Option<u32> {
        self.counter.as_ref().map(|(g, _)| g.size)
    }
}
