//! CAN IMUs described by a DBC file: signals mapped by config `[source.can_signals]`.
//!
//! `can-dbc` parses the file; the bit extraction is ours (protocols.md § CAN). A signal is
//! `SG_ NAME : start|size@order sign (factor,offset) [min|max] "unit"`:
//!
//! - Intel (`@1`, little-endian): `start` is the LSB; bit `i` of the frame is bit `i % 8` of byte
//!   `i / 8`, and the signal takes bits `start … start + size − 1` of the little-endian number
//!   the bytes make.
//! - Motorola (`@0`, big-endian): `start` is the MSB, in the same numbering; the signal runs from
//!   there down through the byte's lower bits and on into the next byte's bit 7 ("sawtooth").
//!
//! ```text
//! byte:      0                1                2
//! bit:   7 6 5 4 3 2 1 0  15 14 ... 8  23 ... 16
//! Motorola 11|12@0+ : MSB at bit 11 ─┐
//!                          byte 1 bits 3..0, then byte 2 bits 7..0  → 12 bits, MSB first
//! ```
//!
//! `+` unsigned, `-` signed (two's complement); `SIG_VALTYPE_ … : 1;` makes a 32-bit IEEE float,
//! `: 2;` a 64-bit one. Physical value = raw × factor + offset, in the signal's unit, which must
//! be one of [`GYRO_UNITS`] or [`ACCEL_UNITS`]; angle and velocity units (`rad`, `deg`, `m/s`)
//! are increments per sample and are divided by the sample period.
//!
//! The gyro signals must sit in one message and the accelerometer signals in one message (the
//! same one, or another). A sample is assembled from the two: by the counter signal when one is
//! mapped (it must then be in both messages, under the same signal name), else by arrival: the
//! two halves pair when their frame times are within [`PAIR_WINDOW_PERIODS`] of a period. That
//! is half a period, not a whole one: after one lost message, a whole-period window would pair
//! one sample's accelerometer with the next sample's gyro, and keep doing so. A half that loses
//! its partner counts one `dropped`; with a counter, samples whose messages were both lost count
//! too. The sample period comes from the DBC's `BA_ "GenMsgCycleTime"` (ms) on the gyro message
//! (or its `BA_DEF_DEF_` default, if positive), else from the `rate_hz` given to
//! [`DbcMapping::new`].
//!
//! Time: with a counter, the sample index × period, counted from the first counter value seen
//! with gaps added (so a gap advances time, and a step learned smaller never steps back);
//! without, the receive time of the frame that completed the sample. `dt_s` is the period.
//! Frames with ids not in the mapping count as `unknown_id`; error frames count as `bus_errors`;
//! remote frames are ignored.

use can_dbc::{
    AttributeValue, ByteOrder, Dbc, Message, MessageId, MultiplexIndicator, Signal,
    SignalExtendedValueType, ValueType,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::counter::Counter;
use super::counts::FrameCounts;
use super::units::{DEG, STANDARD_GRAVITY_M_S2};
use crate::sample::Sample;

pub use super::can::{CANFD_LENGTHS, CanFrame, CanKind};

/// Default `gyro_x`, matching `config/imu.dbc`.
pub const DEFAULT_GYRO_X: &str = "IMU_RATE.RATE_X";
/// Default `gyro_y`.
pub const DEFAULT_GYRO_Y: &str = "IMU_RATE.RATE_Y";
/// Default `gyro_z`.
pub const DEFAULT_GYRO_Z: &str = "IMU_RATE.RATE_Z";
/// Default `accel_x`.
pub const DEFAULT_ACCEL_X: &str = "IMU_ACCEL.ACCEL_X";
/// Default `accel_y`.
pub const DEFAULT_ACCEL_Y: &str = "IMU_ACCEL.ACCEL_Y";
/// Default `accel_z`.
pub const DEFAULT_ACCEL_Z: &str = "IMU_ACCEL.ACCEL_Z";
/// The message attribute giving the cycle time, ms (Vector's convention).
pub const CYCLE_TIME_ATTRIBUTE: &str = "GenMsgCycleTime";
/// Without a counter, two halves pair when their times differ by at most this many periods.
pub const PAIR_WINDOW_PERIODS: f64 = 0.5;
/// Flags of CAN FD frames written by [`DbcMapping::encode`]: BRS | FDF.
pub const ENCODE_FD_FLAGS: u8 = 0x05;
/// Gyro signal units: rates, and angle increments per sample.
pub const GYRO_UNITS: [&str; 10] = [
    "rad/s", "deg/s", "°/s", "deg/h", "°/h", "rad", "deg", "°", "mrad", "urad",
];
/// Accelerometer signal units: specific force, and velocity increments per sample.
pub const ACCEL_UNITS: [&str; 6] = ["m/s2", "m/s^2", "m/s²", "g", "mg", "m/s"];

/// Config `[source.can_signals]`: `"MESSAGE.SIGNAL"` names from the DBC (interface §2).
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
}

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
enum Order {
    Intel,
    Motorola,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Unsigned,
    Signed,
    F32,
    F64,
}

