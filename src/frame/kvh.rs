//! KVH 1750 / 1775 fibre-optic IMU, RS-422 binary output (protocols.md § KVH).
//!
//! Sources: KVH 1775 IMU technical manual (56-0298 rev. B, §5), the TRECVT/ros_kvh1750 driver
//! (`types.h`, `test/utest.cpp`, whose real frames are the golden tests here) and
//! UniStuttgart-INS/INSTINCT (`src/util/Vendor/KVH/`). All multi-byte fields are big-endian.
//!
//! Format A (normal), header `FE 81 FF 55`, 36 bytes:
//!
//! ```text
//!  0      4        8        12       16       20       24       28  29  30    32       36
//!  +------+--------+--------+--------+--------+--------+--------+---+---+-----+--------+
//!  |header| rot X  | rot Y  | rot Z  | acc X  | acc Y  | acc Z  |sta|seq|temp | CRC-32 |
//!  +------+--------+--------+--------+--------+--------+--------+---+---+-----+--------+
//!           f32      f32      f32      f32      f32      f32     u8  u8  i16   over 0..32
//! ```
//!
//! Format B (timestamp), header `FE 81 FF 56`, 40 bytes: a u32 µs timestamp at 28–31, then
//! status 32, sequence 33, temperature 34–35, CRC 36–39 (over 0–35).
//!
//! Format C (rotating aux), header `FE 81 FF 57`, 38 bytes: at 28–31 an f32 that rotates with
//! `sequence % 4` (0 temperature, 1–3 magnetometer X/Y/Z), then status 32, sequence 33,
//! CRC 34–37 (over 0–33).
//!
//! Extended BIT messages, headers `FE 81 00 AA` (6 result bytes, 11 in all) and `FE 81 00 AB`
//! (8 result bytes, 13 in all), end in a one-byte checksum: the sum modulo 256 of every byte
//! before it, header included.
//!
//! ```text
//!  0      4                      10  (or 12)
//!  +------+----------------------+---+
//!  |header| test results, 1=pass |sum|
//!  +------+----------------------+---+
//! ```
//!
//! The status byte: bits 0–2 gyro X/Y/Z valid, bits 4–6 accelerometer X/Y/Z valid, bits 3 and 7
//! always 0 (manual table 5-8). The sequence number counts 0 … 127 and wraps.
//!
//! Units are device settings that the frame does not carry ([`KvhSettings`], config
//! `[source.kvh1750]`). Acceleration is "+1 g on the axis pointing up", i.e. specific force,
//! which is what [`Sample::accel`] holds: no sign flip.

use std::io;

use bytes::{Buf, BytesMut};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use tokio_util::codec::Decoder;

use super::counter::Counter;
use super::counts::FrameCounts;
use super::crc::CRC32_MPEG2;
use super::resync::{self, FrameCodec, Start};
use super::settings::{SettingsError, check_rate};
use super::units::{DEG, STANDARD_GRAVITY_M_S2};
use crate::sample::{DeviceStatus, Record, Sample};

/// First byte of every KVH header; the decoder resynchronises on it.
pub const SYNC: u8 = 0xFE;
/// Format A header (protocols.md; manual table 5-2).
pub const HEADER_FORMAT_A: [u8; 4] = [0xFE, 0x81, 0xFF, 0x55];
/// Format B header.
pub const HEADER_FORMAT_B: [u8; 4] = [0xFE, 0x81, 0xFF, 0x56];
/// Format C header.
pub const HEADER_FORMAT_C: [u8; 4] = [0xFE, 0x81, 0xFF, 0x57];
/// Extended BIT (`?bit`) header.
pub const HEADER_BIT: [u8; 4] = [0xFE, 0x81, 0x00, 0xAA];
/// Extended BIT 2 (`?bit,2`) header.
pub const HEADER_BIT2: [u8; 4] = [0xFE, 0x81, 0x00, 0xAB];
/// Format A length, bytes.
pub const LEN_FORMAT_A: usize = 36;
/// Offset of a Format A frame's sequence number (after its status byte).
pub(crate) const SEQUENCE_AT_A: usize = 29;
/// Format B length, bytes.
pub const LEN_FORMAT_B: usize = 40;
/// Format C length, bytes.
pub const LEN_FORMAT_C: usize = 38;
/// Extended BIT length, bytes (4 header + 6 results + 1 checksum).
pub const LEN_BIT: usize = 11;
/// Extended BIT 2 length, bytes (4 header + 8 results + 1 checksum).
pub const LEN_BIT2: usize = 13;
/// The longest KVH message: the decoder never waits for more than this after a header.
pub const MAX_FRAME_LEN: usize = LEN_FORMAT_B;
/// Sequence numbers count 0 … 127 (manual table 5-2).
pub const SEQUENCE_MODULUS: u32 = 128;
/// The status byte with every channel valid.
pub const STATUS_ALL_VALID: u8 = 0x77;
/// A BIT result byte with every test passed (bit 7 is always 0).
pub const BIT_ALL_PASS: u8 = 0x7F;
/// Temperature written by [`encode`] (the `Sample` carries none), °C.
pub const ENCODE_TEMPERATURE_C: i16 = 25;

/// The device status of every status byte: bits 0–2 gyro X/Y/Z valid, bits 4–6 accelerometer
/// X/Y/Z valid (manual table 5-8). A table, because one 12-byte copy is cheaper than six bit
/// tests on the hot path.
static STATUS: [DeviceStatus; 256] = {
    let mut table = [DeviceStatus::OK; 256];
    let mut i = 0;
    while i < 256 {
        let s = i as u8;
        table[i] = DeviceStatus {
            gyro_valid: [s & 0x01 != 0, s & 0x02 != 0, s & 0x04 != 0],
            accel_valid: [s & 0x10 != 0, s & 0x20 != 0, s & 0x40 != 0],
            raw: s as u32,
        };
        i += 1;
    }
    table
};

const HEADERS: [[u8; 4]; 5] = [
    HEADER_FORMAT_A,
    HEADER_FORMAT_B,
    HEADER_FORMAT_C,
    HEADER_BIT,
    HEADER_BIT2,
];

/// Default `rotation`: delta angles in radians, the KVH factory setting.
pub const DEFAULT_ROTATION: KvhRotation = KvhRotation::DeltaRad;
/// Default `acceleration`: g.
pub const DEFAULT_ACCELERATION: KvhAcceleration = KvhAcceleration::G;
/// Default `rate_hz`: 1000 samples/s (the most 921600 baud carries).
pub const DEFAULT_RATE_HZ: f64 = 1000.0;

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