/// One mapped signal, ready to extract.
#[derive(Clone, Debug, PartialEq)]
struct Field {
    start: u32,
    size: u32,
    order: Order,
    kind: Kind,
    factor: f64,
    offset: f64,
    /// Physical unit to SI (rad/s or m/s²), 1 for a counter.
    to_si: f64,
    /// Bytes the frame must have.
    needed: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Quantity {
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
    fn new(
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

    /// The raw bits, right-aligned. `data` must have `needed` bytes.
    #[inline]
    fn raw(&self, data: &[u8]) -> u64 {
        let size = self.size;
        let mask = if size == 64 {
            u64::MAX
        } else {
            (1u64 << size) - 1
        };
        let v = match self.order {
            Order::Intel => {
                let first = (self.start / 8) as usize;
                let window = data[first..self.needed]
                    .iter()
                    .rev()
                    .fold(0u128, |v, &b| v << 8 | u128::from(b));
                window >> (self.start % 8)
            }
            Order::Motorola => {
                let msb = (self.start / 8) * 8 + (7 - self.start % 8);
                let first = (msb / 8) as usize;
                let window = data[first..self.needed]
                    .iter()
                    .fold(0u128, |v, &b| v << 8 | u128::from(b));
                let end = msb + size; // linear index one past the LSB
                window >> ((self.needed as u32) * 8 - end)
            }
        };
        v as u64 & mask
    }

    /// The value in the signal's unit: raw as its type, × factor + offset.
    fn physical(&self, data: &[u8]) -> f64 {
        let raw = self.raw(data);
        let value = match self.kind {
            Kind::Unsigned => raw as f64,
            Kind::Signed => {
                let shift = 64 - self.size;
                ((raw << shift) as i64 >> shift) as f64
            }
            Kind::F32 => f64::from(f32::from_bits(raw as u32)),
            Kind::F64 => f64::from_bits(raw),
        };
        value * self.factor + self.offset
    }

    /// The value in SI units.
    fn si(&self, data: &[u8]) -> f64 {
        self.physical(data) * self.to_si
    }

    /// Writes `si` into `data`, quantised and saturated to the signal's range. Bit by bit, on
    /// purpose: a second, independent reading of the layout that the decoder is tested against.
    fn put(&self, data: &mut [u8], si: f64) {
        let value = (si / self.to_si - self.offset) / self.factor;
        let raw = match self.kind {
            Kind::F32 => u64::from((value as f32).to_bits()),
            Kind::F64 => value.to_bits(),
            Kind::Unsigned => {
                let max = 2f64.powi(self.size as i32) - 1.0;
                value.round().clamp(0.0, max) as u64
            }
            Kind::Signed => {
                let half = 2f64.powi(self.size as i32 - 1);
                value.round().clamp(-half, half - 1.0) as i64 as u64
            }
        };
        self.put_raw(data, raw);
    }

    fn put_raw(&self, data: &mut [u8], raw: u64) {
        for i in 0..self.size {
            let bit = (raw >> i) & 1 == 1;
            let (byte, bit_in_byte) = match self.order {
                Order::Intel => ((self.start + i) / 8, (self.start + i) % 8),
                Order::Motorola => {
                    // i counts from the LSB; the LSB sits `size − 1` linear places after the MSB.
                    let msb = (self.start / 8) * 8 + (7 - self.start % 8);
                    let lin = msb + (self.size - 1 - i);
                    (lin / 8, 7 - lin % 8)
                }
            };
            let b = &mut data[byte as usize];
            if bit {
                *b |= 1 << bit_in_byte;
            } else {
                *b &= !(1 << bit_in_byte);
            }
        }
    }
}

/// A mapped message.
#[derive(Clone, Debug, PartialEq)]
struct Msg {
    name: String,
    id: u32,
    extended: bool,
    /// Its DBC size, bytes.
    size: usize,
    /// Bytes a frame must have for the mapped signals.
    needed: usize,
}

impl Msg {
    fn matches(&self, f: &CanFrame) -> bool {
        f.id() == self.id && f.is_extended() == self.extended
    }
}

/// A DBC file and a `[source.can_signals]` mapping, checked and resolved: what both the decoder
/// and the encoder need.
#[derive(Clone, Debug, PartialEq)]
pub struct DbcMapping {
    gyro_msg: Msg,
    accel_msg: Msg,
    gyro: [Field; 3],
    accel: [Field; 3],
    /// The counter in the gyro message, and in the accelerometer message.
    counter: Option<(Field, Field)>,
    period_s: f64,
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

impl DbcMapping {
    /// Parses `dbc_text` and resolves `signals` in it. `rate_hz` is the sample rate to use when
    /// the gyro message has no `GenMsgCycleTime`.
    pub fn new(
        dbc_text: &str,
        signals: &CanSignals,
        rate_hz: Option<f64>,
    ) -> Result<DbcMapping, DbcError> {
        let dbc = Dbc::try_from(dbc_text).map_err(|e| DbcError::Parse(e.to_string()))?;
        let resolve = |key: &'static str, value: &str| -> Result<(&Message, &Signal), DbcError> {
            let (m, sig) = split_name(key, value)?;
            let message = find_message(&dbc, key, &m)?;
            Ok((message, find_signal(key, message, &sig)?))
        };
        let triad =
            |keys: [(&'static str, &String); 3]| -> Result<(&Message, [&Signal; 3]), DbcError> {
                let [x, y, z] = keys.map(|(key, value)| resolve(key, value));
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
            };
        let (gm, gs) = triad([
            ("gyro_x", &signals.gyro_x),
            ("gyro_y", &signals.gyro_y),
            ("gyro_z", &signals.gyro_z),
        ])?;
        let (am, a_s) = triad([
            ("accel_x", &signals.accel_x),
            ("accel_y", &signals.accel_y),
            ("accel_z", &signals.accel_z),
        ])?;

        let gyro_ms = cycle_time_ms(&dbc, gm.id);
        let accel_ms = cycle_time_ms(&dbc, am.id);
        let period_s = match (gyro_ms, accel_ms) {
            (Some(g), Some(a)) if (g - a).abs() > 1e-9 * g => {
                return Err(DbcError::CycleTime {
                    gyro_ms: g,
                    accel_ms: a,
                });
            }
            (Some(ms), _) | (None, Some(ms)) => ms * 1e-3,
            (None, None) => match rate_hz {
                Some(r) if r.is_finite() && r > 0.0 => 1.0 / r,
                _ => {
                    return Err(DbcError::Period {
                        message: gm.name.clone(),
                    });
                }
            },
        };

        const GYRO_KEYS: [&str; 3] = ["gyro_x", "gyro_y", "gyro_z"];
        const ACCEL_KEYS: [&str; 3] = ["accel_x", "accel_y", "accel_z"];
        let field = |key, q, m: &Message, s: &Signal| Field::new(key, q, &dbc, m, s, period_s);
        let gyro = [0, 1, 2].map(|i| field(GYRO_KEYS[i], Quantity::Rate, gm, gs[i]));
        let accel = [0, 1, 2].map(|i| field(ACCEL_KEYS[i], Quantity::Accel, am, a_s[i]));
        let [g0, g1, g2] = gyro;
        let [a0, a1, a2] = accel;
        let gyro = [g0?, g1?, g2?];
        let accel = [a0?, a1?, a2?];

        let counter = match &signals.counter {
            None => None,
            Some(value) => {
                let (m, s) = split_name("counter", value)?;
                let not_in_both = || DbcError::Counter {
                    signal: s.clone(),
                    gyro: gm.name.clone(),
                    accel: am.name.clone(),
                };
                find_message(&dbc, "counter", &m)?;
                if m != gm.name && m != am.name {
                    return Err(not_in_both());
                }
                let in_g = gm.signals.iter().find(|x| x.name == s);
                let in_a = am.signals.iter().find(|x| x.name == s);
                match (in_g, in_a) {
                    (Some(g), Some(a)) => Some((
                        field("counter", Quantity::Counter, gm, g)?,
                        field("counter", Quantity::Counter, am, a)?,
                    )),
                    _ => {
                        // Name the signal as the message that lacks it would.
                        let named = if m == gm.name { gm } else { am };
                        let other = if m == gm.name { am } else { gm };
                        find_signal("counter", named, &s)?;
                        find_signal("counter", other, &s)?;
                        return Err(not_in_both());
                    }
                }
            }
        };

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
            period_s,
        })
    }

    /// The sample period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Gyro and accelerometer signals are in the same message.
    pub fn single_message(&self) -> bool {
        self.gyro_msg == self.accel_msg
    }

    /// Counter bits (the counter wraps at 2^bits), if a counter is mapped.
    pub fn counter_bits(&self) -> Option<u32> {
        self.counter.as_ref().map(|(g, _)| g.size)
    }

    /// The CAN frames the IMU would send for `sample` (gyro message, then accelerometer message;
    /// one frame if they are the same), quantised to the signals' resolution and saturated to
    /// their range. `counter` goes into the counter signal, modulo its range. Messages over 8
    /// bytes become CAN FD frames ([`ENCODE_FD_FLAGS`]), padded to a CAN FD length. Each frame's
    /// time is `sample.time_s`.
    pub fn encode(&self, sample: &Sample, counter: u64) -> Vec<CanFrame> {
        let mut frames = Vec::with_capacity(2);
        let mut one = |msg: &Msg, parts: &[(&[Field; 3], &Vector3<f64>)], cnt: Option<&Field>| {
            let len = if msg.size <= 8 {
                msg.size
            } else {
                CANFD_LENGTHS
                    .iter()
                    .copied()
                    .find(|&l| l >= msg.size)
                    .unwrap_or(64)
            };
            let mut data = [0u8; 64];
            for (fields, v) in parts {
                for (f, x) in fields.iter().zip(v.iter()) {
                    f.put(&mut data, *x);
                }
            }
            if let Some(c) = cnt {
                let mask = if c.size == 64 {
                    u64::MAX
                } else {
                    (1u64 << c.size) - 1
                };
                c.put_raw(&mut data, counter & mask);
            }
            let frame = if msg.size <= 8 {
                CanFrame::new(msg.id, msg.extended, &data[..len], sample.time_s)
            } else {
                CanFrame::new_fd(
                    msg.id,
                    msg.extended,
                    ENCODE_FD_FLAGS,
                    &data[..len],
                    sample.time_s,
                )
            };
            // The mapping was checked: the id fits its format and the length is a valid one.
            if let Ok(f) = frame {
                frames.push(f);
            }
        };
        let cg = self.counter.as_ref().map(|c| &c.0);
        let ca = self.counter.as_ref().map(|c| &c.1);
        if self.single_message() {
            one(
                &self.gyro_msg,
                &[(&self.gyro, &sample.gyro), (&self.accel, &sample.accel)],
                cg,
            );
        } else {
            one(&self.gyro_msg, &[(&self.gyro, &sample.gyro)], cg);
            one(&self.accel_msg, &[(&self.accel, &sample.accel)], ca);
        }
        frames
    }
}

/// One message's worth of a sample, waiting for its partner.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Half {
    values: [f64; 3],
    counter: Option<u64>,
    time_s: f64,
}