/// The device's output settings, config `[source.kvh1750]` (interface §2).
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
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_rate("rate_hz", self.rate_hz)
    }

    /// Factor from the rotation field to rad/s.
    fn gyro_scale(&self) -> f64 {
        match self.rotation {
            KvhRotation::DeltaRad => self.rate_hz,
            KvhRotation::DeltaDeg => self.rate_hz * DEG,
            KvhRotation::RateRadS => 1.0,
            KvhRotation::RateDegS => DEG,
        }
    }

    /// Factor from the acceleration field to m/s².
    fn accel_scale(&self) -> f64 {
        match self.acceleration {
            KvhAcceleration::G => STANDARD_GRAVITY_M_S2,
            KvhAcceleration::DeltaMS => self.rate_hz,
        }
    }
}

/// The three IMU message formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KvhFormat {
    /// Format A, the default: no timestamp.
    A,
    /// Format B: with a µs timestamp.
    B,
    /// Format C: with the rotating temperature / magnetometer field.
    C,
}

impl KvhFormat {
    /// Every format, for tests and tools.
    pub const ALL: [KvhFormat; 3] = [KvhFormat::A, KvhFormat::B, KvhFormat::C];

    /// The 4-byte header.
    pub fn header(self) -> [u8; 4] {
        match self {
            KvhFormat::A => HEADER_FORMAT_A,
            KvhFormat::B => HEADER_FORMAT_B,
            KvhFormat::C => HEADER_FORMAT_C,
        }
    }

    /// The whole frame's length, bytes.
    pub fn frame_len(self) -> usize {
        match self {
            KvhFormat::A => LEN_FORMAT_A,
            KvhFormat::B => LEN_FORMAT_B,
            KvhFormat::C => LEN_FORMAT_C,
        }
    }

    /// Offset of the status byte (the sequence number follows it).
    fn status_at(self) -> usize {
        match self {
            KvhFormat::A => SEQUENCE_AT_A - 1,
            KvhFormat::B | KvhFormat::C => 32,
        }
    }
}

/// The two extended BIT messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BitMessage {
    /// `?bit`, header `FE 81 00 AA`, 6 result bytes.
    Bit,
    /// `?bit,2`, header `FE 81 00 AB`, 8 result bytes (adds magnetometer and board tests).
    Bit2,
}

impl BitMessage {
    /// The 4-byte header.
    pub fn header(self) -> [u8; 4] {
        match self {
            BitMessage::Bit => HEADER_BIT,
            BitMessage::Bit2 => HEADER_BIT2,
        }
    }

    /// The whole message's length, bytes.
    pub fn frame_len(self) -> usize {
        match self {
            BitMessage::Bit => LEN_BIT,
            BitMessage::Bit2 => LEN_BIT2,
        }
    }

    /// Result bytes between header and checksum: 6 or 8.
    pub fn result_len(self) -> usize {
        self.frame_len() - 5
    }
}

/// A built-in-test report. The KVH 1750/1775 sends one at power-on and on request (`?bit`,
/// `?bit,2`): a bit per test, 1 = pass (KVH 1775 technical manual 56-0298 rev. B, §5.3,
/// tables 5-11 to 5-20).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BitReport {
    /// Every test passed: each result byte has bits 0–6 set (`0x7F`; bit 7 is always 0 so that
    /// no byte can look like a header).
    pub ok: bool,
    /// Which BIT message this was.
    pub message: BitMessage,
    /// The result bytes, zero-padded to 8.
    results: [u8; 8],
}

impl BitReport {
    /// A report from the test-result bytes (at most 8 are kept).
    pub fn new(message: BitMessage, results: &[u8]) -> BitReport {
        let mut r = [0u8; 8];
        let n = results.len().min(8).min(message.result_len());
        r[..n].copy_from_slice(&results[..n]);
        BitReport {
            ok: r[..message.result_len()]
                .iter()
                .all(|&b| b & BIT_ALL_PASS == BIT_ALL_PASS),
            message,
            results: r,
        }
    }

    /// The test-result bytes as sent (6 for `?bit`, 8 for `?bit,2`), without header and checksum.
    pub fn results(&self) -> &[u8] {
        &self.results[..self.message.result_len()]
    }

    /// The numbers of the tests that failed, as the manual numbers them (byte × 8 + bit).
    pub fn failed_tests(&self) -> impl Iterator<Item = usize> + '_ {
        self.results().iter().enumerate().flat_map(|(i, &byte)| {
            (0..7)
                .filter(move |bit| byte & (1 << bit) == 0)
                .map(move |bit| i * 8 + bit)
        })
    }
}

/// One IMU frame, as sent: raw values in the device's units, CRC checked.
///
/// ```text
///        0     4            16           28        32    34    36    38    40
/// A:     |head | rot XYZ    | acc XYZ    |st sq tmp|CRC  |
/// B:     |head | rot XYZ    | acc XYZ    |time µs  |st sq|tmp  |CRC        |
/// C:     |head | rot XYZ    | acc XYZ    |aux f32  |st sq|CRC        |
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KvhFrame {
    /// Which format.
    pub format: KvhFormat,
    /// Rotation X, Y, Z (rad or °, delta or rate: [`KvhSettings::rotation`]).
    pub rotation: [f32; 3],
    /// Acceleration X, Y, Z (g or delta m/s: [`KvhSettings::acceleration`]).
    pub acceleration: [f32; 3],
    /// Status byte (bits 0–2 gyro valid, 4–6 accelerometer valid).
    pub status: u8,
    /// Sequence number, 0 … 127.
    pub sequence: u8,
    /// Temperature (°C unless set otherwise), Formats A and B.
    pub temperature: Option<i16>,
    /// Timestamp, µs, Format B.
    pub timestamp_us: Option<u32>,
    /// The rotating field of Format C: temperature if `sequence % 4 == 0`, else magnetometer
    /// X/Y/Z.
    pub aux: Option<f32>,
    /// The CRC as sent (and verified).
    pub crc: u32,
}

/// One KVH message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KvhMessage {
    /// An IMU frame.
    Imu(KvhFrame),
    /// An extended BIT report.
    Bit(BitReport),
}

impl KvhMessage {
    /// Its length on the wire, bytes.
    pub fn frame_len(&self) -> usize {
        match self {
            KvhMessage::Imu(f) => f.format.frame_len(),
            KvhMessage::Bit(b) => b.message.frame_len(),
        }
    }
}

/// Why bytes are not a KVH message.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KvhError {
    /// The bytes so far are a header, or a prefix of one, but the message is not complete.
    #[error("incomplete: need {needed} bytes, have {available}")]
    Incomplete {
        /// Bytes the message needs.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// No known header at the start.
    #[error("no KVH header at the start")]
    NoHeader,
    /// An IMU frame whose CRC-32 does not match.
    #[error("CRC mismatch: computed {computed:#010x}, frame says {found:#010x}")]
    Crc {
        /// CRC of the covered bytes.
        computed: u32,
        /// CRC in the frame.
        found: u32,
    },
    /// A BIT message whose checksum does not match.
    #[error("BIT checksum mismatch: computed {computed:#04x}, message says {found:#04x}")]
    Checksum {
        /// Sum of the covered bytes, mod 256.
        computed: u8,
        /// Checksum in the message.
        found: u8,
    },
    /// A sequence number over 127 in a frame whose CRC passed.
    #[error("sequence number {0} is over 127")]
    Sequence(u8),
    /// A rotation or acceleration that is NaN or infinite, in a frame whose CRC passed.
    #[error("non-finite rotation or acceleration")]
    NonFinite,
}

#[inline(always)]
fn be_f32(b: &[u8], at: usize) -> f32 {
    f32::from_bits(be_u32(b, at))
}

#[inline(always)]
fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// Checks one IMU frame of `format` in exactly `frame` (`format.frame_len()` bytes): the CRC,
/// then the values a good CRC can still carry but a sample cannot.
#[inline(always)]
fn check_imu(format: KvhFormat, frame: &[u8]) -> Result<(), KvhError> {
    let len = format.frame_len();
    let found = be_u32(frame, len - 4);
    let computed = CRC32_MPEG2.checksum(&frame[..len - 4]);
    if computed != found {
        return Err(KvhError::Crc { computed, found });
    }
    // An f32 whose exponent is all ones is NaN or infinite. Tested on the bytes as they lie
    // (big-endian, read little-endian: the exponent is then bits 0–6 and 15), no byte swap.
    if (4..28).step_by(4).any(|at| {
        u32::from_le_bytes([frame[at], frame[at + 1], frame[at + 2], frame[at + 3]]) & 0x807F
            == 0x807F
    }) {
        return Err(KvhError::NonFinite);
    }
    let sequence = frame[format.status_at() + 1];
    if u32::from(sequence) >= SEQUENCE_MODULUS {
        return Err(KvhError::Sequence(sequence));
    }
    Ok(())
}

/// Parses one IMU frame of `format` from exactly `frame` (`format.frame_len()` bytes).
#[inline(always)]
fn parse_imu(format: KvhFormat, frame: &[u8]) -> Result<KvhFrame, KvhError> {
    check_imu(format, frame)?;
    Ok(read_imu(format, frame))
}

/// Reads the fields of an IMU frame that [`check_imu`] passed.
#[inline(always)]
fn read_imu(format: KvhFormat, frame: &[u8]) -> KvhFrame {
    let len = format.frame_len();
    let rotation = [be_f32(frame, 4), be_f32(frame, 8), be_f32(frame, 12)];
    let acceleration = [be_f32(frame, 16), be_f32(frame, 20), be_f32(frame, 24)];
    let at = format.status_at();
    let (status, sequence) = (frame[at], frame[at + 1]);
    let temp = || i16::from_be_bytes([frame[at + 2], frame[at + 3]]);
    let (temperature, timestamp_us, aux) = match format {
        KvhFormat::A => (Some(temp()), None, None),
        KvhFormat::B => (Some(temp()), Some(be_u32(frame, 28)), None),
        KvhFormat::C => (None, None, Some(be_f32(frame, 28))),
    };
    KvhFrame {
        format,
        rotation,
        acceleration,
        status,
        sequence,
        temperature,
        timestamp_us,
        aux,
        crc: be_u32(frame, len - 4),
    }
}

fn parse_bit(message: BitMessage, frame: &[u8]) -> Result<BitReport, KvhError> {
    let len = message.frame_len();
    let computed = frame[..len - 1]
        .iter()
        .fold(0u8, |sum, &b| sum.wrapping_add(b));
    let found = frame[len - 1];
    if computed != found {
        return Err(KvhError::Checksum { computed, found });
    }
    Ok(BitReport::new(message, &frame[4..len - 1]))
}

/// Parses the KVH message at the start of `bytes` (two-phase, like mini-redis: first checks that
/// a whole message is there, then parses it). Bytes after the message are ignored.
pub fn parse(bytes: &[u8]) -> Result<KvhMessage, KvhError> {
    let Some(head) = bytes.first_chunk::<4>() else {
        return if HEADERS.iter().any(|h| h.starts_with(bytes)) {
            Err(KvhError::Incomplete {
                needed: 4,
                available: bytes.len(),
            })
        } else {
            Err(KvhError::NoHeader)
        };
    };
    enum Kind {
        Imu(KvhFormat),
        Bit(BitMessage),
    }
    let kind = match *head {
        HEADER_FORMAT_A => Kind::Imu(KvhFormat::A),
        HEADER_FORMAT_B => Kind::Imu(KvhFormat::B),
        HEADER_FORMAT_C => Kind::Imu(KvhFormat::C),
        HEADER_BIT => Kind::Bit(BitMessage::Bit),
        HEADER_BIT2 => Kind::Bit(BitMessage::Bit2),
        _ => return Err(KvhError::NoHeader),
    };
    let needed = match kind {
        Kind::Imu(f) => f.frame_len(),
        Kind::Bit(m) => m.frame_len(),
    };
    let Some(frame) = bytes.get(..needed) else {
        return Err(KvhError::Incomplete {
            needed,
            available: bytes.len(),
        });
    };
    match kind {
        // One arm per format, so that each is compiled with constant offsets.
        Kind::Imu(KvhFormat::A) => parse_imu(KvhFormat::A, frame).map(KvhMessage::Imu),
        Kind::Imu(KvhFormat::B) => parse_imu(KvhFormat::B, frame).map(KvhMessage::Imu),
        Kind::Imu(KvhFormat::C) => parse_imu(KvhFormat::C, frame).map(KvhMessage::Imu),
        Kind::Bit(m) => parse_bit(m, frame).map(KvhMessage::Bit),
    }
}