/// Decodes CAN frames into [`Sample`]s through a [`DbcMapping`]; see the module doc for the
/// pairing and time rules.
#[derive(Clone, Debug)]
pub struct DbcDecoder {
    map: DbcMapping,
    gyro: Option<Half>,
    accel: Option<Half>,
    counter: Option<Counter>,
    last_slot: Option<u64>,
    /// Samples since the first counter value, gaps included: the clock when a counter is mapped.
    /// Counted here rather than read from the counter, so that time cannot step back when the
    /// learned step shrinks.
    index: u64,
    counts: FrameCounts,
}

impl DbcDecoder {
    /// Parses `dbc_text` and maps `signals` ([`DbcMapping::new`]).
    pub fn new(
        dbc_text: &str,
        signals: &CanSignals,
        rate_hz: Option<f64>,
    ) -> Result<DbcDecoder, DbcError> {
        Ok(DbcDecoder::from_mapping(DbcMapping::new(
            dbc_text, signals, rate_hz,
        )?))
    }

    /// A decoder over an already resolved mapping.
    pub fn from_mapping(map: DbcMapping) -> DbcDecoder {
        let counter = map.counter_bits().map(Counter::learned);
        DbcDecoder {
            map,
            gyro: None,
            accel: None,
            counter,
            last_slot: None,
            index: 0,
            counts: FrameCounts::default(),
        }
    }

    /// The mapping (for its period, or to encode).
    pub fn mapping(&self) -> &DbcMapping {
        &self.map
    }

    /// The counts since this decoder was made.
    pub fn counts(&self) -> FrameCounts {
        self.counts
    }

    /// Ends the stream: a half still waiting for its partner counts as dropped.
    pub fn finish(&mut self) {
        self.counts.dropped += u64::from(self.gyro.take().is_some());
        self.counts.dropped += u64::from(self.accel.take().is_some());
    }

    fn values(fields: &[Field; 3], data: &[u8]) -> [f64; 3] {
        [fields[0].si(data), fields[1].si(data), fields[2].si(data)]
    }

    /// Takes one frame; returns a sample when this frame completes one.
    pub fn push(&mut self, frame: &CanFrame) -> Option<Sample> {
        match frame.kind() {
            CanKind::Error => {
                self.counts.bus_errors += 1;
                return None;
            }
            CanKind::Remote => return None,
            _ => {}
        }
        let is_gyro = self.map.gyro_msg.matches(frame);
        let is_accel = self.map.accel_msg.matches(frame);
        if !is_gyro && !is_accel {
            self.counts.unknown_id += 1;
            return None;
        }
        let msg = if is_gyro {
            &self.map.gyro_msg
        } else {
            &self.map.accel_msg
        };
        let data = frame.data();
        if data.len() < msg.needed {
            self.counts.length += 1;
            return None;
        }
        let counter_field = self
            .map
            .counter
            .as_ref()
            .map(|(g, a)| if is_gyro { g } else { a });
        let counter = counter_field.map(|f| f.raw(data));
        let gyro = is_gyro.then(|| Self::values(&self.map.gyro, data));
        let accel = is_accel.then(|| Self::values(&self.map.accel, data));
        let finite = gyro
            .iter()
            .chain(accel.iter())
            .all(|v| v.iter().all(|x| x.is_finite()));
        if !finite {
            self.counts.parse += 1;
            return None;
        }
        self.counts.good += 1;
        if let (Some(c), Some(counter_state)) = (counter, self.counter.as_mut())
            && self.last_slot != Some(c)
        {
            let missing = counter_state.observe(c).missing;
            self.counts.dropped += missing;
            if self.last_slot.is_some() {
                self.index = self.index.saturating_add(1 + missing);
            }
            self.last_slot = Some(c);
        }
        let time_s = frame.time_s();
        if let (Some(g), Some(a)) = (gyro, accel) {
            return Some(self.sample(g, a, counter, time_s));
        }
        let half = Half {
            values: gyro.or(accel).unwrap_or_default(),
            counter,
            time_s,
        };
        let window = PAIR_WINDOW_PERIODS * self.map.period_s;
        let partners = |other: &Half| match (other.counter, half.counter) {
            (Some(a), Some(b)) => a == b,
            _ => (other.time_s - half.time_s).abs() <= window,
        };
        let (own, other) = if is_gyro {
            (&mut self.gyro, &mut self.accel)
        } else {
            (&mut self.accel, &mut self.gyro)
        };
        match other.take() {
            Some(o) if partners(&o) => {
                self.counts.dropped += u64::from(own.take().is_some());
                let (g, a) = if is_gyro {
                    (half.values, o.values)
                } else {
                    (o.values, half.values)
                };
                Some(self.sample(g, a, counter, time_s))
            }
            stale => {
                self.counts.dropped += u64::from(stale.is_some());
                self.counts.dropped += u64::from(own.replace(half).is_some());
                None
            }
        }
    }