/// How a KVH's frame fields convert to SI, by the device's settings.
#[derive(Clone, Copy, Debug)]
struct Units {
    gyro_scale: f64,
    accel_scale: f64,
    /// The sample interval, seconds.
    period_s: f64,
}

impl Units {
    /// The time of a frame without a timestamp (Formats A and C): the sequence count × period.
    #[inline(always)]
    fn time_of(&self, ticks: u64) -> f64 {
        // Through i64: one instruction, where u64 → f64 takes several.
        ticks as i64 as f64 * self.period_s
    }

    /// A frame's rotation and acceleration fields in SI units.
    #[inline(always)]
    fn si(&self, rotation: [f32; 3], acceleration: [f32; 3]) -> (Vector3<f64>, Vector3<f64>) {
        let (g, a) = (self.gyro_scale, self.accel_scale);
        (
            Vector3::from(rotation.map(|v| f64::from(v) * g)),
            Vector3::from(acceleration.map(|v| f64::from(v) * a)),
        )
    }
}

/// The KVH decoder: bytes to [`Record`]s, with resynchronisation and [`FrameCounts`].
///
/// Time: Format B's µs timestamp, unwrapped across its 32-bit wrap (a step of zero or backwards
/// is read as a restart and advances one period); Formats A and C: the unwrapped sequence
/// number × `1 / rate_hz`, so a gap advances time. The sequence number (all formats) counts
/// drops; see `counter.rs` for how a 7-bit counter is read (a step back or a repeat counts
/// nothing). `dt_s` is always `1 / rate_hz`: an increment covers one device period, even after
/// a gap.
#[derive(Clone, Debug)]
pub struct KvhCodec {
    units: Units,
    period_us: u64,
    sequence: Counter,
    /// Last raw timestamp and the unwrapped µs count (Format B).
    clock: Option<(u32, u64)>,
    counts: FrameCounts,
}

impl KvhCodec {
    /// A decoder for a device with these settings.
    pub fn new(settings: &KvhSettings) -> KvhCodec {
        let period_s = 1.0 / settings.rate_hz;
        KvhCodec {
            units: Units {
                gyro_scale: settings.gyro_scale(),
                accel_scale: settings.accel_scale(),
                period_s,
            },
            period_us: (period_s * 1e6).round() as u64,
            sequence: Counter::fixed(SEQUENCE_MODULUS.trailing_zeros(), 1),
            clock: None,
            counts: FrameCounts::default(),
        }
    }

    /// The counts since this decoder was made.
    pub fn counts(&self) -> FrameCounts {
        self.counts
    }

    /// Converts a checked frame to a sample and advances the sequence and clock.
    #[inline(always)]
    fn sample(&mut self, f: &KvhFrame) -> Sample {
        let advance = self.sequence.observe_unit(u64::from(f.sequence));
        self.counts.dropped += advance.missing;
        let time_s = match f.timestamp_us {
            Some(ts) => {
                let ticks = match self.clock {
                    None => u64::from(ts),
                    Some((last, ticks)) => {
                        let diff = ts.wrapping_sub(last);
                        // Saturating: a nonsense rate_hz (validate() refuses it) must not panic.
                        if diff == 0 || diff > u32::MAX / 2 {
                            ticks.saturating_add(self.period_us)
                        } else {
                            ticks.saturating_add(u64::from(diff))
                        }
                    }
                };
                self.clock = Some((ts, ticks));
                ticks as i64 as f64 * 1e-6
            }
            None => self.units.time_of(self.sequence.ticks()),
        };
        let (gyro, accel) = self.units.si(f.rotation, f.acceleration);
        Sample {
            time_s,
            dt_s: self.units.period_s,
            gyro,
            accel,
            status: STATUS[usize::from(f.status)],
            sequence: Some(u32::from(f.sequence)),
        }
    }
}

impl Decoder for KvhCodec {
    type Item = Record;
    type Error = io::Error;

    #[inline]
    fn decode(&mut self, buf: &mut BytesMut) -> io::Result<Option<Record>> {
        // The steady state of a default-configured device: a whole Format A frame at the start.
        // Copied into a fixed-size array, so the compiler sees every offset, the intermediate
        // frame struct vanishes, and the buffer can be advanced (an out-of-line call) before
        // the sample is built, with nothing to spill around it (docs/BENCHMARKS.md).
        if let Some(&frame) = buf.first_chunk::<LEN_FORMAT_A>()
            && frame[..4] == HEADER_FORMAT_A
            && check_imu(KvhFormat::A, &frame).is_ok()
        {
            buf.advance(LEN_FORMAT_A);
            self.counts.good += 1;
            let f = read_imu(KvhFormat::A, &frame);
            return Ok(Some(Record::Sample(self.sample(&f))));
        }
        self.decode_slow(buf)
    }

    fn decode_eof(&mut self, buf: &mut BytesMut) -> io::Result<Option<Record>> {
        Ok(resync::decode_eof(self, buf))
    }
}

impl KvhCodec {
    /// Everything but the fast path: other formats, BIT messages, garbage, bad frames.
    #[inline(never)]
    fn decode_slow(&mut self, buf: &mut BytesMut) -> io::Result<Option<Record>> {
        Ok(resync::decode(self, buf))
    }
}

/// The KVH's part of the resynchronising rule.
impl FrameCodec for KvhCodec {
    type Frame = KvhMessage;

    #[inline(always)]
    fn start(&mut self, buf: &[u8]) -> Start<KvhMessage> {
        // Garbage before the next possible header goes in one step.
        if buf.first() != Some(&SYNC) {
            return match buf.iter().position(|&b| b == SYNC).unwrap_or(buf.len()) {
                0 => Start::Incomplete,
                n => Start::Garbage(n),
            };
        }
        match parse(buf) {
            Ok(message) => Start::Frame {
                len: message.frame_len(),
                frame: message,
            },
            Err(KvhError::Incomplete { .. }) => Start::Incomplete,
            Err(KvhError::NoHeader) => Start::Garbage(1),
            Err(KvhError::Crc { .. } | KvhError::Checksum { .. }) => Start::BadChecksum,
            Err(KvhError::Sequence(_) | KvhError::NonFinite) => {
                // A real frame, CRC and all: skipped whole.
                let len = match buf.get(3) {
                    Some(0x56) => LEN_FORMAT_B,
                    Some(0x57) => LEN_FORMAT_C,
                    _ => LEN_FORMAT_A,
                };
                Start::Unusable(len.min(buf.len()))
            }
        }
    }