    fn sample(&self, g: [f64; 3], a: [f64; 3], counter: Option<u64>, frame_time: f64) -> Sample {
        let time_s = match &self.counter {
            Some(_) => self.index as f64 * self.map.period_s,
            None => frame_time,
        };
        let mut s = Sample::new(
            time_s,
            self.map.period_s,
            Vector3::from(g),
            Vector3::from(a),
        );
        s.sequence = counter.map(|c| c as u32);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A test DBC: a standard-id gyro message with Intel, Motorola-crossing-bytes and offset
    /// signals in °/s; an extended-id CAN FD accelerometer message with float signals; a 4-bit
    /// counter in both; a 10 ms cycle time.
    const TEST_DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: IMU

BO_ 256 GYRO: 8 IMU
 SG_ GX : 0|16@1- (0.001,0) [-32.768|32.767] "deg/s" Vector__XXX
 SG_ GY : 23|16@0- (0.001,0) [-32.768|32.767] "deg/s" Vector__XXX
 SG_ GZ : 32|16@1+ (0.001,-32) [-32|33.535] "deg/s" Vector__XXX
 SG_ CNT : 48|4@1+ (1,0) [0|15] "" Vector__XXX

BO_ 2147483904 ACCEL: 16 IMU
 SG_ AX : 0|32@1- (1,0) [-100|100] "m/s2" Vector__XXX
 SG_ AY : 32|32@1- (1,0) [-100|100] "m/s2" Vector__XXX
 SG_ AZ : 64|32@1- (1,0) [-10|10] "g" Vector__XXX
 SG_ CNT : 96|4@1+ (1,0) [0|15] "" Vector__XXX

BO_ 512 OTHER: 8 IMU
 SG_ M : 11|12@0+ (1,0) [0|4095] "" Vector__XXX
 SG_ I : 8|12@1+ (1,0) [0|4095] "" Vector__XXX
 SG_ S : 7|8@0- (1,0) [-128|127] "" Vector__XXX
 SG_ F : 39|32@0- (1,0) [0|0] "deg/s" Vector__XXX
 SG_ BAD : 0|8@1+ (1,0) [0|0] "furlong/fortnight" Vector__XXX

BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_DEF_DEF_ "GenMsgCycleTime" 0;
BA_ "GenMsgCycleTime" BO_ 256 10;
BA_ "GenMsgCycleTime" BO_ 2147483904 10;

SIG_VALTYPE_ 2147483904 AX : 1;
SIG_VALTYPE_ 2147483904 AY : 1;
SIG_VALTYPE_ 2147483904 AZ : 1;
SIG_VALTYPE_ 512 F : 1;
"#;

    fn test_signals(counter: bool) -> CanSignals {
        CanSignals {
            gyro_x: "GYRO.GX".into(),
            gyro_y: "GYRO.GY".into(),
            gyro_z: "GYRO.GZ".into(),
            accel_x: "ACCEL.AX".into(),
            accel_y: "ACCEL.AY".into(),
            accel_z: "ACCEL.AZ".into(),
            counter: counter.then(|| "GYRO.CNT".into()),
        }
    }

    fn field_as(msg: &str, sig: &str, q: Quantity) -> Field {
        let dbc = Dbc::try_from(TEST_DBC).unwrap();
        let m = dbc.messages.iter().find(|m| m.name == msg).unwrap();
        let s = m.signals.iter().find(|s| s.name == sig).unwrap();
        Field::new("test", q, &dbc, m, s, 0.01).unwrap()
    }

    fn field(msg: &str, sig: &str) -> Field {
        field_as(msg, sig, Quantity::Counter)
    }

    #[test]
    fn intel_signal_hand_computed() {
        // I : 8|12@1+ — bits 8..19: all of byte 1, low nibble of byte 2. 0x234 = 564.
        let f = field("OTHER", "I");
        let data = [0xFF, 0x34, 0xF2, 0, 0, 0, 0, 0];
        assert_eq!(f.raw(&data), 0x234);
        assert_eq!(f.physical(&data), 564.0);
    }

    #[test]
    fn motorola_signal_crossing_bytes_hand_computed() {
        // M : 11|12@0+ — MSB is bit 11 = byte 1 bit 3; then byte 1 bits 2..0 and byte 2 bits
        // 7..0. Byte 1 = 0xFA (low nibble A), byte 2 = 0xBC → 0xABC = 2748.
        let f = field("OTHER", "M");
        let data = [0x00, 0xFA, 0xBC, 0x00, 0, 0, 0, 0];
        assert_eq!(f.raw(&data), 0xABC);
        assert_eq!(f.needed, 3);
        // The encoder, bit by bit, writes the same bits back and leaves the others alone.
        let mut out = [0x00, 0xF0, 0x00, 0x00, 0, 0, 0, 0];
        f.put_raw(&mut out, 0xABC);
        assert_eq!(out[..3], [0x00, 0xFA, 0xBC]);
    }

    #[test]
    fn signed_signals_hand_computed() {
        // GX : 0|16@1- (0.001,0): 0xFFFE = −2 → −0.002 °/s.
        let f = field("GYRO", "GX");
        assert_eq!(f.physical(&[0xFE, 0xFF, 0, 0, 0, 0, 0, 0]), -0.002);
        // S : 7|8@0-: byte 0 = 0x80 → −128.
        let s = field("OTHER", "S");
        assert_eq!(s.physical(&[0x80, 0, 0, 0, 0, 0, 0, 0]), -128.0);
        // GY : 23|16@0- (Motorola, bytes 2–3 big-endian): FE 0C = −500 → −0.5 °/s.
        let gy = field("GYRO", "GY");
        assert_eq!(gy.physical(&[0, 0, 0xFE, 0x0C, 0, 0, 0, 0]), -0.5);
        // GZ : 32|16@1+ (0.001,−32): 0x7D00 = 32000 → 0.
        let gz = field("GYRO", "GZ");
        assert_eq!(gz.physical(&[0, 0, 0, 0, 0x00, 0x7D, 0, 0]), 0.0);
    }

    #[test]
    fn float_signals_hand_computed() {
        // AZ : 64|32@1- with SIG_VALTYPE_ 1: IEEE 754 single, little-endian: 1.0 = 00 00 80 3F.
        let f = field_as("ACCEL", "AZ", Quantity::Accel);
        let mut data = [0u8; 16];
        data[8..12].copy_from_slice(&[0x00, 0x00, 0x80, 0x3F]);
        assert_eq!(f.physical(&data), 1.0);
        // F : 39|32@0- float, Motorola, bytes 4–7 big-endian: −2.5 = C0 20 00 00.
        let f = field_as("OTHER", "F", Quantity::Rate);
        assert_eq!(f.physical(&[0, 0, 0, 0, 0xC0, 0x20, 0x00, 0x00]), -2.5);
    }

    /// The gyro frame and the accelerometer frame of one sample, by hand:
    /// GX = 1000 → 1 °/s, GY = −500 → −0.5 °/s, GZ = 32000 − 32000 → 0, counter 5;
    /// AX = AY = 0.0, AZ = 1.0 g (float), counter 5; accelerometer on extended id 0x100.
    fn hand_frames(t: f64) -> (CanFrame, CanFrame) {
        let g = CanFrame::new(
            0x100,
            false,
            &[0xE8, 0x03, 0xFE, 0x0C, 0x00, 0x7D, 0x05, 0x00],
            t,
        )
        .unwrap();
        let mut a = [0u8; 16];
        a[8..12].copy_from_slice(&1.0f32.to_le_bytes());
        a[12] = 0x05;
        let a = CanFrame::new_fd(0x100, true, 5, &a, t + 1e-4).unwrap();
        (g, a)
    }

    #[test]
    fn hand_computed_frames_decode_exactly() {
        for counter in [false, true] {
            let mut d = DbcDecoder::new(TEST_DBC, &test_signals(counter), None).unwrap();
            assert_eq!(d.mapping().period_s(), 0.01);
            let (g, a) = hand_frames(100.0);
            assert_eq!(d.push(&g), None);
            let s = d.push(&a).expect("a sample");
            let expect_g = Vector3::new(1.0 * DEG, -0.5 * DEG, 0.0);
            let expect_a = Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
            assert!((s.gyro - expect_g).norm() < 1e-15, "{:?}", s.gyro);
            assert!((s.accel - expect_a).norm() < 1e-15, "{:?}", s.accel);
            assert_eq!(s.dt_s, 0.01);
            if counter {
                assert_eq!(s.sequence, Some(5));
                assert_eq!(s.time_s, 0.0);
            } else {
                assert_eq!(s.time_s, 100.0 + 1e-4);
            }
            // The standard id 0x100 is the gyro message; the same number extended is the
            // accelerometer; an unknown id is ignored and counted.
            let unknown = CanFrame::new(0x101, false, &[0; 8], 0.0).unwrap();
            assert_eq!(d.push(&unknown), None);
            let c = d.counts();
            assert_eq!((c.good, c.unknown_id, c.dropped), (2, 1, 0));
        }
    }

    #[test]
    fn counter_pairs_and_counts_lost_partners() {
        let map = DbcMapping::new(TEST_DBC, &test_signals(true), None).unwrap();
        let mut d = DbcDecoder::from_mapping(map.clone());
        let mut n = 0;
        for c in 0..40u64 {
            let s = Sample::new(
                0.0,
                0.01,
                Vector3::new(0.01, 0.0, 0.0),
                Vector3::new(0.0, 0.0, 9.8),
            );
            let frames = map.encode(&s, c);
            assert_eq!(frames.len(), 2);
            // Sample 5 loses its accelerometer, 9 its gyro, 20 and 21 both.
            for (i, f) in frames.iter().enumerate() {
                let lost = (c == 5 && i == 1) || (c == 9 && i == 0) || c == 20 || c == 21;
                if !lost && d.push(f).is_some() {
                    n += 1;
                }
            }
        }
        assert_eq!(n, 36);
        assert_eq!(d.counts().dropped, 4);
    }

    #[test]
    fn counter_time_increases_while_the_step_is_learned() {
        let map = DbcMapping::new(TEST_DBC, &test_signals(true), None).unwrap();
        let mut d = DbcDecoder::from_mapping(map.clone());
        let s = Sample::new(0.0, 0.01, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
        // A 4-bit counter stepping by 2, first seen after a gap; then counter 12 is lost.
        let mut times = Vec::new();
        for c in [4u64, 8, 10, 14, 0, 2] {
            times.extend(
                map.encode(&s, c)
                    .iter()
                    .filter_map(|f| d.push(f))
                    .map(|x| x.time_s),
            );
        }
        assert_eq!(times.len(), 6);
        assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
        assert!((times[3] - times[2] - 0.02).abs() < 1e-12, "{times:?}");
        assert_eq!(d.counts().dropped, 1);
    }

    #[test]
    fn time_pairing_counts_lost_partners_and_does_not_shift() {
        let map = DbcMapping::new(TEST_DBC, &test_signals(false), None).unwrap();
        let mut d = DbcDecoder::from_mapping(map.clone());
        let mut out = Vec::new();
        for k in 0..20u32 {
            let t = f64::from(k) * 0.01;
            let s = Sample::new(
                t,
                0.01,
                Vector3::new(f64::from(k) * 1e-3, 0.0, 0.0),
                Vector3::new(0.0, 0.0, 9.8),
            );
            for (i, f) in map.encode(&s, 0).into_iter().enumerate() {
                if (k == 3 && i == 0) || (k == 7 && i == 1) {
                    continue;
                }
                if let Some(x) = d.push(&f.with_time(t + i as f64 * 2e-4)) {
                    out.push(x);
                }
            }
        }
        assert_eq!(out.len(), 18);
        assert_eq!(d.counts().dropped, 2);
        // No sample pairs halves of two different samples.
        for s in &out {
            let k = (s.time_s / 0.01).round();
            assert!((s.gyro.x - k * 1e-3).abs() < 1e-4, "{s:?}");
        }
    }

    #[test]
    fn errors_name_the_key() {
        let mut s = test_signals(false);
        s.gyro_y = "GYRO.NOPE".into();
        assert_eq!(
            DbcMapping::new(TEST_DBC, &s, None).unwrap_err(),
            DbcError::NoSignal {
                key: "gyro_y",
                message: "GYRO".into(),
                signal: "NOPE".into()
            }
        );
        s.gyro_y = "NOPE.GY".into();
        assert!(matches!(
            DbcMapping::new(TEST_DBC, &s, None),
            Err(DbcError::NoMessage { key: "gyro_y", .. })
        ));
        s.gyro_y = "GY".into();
        assert!(matches!(
            DbcMapping::new(TEST_DBC, &s, None),
            Err(DbcError::Name { key: "gyro_y", .. })
        ));
        s.gyro_y = "OTHER.F".into();
        assert!(matches!(
            DbcMapping::new(TEST_DBC, &s, None),
            Err(DbcError::Split { key: "gyro_y", .. })
        ));
        let mut s = test_signals(false);
        s.gyro_x = "OTHER.BAD".into();
        s.gyro_y = "OTHER.BAD".into();
        s.gyro_z = "OTHER.BAD".into();
        let e = DbcMapping::new(TEST_DBC, &s, Some(100.0)).unwrap_err();
        assert!(
            e.to_string().contains("gyro_x") && e.to_string().contains("furlong"),
            "{e}"
        );
        let mut s = test_signals(false);
        s.accel_x = "GYRO.GX".into();
        s.accel_y = "GYRO.GY".into();
        s.accel_z = "GYRO.GZ".into();
        assert!(matches!(
            DbcMapping::new(TEST_DBC, &s, None),
            Err(DbcError::Unit { key: "accel_x", .. })
        ));
        let mut s = test_signals(true);
        s.counter = Some("OTHER.M".into());
        assert!(matches!(
            DbcMapping::new(TEST_DBC, &s, None),
            Err(DbcError::Counter { .. })
        ));
        s.counter = Some("GYRO.GX".into());
        assert!(matches!(
            DbcMapping::new(TEST_DBC, &s, None),
            Err(DbcError::NoSignal { key: "counter", .. })
        ));
        assert!(matches!(
            DbcMapping::new("BO_ nonsense", &s, None),
            Err(DbcError::Parse(_))
        ));
    }

    #[test]
    fn period_from_rate_when_the_dbc_has_none() {
        let no_cycle = TEST_DBC.replace("BA_ \"GenMsgCycleTime\"", "BA_ \"Other\"");
        let e = DbcMapping::new(&no_cycle, &test_signals(false), None).unwrap_err();
        assert!(matches!(e, DbcError::Period { .. }), "{e}");
        let m = DbcMapping::new(&no_cycle, &test_signals(false), Some(200.0)).unwrap();
        assert_eq!(m.period_s(), 0.005);
        let m = DbcMapping::new(TEST_DBC, &test_signals(false), Some(200.0)).unwrap();
        assert_eq!(m.period_s(), 0.01, "the DBC's cycle time wins");
    }

    #[test]
    fn short_frames_and_non_finite_floats_are_counted() {
        let mut d = DbcDecoder::new(TEST_DBC, &test_signals(false), None).unwrap();
        assert_eq!(
            d.push(&CanFrame::new(0x100, false, &[0; 4], 0.0).unwrap()),
            None
        );
        let mut a = [0u8; 16];
        a[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(
            d.push(&CanFrame::new_fd(0x100, true, 5, &a, 0.0).unwrap()),
            None
        );
        assert_eq!(
            d.push(&CanFrame::new_remote(0x100, false, 8, 0.0).unwrap()),
            None
        );
        let c = d.counts();
        assert_eq!((c.length, c.parse, c.good, c.unknown_id), (1, 1, 0, 0));
    }

    /// `config/imu.dbc`, the shipped example: loads with the default mapping, resolves Earth rate
    /// (one count ≤ 0.01 °/h), carries a counter and a cycle time, and round-trips.
    #[test]
    fn error_frames_are_counted_as_bus_errors() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/imu.dbc"))
            .unwrap();
        let mut d = DbcDecoder::new(&text, &CanSignals::default(), None).unwrap();
        let err = CanFrame::new_error(0x004, &[0, 0x10, 0, 0, 0, 0, 0, 0], 1.0).unwrap();
        assert_eq!(d.push(&err), None);
        assert_eq!(d.counts().bus_errors, 1);
        assert_eq!(d.counts().bad(), 1);
        assert_eq!(d.counts().good, 0);
    }

    #[test]
    fn shipped_example_dbc() {
        let text = include_str!("../../config/imu.dbc");
        let signals = CanSignals {
            counter: Some("IMU_RATE.COUNTER".into()),
            ..CanSignals::default()
        };
        let map = DbcMapping::new(text, &signals, None).unwrap();
        assert_eq!(map.period_s(), 0.005);
        assert_eq!(map.counter_bits(), Some(8));
        for f in &map.gyro {
            let deg_h_per_count = f.factor * f.to_si / (DEG / 3600.0);
            assert!(deg_h_per_count <= 0.01, "{deg_h_per_count} °/h per count");
        }
        for f in &map.accel {
            assert!(f.factor * f.to_si <= 1e-6, "accelerometer resolution");
        }
        let earth = 7.292_115e-5;
        let s = Sample::new(
            0.0,
            0.005,
            Vector3::new(earth, -earth / 2.0, 0.3),
            Vector3::new(0.01, -0.02, 9.81),
        );
        let mut d = DbcDecoder::from_mapping(map.clone());
        let frames = map.encode(&s, 7);
        assert_eq!(frames.len(), 2);
        assert!(
            frames
                .iter()
                .all(|f| matches!(f.kind(), CanKind::Fd { .. }))
        );
        let out: Vec<Sample> = frames.iter().filter_map(|f| d.push(f)).collect();
        assert_eq!(out.len(), 1);
        let max_err = 0.01 * DEG / 3600.0;
        for i in 0..3 {
            assert!((out[0].gyro[i] - s.gyro[i]).abs() <= max_err);
            assert!((out[0].accel[i] - s.accel[i]).abs() <= 1e-6);
        }
        // Default mapping (no counter) works too.
        assert!(DbcMapping::new(text, &CanSignals::default(), None).is_ok());
    }

    #[test]
    fn can_signals_parse_with_the_config_spellings() {
        // What --check-config prints must read back the same.
        let d = CanSignals::default();
        assert_eq!(
            toml::from_str::<CanSignals>(&toml::to_string(&d).unwrap()).unwrap(),
            d
        );
        let s: CanSignals = toml::from_str("gyro_x = \"A.B\"\ncounter = \"A.C\"").unwrap();
        assert_eq!(s.gyro_x, "A.B");
        assert_eq!(s.gyro_y, DEFAULT_GYRO_Y);
        assert_eq!(s.counter.as_deref(), Some("A.C"));
        assert_eq!(
            toml::from_str::<CanSignals>("").unwrap(),
            CanSignals::default()
        );
        assert!(toml::from_str::<CanSignals>("gyro_w = \"A.B\"").is_err());
    }

    fn arb_layout() -> impl Strategy<Value = (u32, u32, bool, bool)> {
        // (start, size, motorola, signed) that fit 8 bytes.
        (1u32..=64, any::<bool>(), any::<bool>()).prop_flat_map(|(size, motorola, signed)| {
            let starts: Vec<u32> = (0..64)
                .filter(|&s| {
                    let last = if motorola {
                        (s / 8) * 8 + (7 - s % 8) + size - 1
                    } else {
                        s + size - 1
                    };
                    last < 64
                })
                .collect();
            (
                proptest::sample::select(starts),
                Just(size),
                Just(motorola),
                Just(signed),
            )
        })
    }

    proptest! {
        /// put (bit by bit) and raw (by windows) agree for every layout, and leave other bits.
        #[test]
        fn extraction_inverts_insertion((start, size, motorola, signed) in arb_layout(), raw in any::<u64>(), noise in any::<[u8; 8]>()) {
            let f = Field {
                start, size,
                order: if motorola { Order::Motorola } else { Order::Intel },
                kind: if signed { Kind::Signed } else { Kind::Unsigned },
                factor: 1.0, offset: 0.0, to_si: 1.0,
                needed: 8,
            };
            let mask = if size == 64 { u64::MAX } else { (1 << size) - 1 };
            let mut data = noise;
            f.put_raw(&mut data, raw & mask);
            prop_assert_eq!(f.raw(&data), raw & mask);
            // Writing zero and then the value back gives the same bytes: only the signal's bits move.
            let mut again = data;
            f.put_raw(&mut again, 0);
            f.put_raw(&mut again, raw & mask);
            prop_assert_eq!(again, data);
        }

        #[test]
        fn round_trip(g in proptest::array::uniform3(-30.0f64..30.0), a in proptest::array::uniform3(-50.0f64..50.0), c in any::<u64>()) {
            let map = DbcMapping::new(TEST_DBC, &test_signals(true), None).unwrap();
            let s = Sample::new(0.0, 0.01, Vector3::from(g.map(|x| x * DEG)), Vector3::from(a));
            let mut d = DbcDecoder::from_mapping(map.clone());
            let out: Vec<Sample> = map.encode(&s, c).iter().filter_map(|f| d.push(f)).collect();
            prop_assert_eq!(out.len(), 1);
            for i in 0..3 {
                prop_assert!((out[0].gyro[i] - s.gyro[i]).abs() <= 0.0005 * DEG + 1e-15);
                prop_assert!((out[0].accel[i] - s.accel[i]).abs() <= 1e-5 * s.accel[i].abs().max(1.0));
            }
            prop_assert_eq!(out[0].sequence, Some((c % 16) as u32));
        }

        #[test]
        fn arbitrary_frames_never_panic(id in 0u32..0x800, ext in any::<bool>(), fd in any::<bool>(), data in proptest::collection::vec(any::<u8>(), 0..=64), t in -1e9f64..1e9) {
            let mut d = DbcDecoder::new(TEST_DBC, &test_signals(true), None).unwrap();
            let id = if id > 0x200 { 0x100 } else { id };
            let frame = if fd {
                let len = CANFD_LENGTHS.iter().copied().filter(|&l| l <= data.len()).max().unwrap_or(0);
                CanFrame::new_fd(id, ext, 0, &data[..len], t).unwrap()
            } else {
                CanFrame::new(id, ext, &data[..data.len().min(8)], t).unwrap()
            };
            for _ in 0..3 {
                let _ = d.push(&frame);
            }
        }
    }
}