    #[inline(always)]
    fn record(&mut self, message: KvhMessage) -> Record {
        match message {
            KvhMessage::Imu(frame) => Record::Sample(self.sample(&frame)),
            KvhMessage::Bit(report) => Record::SelfTest { passed: report.ok },
        }
    }

    fn counts_mut(&mut self) -> &mut FrameCounts {
        &mut self.counts
    }

    /// A known header whose message the stream cut short; fewer bytes are a header prefix
    /// (what [`resync::decode`] leaves always starts with [`SYNC`]).
    fn cut_short(&self, tail: &[u8]) -> bool {
        tail.len() >= 4
    }
}

/// Writes `sample` as one IMU frame of `format`, as the device would send it with `settings`:
/// the inverse of the decoder, with f32 quantisation. `sequence` is taken modulo 128. Format B's
/// timestamp is `time_s` in µs (modulo 2^32); Format C's aux field carries the temperature
/// ([`ENCODE_TEMPERATURE_C`]) when `sequence % 4 == 0`, else a zero magnetometer reading. The
/// status byte comes from the valid flags.
pub fn encode(
    sample: &Sample,
    settings: &KvhSettings,
    format: KvhFormat,
    sequence: u8,
    out: &mut Vec<u8>,
) {
    let start = out.len();
    let sequence = sequence % SEQUENCE_MODULUS as u8;
    let g = settings.gyro_scale();
    let a = settings.accel_scale();
    out.extend_from_slice(&format.header());
    for v in sample.gyro.iter() {
        out.extend_from_slice(&((v / g) as f32).to_be_bytes());
    }
    for v in sample.accel.iter() {
        out.extend_from_slice(&((v / a) as f32).to_be_bytes());
    }
    let st = &sample.status;
    let mut status = 0u8;
    for i in 0..3 {
        status |= u8::from(st.gyro_valid[i]) << i;
        status |= u8::from(st.accel_valid[i]) << (4 + i);
    }
    match format {
        KvhFormat::A => {
            out.extend_from_slice(&[status, sequence]);
            out.extend_from_slice(&ENCODE_TEMPERATURE_C.to_be_bytes());
        }
        KvhFormat::B => {
            let ts = (sample.time_s * 1e6).round() as u64 as u32;
            out.extend_from_slice(&ts.to_be_bytes());
            out.extend_from_slice(&[status, sequence]);
            out.extend_from_slice(&ENCODE_TEMPERATURE_C.to_be_bytes());
        }
        KvhFormat::C => {
            let aux = if sequence.is_multiple_of(4) {
                f32::from(ENCODE_TEMPERATURE_C)
            } else {
                0.0
            };
            out.extend_from_slice(&aux.to_be_bytes());
            out.extend_from_slice(&[status, sequence]);
        }
    }
    let crc = CRC32_MPEG2.checksum(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// Writes an extended BIT message with these result bytes (padded with [`BIT_ALL_PASS`] or cut
/// to the message's 6 or 8) and its checksum.
pub fn encode_bit(message: BitMessage, results: &[u8], out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(&message.header());
    let n = message.result_len();
    for i in 0..n {
        out.push(results.get(i).copied().unwrap_or(BIT_ALL_PASS));
    }
    let sum = out[start..].iter().fold(0u8, |s, &b| s.wrapping_add(b));
    out.push(sum);
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The real Format A frame from protocols.md (TRECVT/ros_kvh1750 `test/utest.cpp`,
    /// case "basic"): delta angles in rad at a high rate.
    const REAL_A: [u8; 36] = [
        0xFE, 0x81, 0xFF, 0x55, // header, Format A
        0xB3, 0xD0, 0xBB, 0xE7, // rotation X, f32 -9.71993e-08
        0x32, 0x19, 0x3E, 0xF4, // rotation Y,  8.92009e-09
        0x30, 0xAC, 0x19, 0xA5, // rotation Z,  1.25219e-09
        0xBA, 0x8F, 0x78, 0xD6, // acceleration X, -0.00109460 g
        0x3A, 0x29, 0x05, 0x94, // acceleration Y,  0.000644767 g
        0x3F, 0x7E, 0xCB, 0xD4, // acceleration Z,  0.995298 g
        0x77, // status: all six channels valid
        0x68, // sequence 104
        0x00, 0x1D, // temperature 29 °C
        0xAD, 0xC5, 0xF6, 0x51, // CRC-32/MPEG-2 over bytes 0..32
    ];

    /// Same driver, case "early": gyros not yet valid (status 0x70), sequence 31.
    const REAL_EARLY: [u8; 36] = [
        0xFE, 0x81, 0xFF, 0x55, 0x3B, 0x04, 0x1F, 0x78, 0xB9, 0xB9, 0x66, 0x13, 0xBA, 0x23, 0x4B,
        0x38, 0xBB, 0x7C, 0x04, 0x10, 0xB8, 0xDE, 0xF4, 0x80, 0x3F, 0x7F, 0x4B, 0x7B, 0x70, 0x1F,
        0x00, 0x1D, 0xF1, 0x2F, 0xB6, 0xEE,
    ];

    /// Same driver, case "bad_crc": a frame whose CRC does not match.
    const REAL_BAD_CRC: [u8; 36] = [
        0xFE, 0x81, 0xFF, 0x55, 0xB4, 0x6B, 0x86, 0xC6, 0xB4, 0x4F, 0x5B, 0x83, 0xB4, 0x10, 0x6D,
        0x09, 0xBB, 0x71, 0x3C, 0xB7, 0xBB, 0xAB, 0xD9, 0x14, 0x3F, 0x7E, 0x31, 0x9A, 0x77, 0x69,
        0x00, 0x1D, 0x95, 0xBB, 0xDB, 0x4F,
    ];

    /// The manual's normal extended BIT message (1775 manual, "Extended BIT Status
    /// Information"): six 0x7F bytes, checksum 0x23.
    const BIT_NORMAL: [u8; 11] = [
        0xFE, 0x81, 0x00, 0xAA, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x23,
    ];

    /// The manual's sample BIT,2 output (56-0298 §5.3.2): byte 6 = 0x37, magnetometer offset and
    /// GCB Y voltage failed; checksum 0xDA.
    const BIT2_SAMPLE: [u8; 13] = [
        0xFE, 0x81, 0x00, 0xAB, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x7F, 0x37, 0x7F, 0xDA,
    ];

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    fn decode_all(codec: &mut KvhCodec, bytes: &[u8]) -> Vec<Record> {
        let mut buf = BytesMut::from(bytes);
        let mut out = Vec::new();
        while let Some(r) = codec.decode_eof(&mut buf).unwrap() {
            out.push(r);
        }
        assert!(buf.is_empty());
        out
    }

    fn samples(records: &[Record]) -> Vec<Sample> {
        records
            .iter()
            .filter_map(|r| match r {
                Record::Sample(s) => Some(*s),
                Record::SelfTest { .. } => None,
            })
            .collect()
    }

    #[test]
    fn real_frame_decodes_to_the_listed_values() {
        let KvhMessage::Imu(f) = parse(&REAL_A).unwrap() else {
            panic!("not an IMU frame")
        };
        assert_eq!(f.format, KvhFormat::A);
        let rot = [-9.71993e-08, 8.92009e-09, 1.25219e-09];
        let acc = [-0.00109460, 0.000644767, 0.995298];
        for i in 0..3 {
            assert!(
                close(f64::from(f.rotation[i]), rot[i], 1e-5),
                "{:?}",
                f.rotation
            );
            assert!(close(f64::from(f.acceleration[i]), acc[i], 1e-5));
        }
        assert_eq!(f.status, 0x77);
        assert_eq!(f.sequence, 104);
        assert_eq!(f.temperature, Some(29));
        assert_eq!(f.crc, 0xADC5_F651);
        assert_eq!(crc32_of(&REAL_A[..32]), 0xADC5_F651);

        // Through the codec, in SI units: delta rad × rate, g × 9.80665.
        let settings = KvhSettings::default();
        let mut codec = KvhCodec::new(&settings);
        let out = samples(&decode_all(&mut codec, &REAL_A));
        assert_eq!(out.len(), 1);
        let s = out[0];
        assert!(close(s.gyro.x, -9.71993e-08 * 1000.0, 1e-5));
        assert!(close(s.accel.z, 0.995298 * 9.80665, 1e-5));
        assert_eq!(s.dt_s, 1e-3);
        assert!(close(s.time_s, 0.104, 1e-12));
        assert_eq!(s.sequence, Some(104));
        assert!(s.status.all_valid());
        assert_eq!(s.status.raw, 0x77);
        assert_eq!(codec.counts().good, 1);
    }

    fn crc32_of(b: &[u8]) -> u32 {
        super::super::crc32_mpeg2(b)
    }

    #[test]
    fn every_one_bit_flip_fails_the_crc() {
        for byte in 0..REAL_A.len() {
            for bit in 0..8 {
                let mut f = REAL_A.to_vec();
                f[byte] ^= 1 << bit;
                // A flip in the header may make another header (0x55 → 0x57 is Format C, which
                // needs two more bytes): so judge it in a stream, followed by a good frame.
                f.extend_from_slice(&REAL_A);
                let header_broken = HEADERS.iter().all(|h| !f.starts_with(h));
                match parse(&f) {
                    Err(KvhError::Crc { .. }) => assert!(!header_broken),
                    Err(KvhError::NoHeader) => assert!(header_broken && byte < 4),
                    other => panic!("flip {byte}.{bit} gave {other:?}"),
                }
                // The codec counts it, skips its bytes and still finds the good frame after it.
                let mut codec = KvhCodec::new(&KvhSettings::default());
                let out = samples(&decode_all(&mut codec, &f));
                assert_eq!(out.len(), 1, "flip {byte}.{bit}");
                let c = codec.counts();
                assert_eq!(c.good, 1);
                assert_eq!(c.garbage_bytes, 36);
                assert_eq!(c.crc, u64::from(!header_broken), "flip {byte}.{bit}");
            }
        }
    }

    #[test]
    fn early_frame_has_invalid_gyros() {
        let mut codec = KvhCodec::new(&KvhSettings::default());
        let out = samples(&decode_all(&mut codec, &REAL_EARLY));
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].status.gyro_valid, [false; 3]);
        assert_eq!(out[0].status.accel_valid, [true; 3]);
        assert!(!out[0].status.all_valid());
        assert_eq!(out[0].sequence, Some(31));
    }

    #[test]
    fn the_drivers_bad_crc_frame_is_rejected() {
        assert!(matches!(parse(&REAL_BAD_CRC), Err(KvhError::Crc { .. })));
    }

    #[test]
    fn bit_report_lists_failed_tests() {
        let report = BitReport::new(BitMessage::Bit, &[0x77, 0x7F, 0x7B, 0x7F, 0x7F, 0x7F]);
        assert!(!report.ok);
        assert_eq!(report.failed_tests().collect::<Vec<_>>(), vec![3, 18]);
        assert!(BitReport::new(BitMessage::Bit2, &[0x7F; 8]).ok);
        // A short report is padded with zeros: failed, not passed.
        assert!(!BitReport::new(BitMessage::Bit2, &[0x7F; 6]).ok);
    }

    #[test]
    fn bit_messages_are_recognised() {
        let mut codec = KvhCodec::new(&KvhSettings::default());
        let mut bytes = BIT_NORMAL.to_vec();
        bytes.extend_from_slice(&BIT2_SAMPLE);
        let out = decode_all(&mut codec, &bytes);
        assert_eq!(
            out,
            [
                Record::SelfTest { passed: true },
                Record::SelfTest { passed: false }
            ]
        );
        let KvhMessage::Bit(a) = parse(&BIT_NORMAL).unwrap() else {
            panic!()
        };
        assert!(a.ok);
        assert_eq!(a.message, BitMessage::Bit);
        assert_eq!(a.results(), &[0x7F; 6]);
        let KvhMessage::Bit(b) = parse(&BIT2_SAMPLE).unwrap() else {
            panic!()
        };
        assert!(!b.ok);
        assert_eq!(b.message, BitMessage::Bit2);
        assert_eq!(b.failed_tests().collect::<Vec<_>>(), vec![51, 54]);
        // The encoder reproduces the manual's bytes.
        let mut enc = Vec::new();
        encode_bit(BitMessage::Bit, &[], &mut enc);
        assert_eq!(enc, BIT_NORMAL);
        enc.clear();
        encode_bit(BitMessage::Bit2, &BIT2_SAMPLE[4..12], &mut enc);
        assert_eq!(enc, BIT2_SAMPLE);
    }

    #[test]
    fn manual_sample_bit_with_wrong_checksum_is_counted() {
        // 56-0298 §5.3.1 prints `FE 81 00 AA 77 7F 7B 7F 7F 7F 1E`, but those bytes sum to
        // 0x17: the manual's example checksum is wrong, and we must not accept it.
        let bytes = [
            0xFE, 0x81, 0x00, 0xAA, 0x77, 0x7F, 0x7B, 0x7F, 0x7F, 0x7F, 0x1E,
        ];
        assert_eq!(
            parse(&bytes),
            Err(KvhError::Checksum {
                computed: 0x17,
                found: 0x1E
            })
        );
    }

    #[test]
    fn sequence_gap_counts_dropped_and_advances_time() {
        let settings = KvhSettings::default();
        let mut bytes = Vec::new();
        let s = Sample::new(0.0, 1e-3, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
        for seq in [126u8, 127, 0, 3, 4] {
            encode(&s, &settings, KvhFormat::A, seq, &mut bytes);
        }
        let mut codec = KvhCodec::new(&settings);
        let out = samples(&decode_all(&mut codec, &bytes));
        assert_eq!(out.len(), 5);
        assert_eq!(codec.counts().dropped, 2);
        let t: Vec<f64> = out.iter().map(|s| s.time_s).collect();
        assert!(close(t[3] - t[2], 3e-3, 1e-9), "{t:?}");
        assert!(close(t[2] - t[1], 1e-3, 1e-9));
    }

    #[test]
    fn format_b_timestamp_unwraps() {
        let settings = KvhSettings::default();
        let mut bytes = Vec::new();
        let base = f64::from(u32::MAX) * 1e-6 - 0.0015;
        for (i, seq) in (0..4u8).enumerate() {
            let s = Sample::new(
                base + i as f64 * 1e-3,
                1e-3,
                Vector3::zeros(),
                Vector3::zeros(),
            );
            encode(&s, &settings, KvhFormat::B, seq, &mut bytes);
        }
        let mut codec = KvhCodec::new(&settings);
        let out = samples(&decode_all(&mut codec, &bytes));
        assert_eq!(out.len(), 4);
        for w in out.windows(2) {
            assert!(close(w[1].time_s - w[0].time_s, 1e-3, 1e-6), "{out:?}");
        }
        assert!(out[3].time_s > f64::from(u32::MAX) * 1e-6);
    }

    #[test]
    fn units_follow_the_settings() {
        let rate = Vector3::new(1e-4, -2e-4, 7.29e-5);
        let acc = Vector3::new(0.1, -0.2, 9.81);
        let s = Sample::new(0.0, 1e-3, rate, acc);
        for rotation in [
            KvhRotation::DeltaRad,
            KvhRotation::DeltaDeg,
            KvhRotation::RateRadS,
            KvhRotation::RateDegS,
        ] {
            for acceleration in [KvhAcceleration::G, KvhAcceleration::DeltaMS] {
                let settings = KvhSettings {
                    rotation,
                    acceleration,
                    rate_hz: 500.0,
                };
                let mut bytes = Vec::new();
                encode(&s, &settings, KvhFormat::A, 0, &mut bytes);
                // The raw field is what the device would send in that unit.
                let KvhMessage::Imu(f) = parse(&bytes).unwrap() else {
                    panic!()
                };
                let expect_x = match rotation {
                    KvhRotation::DeltaRad => 1e-4 / 500.0,
                    KvhRotation::DeltaDeg => 1e-4f64.to_degrees() / 500.0,
                    KvhRotation::RateRadS => 1e-4,
                    KvhRotation::RateDegS => 1e-4f64.to_degrees(),
                };
                assert!(close(f64::from(f.rotation[0]), expect_x, 1e-6));
                let expect_z = match acceleration {
                    KvhAcceleration::G => 9.81 / 9.80665,
                    KvhAcceleration::DeltaMS => 9.81 / 500.0,
                };
                assert!(close(f64::from(f.acceleration[2]), expect_z, 1e-6));
                let mut codec = KvhCodec::new(&settings);
                let out = samples(&decode_all(&mut codec, &bytes));
                assert!(close(out[0].gyro.x, rate.x, 1e-6));
                assert!(close(out[0].accel.z, acc.z, 1e-6));
                assert_eq!(out[0].dt_s, 1.0 / 500.0);
            }
        }
    }

    #[test]
    fn non_finite_and_bad_sequence_count_as_parse() {
        let settings = KvhSettings::default();
        let mut bytes = Vec::new();
        let nan = Sample::new(
            0.0,
            1e-3,
            Vector3::new(f64::NAN, 0.0, 0.0),
            Vector3::zeros(),
        );
        encode(&nan, &settings, KvhFormat::A, 1, &mut bytes);
        // A sequence of 200 with a valid CRC.
        let mut f = REAL_A;
        f[29] = 200;
        let crc = crc32_of(&f[..32]);
        f[32..].copy_from_slice(&crc.to_be_bytes());
        bytes.extend_from_slice(&f);
        bytes.extend_from_slice(&REAL_A);
        let mut codec = KvhCodec::new(&settings);
        let out = decode_all(&mut codec, &bytes);
        assert_eq!(out.len(), 1);
        let c = codec.counts();
        assert_eq!((c.parse, c.good, c.crc, c.garbage_bytes), (2, 1, 0, 72));
    }

    #[test]
    fn truncated_frame_at_eof_counts_length() {
        let mut codec = KvhCodec::new(&KvhSettings::default());
        let mut bytes = REAL_A.to_vec();
        bytes.extend_from_slice(&REAL_A[..20]);
        let out = decode_all(&mut codec, &bytes);
        assert_eq!(out.len(), 1);
        let c = codec.counts();
        assert_eq!((c.length, c.garbage_bytes), (1, 20));
    }

    #[test]
    fn split_at_every_boundary_decodes_the_same() {
        let settings = KvhSettings::default();
        let mut stream = Vec::new();
        let s = Sample::new(0.5, 1e-3, Vector3::new(1e-5, 2e-5, 3e-5), Vector3::zeros());
        encode(&s, &settings, KvhFormat::B, 7, &mut stream);
        stream.extend_from_slice(&REAL_A);
        stream.extend_from_slice(&BIT2_SAMPLE);
        encode(&s, &settings, KvhFormat::C, 9, &mut stream);
        let whole = decode_all(&mut KvhCodec::new(&settings), &stream);
        assert_eq!(whole.len(), 4);
        for cut in 0..=stream.len() {
            for cut2 in cut..=stream.len() {
                let mut codec = KvhCodec::new(&settings);
                let mut buf = BytesMut::new();
                let mut out = Vec::new();
                for part in [&stream[..cut], &stream[cut..cut2], &stream[cut2..]] {
                    buf.extend_from_slice(part);
                    while let Some(r) = codec.decode(&mut buf).unwrap() {
                        out.push(r);
                    }
                }
                while let Some(r) = codec.decode_eof(&mut buf).unwrap() {
                    out.push(r);
                }
                assert_eq!(out, whole, "cuts at {cut}, {cut2}");
                assert_eq!(codec.counts().garbage_bytes, 0);
            }
        }
    }

    #[test]
    fn settings_parse_with_the_config_spellings() {
        // What --check-config prints must read back the same.
        let d = KvhSettings::default();
        assert_eq!(
            toml::from_str::<KvhSettings>(&toml::to_string(&d).unwrap()).unwrap(),
            d
        );
        let s: KvhSettings = toml::from_str(
            "rotation = \"rate_deg_s\"\nacceleration = \"delta_m_s\"\nrate_hz = 200.0",
        )
        .unwrap();
        assert_eq!(s.rotation, KvhRotation::RateDegS);
        assert_eq!(s.acceleration, KvhAcceleration::DeltaMS);
        assert_eq!(s.rate_hz, 200.0);
        let d: KvhSettings = toml::from_str("").unwrap();
        assert_eq!(d, KvhSettings::default());
        assert_eq!(d.rotation, KvhRotation::DeltaRad);
        assert!(toml::from_str::<KvhSettings>("rotaton = \"delta_rad\"").is_err());
        assert!(toml::from_str::<KvhSettings>("rotation = \"rad\"").is_err());
        assert!(
            KvhSettings {
                rate_hz: 0.0,
                ..d.clone()
            }
            .validate()
            .is_err()
        );
        assert!(d.validate().is_ok());
    }

    fn arb_sample() -> impl Strategy<Value = Sample> {
        let v = || -1e-2f64..1e-2;
        let a = || -30.0f64..30.0;
        (
            0.0f64..4000.0,
            (v(), v(), v()),
            (a(), a(), a()),
            any::<[bool; 6]>(),
        )
            .prop_map(|(t, g, acc, valid)| Sample {
                time_s: t,
                dt_s: 1e-3,
                gyro: Vector3::new(g.0, g.1, g.2),
                accel: Vector3::new(acc.0, acc.1, acc.2),
                status: DeviceStatus {
                    gyro_valid: [valid[0], valid[1], valid[2]],
                    accel_valid: [valid[3], valid[4], valid[5]],
                    raw: 0,
                },
                sequence: None,
            })
    }

    fn arb_format() -> impl Strategy<Value = KvhFormat> {
        prop_oneof![Just(KvhFormat::A), Just(KvhFormat::B), Just(KvhFormat::C)]
    }

    proptest! {
        #[test]
        fn round_trip(sample in arb_sample(), format in arb_format(), seq in 0u8..128) {
            let settings = KvhSettings::default();
            let mut bytes = Vec::new();
            encode(&sample, &settings, format, seq, &mut bytes);
            prop_assert_eq!(bytes.len(), format.frame_len());
            let mut codec = KvhCodec::new(&settings);
            let out = samples(&decode_all(&mut codec, &bytes));
            prop_assert_eq!(out.len(), 1);
            let d = out[0];
            for i in 0..3 {
                // f32 quantisation: half an ulp, relative 2^-24.
                prop_assert!((d.gyro[i] - sample.gyro[i]).abs() <= 1e-7 * sample.gyro[i].abs() + 1e-300);
                prop_assert!((d.accel[i] - sample.accel[i]).abs() <= 1e-7 * sample.accel[i].abs() + 1e-300);
            }
            prop_assert_eq!(d.status.gyro_valid, sample.status.gyro_valid);
            prop_assert_eq!(d.status.accel_valid, sample.status.accel_valid);
            prop_assert_eq!(d.sequence, Some(u32::from(seq)));
            if format == KvhFormat::B {
                prop_assert!((d.time_s - sample.time_s).abs() <= 0.5e-6 + 1e-9);
            }
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut codec = KvhCodec::new(&KvhSettings::default());
            let mut buf = BytesMut::from(&bytes[..]);
            let mut n = 0u64;
            while let Some(_r) = codec.decode_eof(&mut buf).unwrap() {
                n += 1;
            }
            prop_assert!(buf.is_empty());
            prop_assert_eq!(codec.counts().good, n);
        }

        #[test]
        fn garbage_between_frames_loses_nothing(
            frames in proptest::collection::vec((arb_sample(), arb_format()), 1..20),
            garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..80), 20),
            biased in proptest::collection::vec(0usize..6, 20),
        ) {
            let settings = KvhSettings::default();
            let mut stream = Vec::new();
            let mut garbage_len = 0;
            for (i, (s, f)) in frames.iter().enumerate() {
                // Garbage, sometimes ending in a header prefix or a whole header, the hard case.
                let mut g = garbage[i].clone();
                match biased[i] {
                    1 => g.extend_from_slice(&HEADER_FORMAT_A[..3]),
                    2 => g.extend_from_slice(&HEADER_FORMAT_B),
                    3 => g.extend_from_slice(&HEADER_FORMAT_A[..1]),
                    _ => {}
                }
                garbage_len += g.len();
                stream.extend_from_slice(&g);
                encode(s, &settings, *f, i as u8, &mut stream);
            }
            let mut codec = KvhCodec::new(&settings);
            let out = samples(&decode_all(&mut codec, &stream));
            prop_assert_eq!(out.len(), frames.len());
            for (d, (s, _)) in out.iter().zip(&frames) {
                prop_assert!((d.accel.z - s.accel.z).abs() <= 1e-6 * s.accel.z.abs() + 1e-12);
            }
            let c = codec.counts();
            prop_assert_eq!(c.good, frames.len() as u64);
            prop_assert_eq!(c.garbage_bytes, garbage_len as u64);
            prop_assert_eq!(c.dropped, 0);
        }
    }
}
