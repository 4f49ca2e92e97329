//! Sensonor STIM300 MEMS IMU, RS-422 datagrams (protocols.md § STIM300; datasheet TS1524
//! rev. 31, "Datagrams"; drivers vortexntnu/stim300-driver, rock-drivers/drivers-imu_stim300).
//!
//! A datagram is its ID byte, then only the groups the ID selects, always in this order, all
//! big-endian two's complement (counter and latency unsigned):
//!
//! ```text
//! +--+-----------------+--+-----------------+--+-----------------+--+
//! |ID| gyro X  Y  Z    |st| accel X  Y  Z   |st| incl X  Y  Z    |st|  each axis 24 bit
//! +--+-----------------+--+-----------------+--+-----------------+--+
//!     always              if accel            if inclinometer
//! +-----------+--+-----------+--+-----------+--+---------+--+---+-------+-------+-------+
//! | gyro temp |st| acc temp  |st| incl temp |st| PPS/AUX |st|cnt|latency| CRC32 |[CR LF]|
//! +-----------+--+-----------+--+-----------+--+---------+--+---+-------+-------+-------+
//!  3 × i16: if temperature, one group per     24 bit       u8   u16 µs
//!  sensor group present                       if PPS/AUX
//! ```
//!
//! The CRC-32/MPEG-2 covers the ID and everything up to the CRC, **plus** [`Layout::dummy_bytes`]
//! zero bytes appended for the calculation only, so that the covered length is a multiple of 4.
//! CR LF, when the device is set to send it, follows the CRC and is not covered.
//!
//! | ID | content | length | dummy bytes |
//! |---|---|---|---|
//! | `0x90` | rate | 18 | 2 |
//! | `0x91` | rate, accel | 28 | 0 |
//! | `0x92` | rate, incl | 28 | 0 |
//! | `0x93` | rate, accel, incl | 38 | 2 |
//! | `0x94` | rate, temp | 25 | 3 |
//! | `0xA5` | rate, accel, temp | 42 | 2 |
//! | `0xA6` | rate, incl, temp | 42 | 2 |
//! | `0xA7` | rate, accel, incl, temp | 59 | 1 |
//!
//! The PPS IDs `0xF0`–`0xF7` and the older AUX IDs `0x98`–`0x9C`, `0xAD`–`0xAF` carry their
//! twin's groups plus the PPS/AUX group (4 bytes longer; same dummy-byte count).
//!
//! Status byte (one per group): bit 7 system integrity error, 6 start-up, 5 outside operating
//! conditions, 4 overload, 3 measurement-channel error, 2/1/0 channel Z/Y/X flagged; 0 = OK.
//!
//! The counter is a u8 that, per the datasheet, counts the internal 2000 samples/s, so at a lower
//! output rate it steps by 2000 / rate per datagram. That is unconfirmed on a device, so the step
//! is learned from the stream (the smallest forward step) and only deviations from it count as
//! dropped. Time is the unwrapped counter × 1/2000 s.

use std::io;

use bytes::BytesMut;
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

/// The internal sample clock the counter counts, Hz (datasheet).
pub const SAMPLE_CLOCK_HZ: f64 = 2000.0;
/// The longest datagram (`0xF7`, 63 bytes) plus CR LF: the most the decoder ever waits for.
pub const MAX_FRAME_LEN: usize = 63 + 2;
/// Gyro rate scale, °/s per LSB: 2^-14 (datasheet).
pub const GYRO_RATE_DEG_S_PER_LSB: f64 = 1.0 / 16384.0;
/// Gyro increment scale, ° per LSB per sample: 2^-21.
pub const GYRO_INCREMENT_DEG_PER_LSB: f64 = 1.0 / 2_097_152.0;
/// Inclinometer scale, g per LSB: 2^-22.
pub const INCL_G_PER_LSB: f64 = 1.0 / 4_194_304.0;
/// Temperature scale, °C per LSB: 2^-8.
pub const TEMPERATURE_C_PER_LSB: f64 = 1.0 / 256.0;
/// Temperature written by [`encode`] (a `Sample` carries none), °C.
pub const ENCODE_TEMPERATURE_C: f64 = 25.0;
/// Latency written by [`encode`], µs.
pub const ENCODE_LATENCY_US: u16 = 0;
/// Status bits that flag a whole triad (system integrity, start-up, outside operating
/// conditions, overload, measurement-channel error): bits 3–7.
pub const STATUS_TRIAD_BITS: u8 = 0xF8;

/// Default `gyro_output`.
pub const DEFAULT_GYRO_OUTPUT: GyroOutput = GyroOutput::Rate;
/// Default `accel_output`.
pub const DEFAULT_ACCEL_OUTPUT: AccelOutput = AccelOutput::Acceleration;
/// Default `accel_range_g`: 10 g, the most common part number.
pub const DEFAULT_ACCEL_RANGE: AccelRange = AccelRange::G10;
/// Default `rate_hz`: 2000 samples/s, the factory setting.
pub const DEFAULT_RATE_HZ: f64 = 2000.0;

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
    pub fn g_per_lsb(self) -> f64 {
        match self {
            AccelRange::G5 => 1.0 / 1_048_576.0,
            AccelRange::G10 => 1.0 / 524_288.0,
            AccelRange::G30 => 1.0 / 262_144.0,
            AccelRange::G80 => 1.0 / 65_536.0,
        }
    }

    /// Velocity-increment scale, m/s per LSB per sample: 2^-23, 2^-22, 2^-21, 2^-19.
    pub fn m_s_per_lsb(self) -> f64 {
        match self {
            AccelRange::G5 => 1.0 / 8_388_608.0,
            AccelRange::G10 => 1.0 / 4_194_304.0,
            AccelRange::G30 => 1.0 / 2_097_152.0,
            AccelRange::G80 => 1.0 / 524_288.0,
        }
    }
}

/// Config `[source.stim300]` (interface §2).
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
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_rate("rate_hz", self.rate_hz)
    }

    /// Factor from a gyro LSB to rad/s.
    fn gyro_scale(&self) -> f64 {
        match self.gyro_output {
            GyroOutput::Rate => GYRO_RATE_DEG_S_PER_LSB * DEG,
            GyroOutput::Increment => GYRO_INCREMENT_DEG_PER_LSB * DEG * self.rate_hz,
        }
    }

    /// Factor from an accelerometer LSB to m/s².
    fn accel_scale(&self) -> f64 {
        match self.accel_output {
            AccelOutput::Acceleration => self.accel_range_g.g_per_lsb() * STANDARD_GRAVITY_M_S2,
            AccelOutput::Increment => self.accel_range_g.m_s_per_lsb() * self.rate_hz,
        }
    }
}

/// What a datagram ID carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Layout {
    /// The ID byte.
    pub id: u8,
    /// Accelerometer group present.
    pub accel: bool,
    /// Inclinometer group present.
    pub incl: bool,
    /// Temperature groups present (one per sensor group present).
    pub temperature: bool,
    /// PPS / AUX group present.
    pub aux: bool,
    /// Zero bytes appended for the CRC calculation only.
    pub dummy_bytes: usize,
}

/// The eight base IDs with their groups and dummy-byte counts (protocols.md table).
const BASE: [(u8, bool, bool, bool, usize); 8] = [
    (0x90, false, false, false, 2),
    (0x91, true, false, false, 0),
    (0x92, false, true, false, 0),
    (0x93, true, true, false, 2),
    (0x94, false, false, true, 3),
    (0xA5, true, false, true, 2),
    (0xA6, false, true, true, 2),
    (0xA7, true, true, true, 1),
];

/// Every datagram ID the decoder knows: the eight base IDs, their PPS twins `0xF0`–`0xF7` and
/// their AUX twins `0x98`–`0x9C`, `0xAD`–`0xAF`.
pub const IDS: [u8; 24] = [
    0x90, 0x91, 0x92, 0x93, 0x94, 0xA5, 0xA6, 0xA7, // base
    0xF0, 0xF1, 0xF2, 0xF3, 0xF4, 0xF5, 0xF6, 0xF7, // PPS
    0x98, 0x99, 0x9A, 0x9B, 0x9C, 0xAD, 0xAE, 0xAF, // AUX
];

impl Layout {
    /// The layout of a datagram ID, or `None` for an ID outside the table.
    pub fn of(id: u8) -> Option<Layout> {
        let (base, aux) = match id {
            0x90..=0x94 | 0xA5..=0xA7 => (id, false),
            0xF0..=0xF4 => (0x90 + (id - 0xF0), true),
            0xF5..=0xF7 => (0xA5 + (id - 0xF5), true),
            0x98..=0x9C | 0xAD..=0xAF => (id - 8, true),
            _ => return None,
        };
        let &(_, accel, incl, temperature, dummy_bytes) =
            BASE.iter().find(|entry| entry.0 == base)?;
        Some(Layout {
            id,
            accel,
            incl,
            temperature,
            aux,
            dummy_bytes,
        })
    }

    /// Sensor groups present (gyro, accel, inclinometer).
    fn groups(&self) -> usize {
        1 + usize::from(self.accel) + usize::from(self.incl)
    }

    /// The datagram's length without CR LF, bytes.
    pub fn frame_len(&self) -> usize {
        let temps = if self.temperature {
            7 * self.groups()
        } else {
            0
        };
        1 + 10 * self.groups() + temps + if self.aux { 4 } else { 0 } + 1 + 2 + 4
    }
}

/// A triad of 24-bit values and its status byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Triad {
    /// X, Y, Z, raw LSBs.
    pub raw: [i32; 3],
    /// The group's status byte.
    pub status: u8,
}

/// One datagram, as sent: raw LSBs, CRC checked. For example `0x93` (38 bytes):
///
/// ```text
///  0  1            10 11           20 21           30 31  32   34       38
///  |ID| gyro XYZ     |st| accel XYZ  |st| incl XYZ   |st|cnt|lat |CRC     |
///       3 × i24            3 × i24         3 × i24         u8  u16  + 2 dummy bytes in the CRC
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stim300Frame {
    /// What the ID carries.
    pub layout: Layout,
    /// Gyro group.
    pub gyro: Triad,
    /// Accelerometer group, if the ID has it.
    pub accel: Option<Triad>,
    /// Inclinometer group, if the ID has it.
    pub incl: Option<Triad>,
    /// Temperatures (gyro, then accel and inclinometer where present; i16 × 2^-8 °C) and
    /// their status bytes, if the ID has them.
    pub temperatures: Option<[([i16; 3], u8); 3]>,
    /// The PPS / AUX value and status, if the ID has them.
    pub aux: Option<(i32, u8)>,
    /// Sample counter.
    pub counter: u8,
    /// Latency, µs.
    pub latency_us: u16,
    /// The CRC as sent (and verified).
    pub crc: u32,
}

/// Why bytes are not a STIM300 datagram.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Stim300Error {
    /// Nothing, or not the whole datagram yet.
    #[error("incomplete: need {needed} bytes, have {available}")]
    Incomplete {
        /// Bytes the datagram needs.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The first byte is not a datagram ID in the table.
    #[error("unknown datagram id {0:#04x}")]
    UnknownId(u8),
    /// The CRC does not match.
    #[error("CRC mismatch: computed {computed:#010x}, datagram says {found:#010x}")]
    Crc {
        /// CRC over the covered bytes and dummies.
        computed: u32,
        /// CRC in the datagram.
        found: u32,
    },
}

#[inline]
fn be_i24(b: &[u8], at: usize) -> i32 {
    i32::from_be_bytes([b[at], b[at + 1], b[at + 2], 0]) >> 8
}

fn triad(b: &[u8], at: usize) -> Triad {
    Triad {
        raw: [be_i24(b, at), be_i24(b, at + 3), be_i24(b, at + 6)],
        status: b[at + 9],
    }
}

fn temps(b: &[u8], at: usize) -> ([i16; 3], u8) {
    let t = |i: usize| i16::from_be_bytes([b[at + i], b[at + i + 1]]);
    ([t(0), t(2), t(4)], b[at + 6])
}

/// The CRC of a datagram's covered bytes plus its dummy bytes.
fn datagram_crc(covered: &[u8], dummy_bytes: usize) -> u32 {
    let mut digest = CRC32_MPEG2.digest();
    digest.update(covered);
    digest.update(&[0u8; 3][..dummy_bytes.min(3)]);
    digest.finalize()
}

/// Parses the datagram at the start of `bytes` (CR LF and anything after it are ignored).
pub fn parse(bytes: &[u8]) -> Result<Stim300Frame, Stim300Error> {
    let Some(&id) = bytes.first() else {
        return Err(Stim300Error::Incomplete {
            needed: 1,
            available: 0,
        });
    };
    let layout = Layout::of(id).ok_or(Stim300Error::UnknownId(id))?;
    let len = layout.frame_len();
    let Some(b) = bytes.get(..len) else {
        return Err(Stim300Error::Incomplete {
            needed: len,
            available: bytes.len(),
        });
    };
    let found = u32::from_be_bytes([b[len - 4], b[len - 3], b[len - 2], b[len - 1]]);
    let computed = datagram_crc(&b[..len - 4], layout.dummy_bytes);
    if computed != found {
        return Err(Stim300Error::Crc { computed, found });
    }
    let mut at = 1;
    let mut group = |present: bool| {
        present.then(|| {
            let t = triad(b, at);
            at += 10;
            t
        })
    };
    let gyro = group(true).unwrap_or_default();
    let accel = group(layout.accel);
    let incl = group(layout.incl);
    let temperatures = layout.temperature.then(|| {
        let mut out = [([0i16; 3], 0u8); 3];
        for (slot, present) in [true, layout.accel, layout.incl].into_iter().enumerate() {
            if present {
                out[slot] = temps(b, at);
                at += 7;
            }
        }
        out
    });
    let aux = layout.aux.then(|| {
        let v = (be_i24(b, at), b[at + 3]);
        at += 4;
        v
    });
    Ok(Stim300Frame {
        layout,
        gyro,
        accel,
        incl,
        temperatures,
        aux,
        counter: b[at],
        latency_us: u16::from_be_bytes([b[at + 1], b[at + 2]]),
        crc: found,
    })
}

fn valid(status: u8) -> [bool; 3] {
    let triad_ok = status & STATUS_TRIAD_BITS == 0;
    [0, 1, 2].map(|i| triad_ok && status & (1 << i) == 0)
}

/// The STIM300 decoder: bytes to [`Record::Sample`]s, with resynchronisation and counts.
///
/// A datagram ID without an accelerometer group (`0x90`, `0x92`, `0x94`, `0xA6` and twins)
/// yields a sample with a zero accelerometer marked invalid, so the estimator's `sensor_status`
/// check says why no latitude comes. `status.raw` packs the status bytes: bits 0–7 gyro, 8–15
/// accelerometer, 16–23 inclinometer, 24–31 the OR of the temperature and PPS/AUX status bytes.
///
/// A byte that is not a known ID right after a good datagram (the decoder was in step) counts
/// one `unknown_id`; while searching, such bytes are just garbage.
#[derive(Clone, Debug)]
pub struct Stim300Codec {
    gyro_scale: f64,
    accel_scale: f64,
    period_s: f64,
    counter: Counter,
    /// The last bytes consumed ended a good datagram (and maybe its CR LF): a non-ID byte now is
    /// an unknown datagram rather than noise.
    in_step: bool,
    /// The last bytes consumed were a good datagram itself: a CR LF may follow.
    crlf_may_follow: bool,
    counts: FrameCounts,
}

impl Stim300Codec {
    /// A decoder for a device with these settings.
    pub fn new(settings: &Stim300Settings) -> Stim300Codec {
        Stim300Codec {
            gyro_scale: settings.gyro_scale(),
            accel_scale: settings.accel_scale(),
            period_s: 1.0 / settings.rate_hz,
            counter: Counter::learned(8),
            in_step: false,
            crlf_may_follow: false,
            counts: FrameCounts::default(),
        }
    }

    /// The counts since this decoder was made.
    pub fn counts(&self) -> FrameCounts {
        self.counts
    }

    fn sample(&mut self, f: &Stim300Frame) -> Sample {
        self.counts.dropped += self.counter.observe(u64::from(f.counter)).missing;
        let g = self.gyro_scale;
        let gyro = Vector3::new(
            f64::from(f.gyro.raw[0]) * g,
            f64::from(f.gyro.raw[1]) * g,
            f64::from(f.gyro.raw[2]) * g,
        );
        let (accel, accel_valid, accel_status) = match f.accel {
            Some(t) => {
                let a = self.accel_scale;
                (
                    Vector3::new(
                        f64::from(t.raw[0]) * a,
                        f64::from(t.raw[1]) * a,
                        f64::from(t.raw[2]) * a,
                    ),
                    valid(t.status),
                    t.status,
                )
            }
            None => (Vector3::zeros(), [false; 3], 0),
        };
        let others = f
            .temperatures
            .map_or(0, |t| t.iter().fold(0, |s, x| s | x.1))
            | f.aux.map_or(0, |a| a.1);
        let raw = u32::from(f.gyro.status)
            | u32::from(accel_status) << 8
            | u32::from(f.incl.map_or(0, |t| t.status)) << 16
            | u32::from(others) << 24;
        Sample {
            time_s: self.counter.ticks() as f64 / SAMPLE_CLOCK_HZ,
            dt_s: self.period_s,
            gyro,
            accel,
            status: DeviceStatus {
                gyro_valid: valid(f.gyro.status),
                accel_valid,
                raw,
            },
            sequence: Some(u32::from(f.counter)),
        }
    }
}

impl Decoder for Stim300Codec {
    type Item = Record;
    type Error = io::Error;

    fn decode(&mut self, buf: &mut BytesMut) -> io::Result<Option<Record>> {
        Ok(resync::decode(self, buf))
    }

    fn decode_eof(&mut self, buf: &mut BytesMut) -> io::Result<Option<Record>> {
        Ok(resync::decode_eof(self, buf))
    }
}

/// The STIM300's part of the resynchronising rule.
impl FrameCodec for Stim300Codec {
    type Frame = Stim300Frame;

    #[inline(always)]
    fn start(&mut self, buf: &[u8]) -> Start<Stim300Frame> {
        if self.crlf_may_follow {
            // An optional CR LF after a good datagram is a separator, not garbage.
            match buf.len() {
                0 => return Start::Incomplete,
                1 if buf[0] == b'\r' => return Start::Incomplete,
                _ if buf.starts_with(b"\r\n") => {
                    self.crlf_may_follow = false;
                    return Start::Separator(2);
                }
                _ => {}
            }
            self.crlf_may_follow = false;
        }
        match parse(buf) {
            Ok(frame) => Start::Frame {
                len: frame.layout.frame_len(),
                frame,
            },
            Err(Stim300Error::Incomplete { .. }) => Start::Incomplete,
            Err(Stim300Error::UnknownId(_)) => {
                if self.in_step {
                    self.counts.unknown_id += 1;
                }
                Start::Garbage(1)
            }
            Err(Stim300Error::Crc { .. }) => Start::BadChecksum,
        }
    }

    #[inline(always)]
    fn record(&mut self, frame: Stim300Frame) -> Record {
        self.in_step = true;
        self.crlf_may_follow = true;
        Record::Sample(self.sample(&frame))
    }

    fn counts_mut(&mut self) -> &mut FrameCounts {
        &mut self.counts
    }

    /// A datagram cut short by the end of the stream; a lone CR after a good datagram is just
    /// garbage.
    fn cut_short(&self, tail: &[u8]) -> bool {
        !(self.crlf_may_follow && tail == b"\r")
    }

    fn skipped(&mut self) {
        self.in_step = false;
        self.crlf_may_follow = false;
    }
}

fn quantise(x: f64, scale: f64) -> i32 {
    const MAX: f64 = 8_388_607.0; // 2^23 − 1
    (x / scale).round().clamp(-MAX - 1.0, MAX) as i32
}

fn put_i24(out: &mut Vec<u8>, v: i32) {
    out.extend_from_slice(&v.to_be_bytes()[1..]);
}

fn status_byte(valid: [bool; 3]) -> u8 {
    (0..3).fold(0, |s, i| s | (u8::from(!valid[i]) << i))
}

/// Writes `sample` as datagram `id`, as the device would with `settings`: the inverse of the
/// decoder, quantised to the datasheet's LSBs (and saturated at ±2^23). The inclinometer group,
/// where the ID has one, carries the accelerometer's reading (both measure specific force);
/// temperatures are [`ENCODE_TEMPERATURE_C`], the PPS/AUX value 0. Status bytes flag the invalid
/// channels. Returns `UnknownId` for an ID outside the table.
pub fn encode(
    sample: &Sample,
    settings: &Stim300Settings,
    id: u8,
    counter: u8,
    crlf: bool,
    out: &mut Vec<u8>,
) -> Result<(), Stim300Error> {
    let layout = Layout::of(id).ok_or(Stim300Error::UnknownId(id))?;
    let start = out.len();
    out.push(id);
    let g = settings.gyro_scale();
    for v in sample.gyro.iter() {
        put_i24(out, quantise(*v, g));
    }
    out.push(status_byte(sample.status.gyro_valid));
    if layout.accel {
        let a = settings.accel_scale();
        for v in sample.accel.iter() {
            put_i24(out, quantise(*v, a));
        }
        out.push(status_byte(sample.status.accel_valid));
    }
    if layout.incl {
        for v in sample.accel.iter() {
            put_i24(out, quantise(*v, INCL_G_PER_LSB * STANDARD_GRAVITY_M_S2));
        }
        out.push(0);
    }
    if layout.temperature {
        let t = (ENCODE_TEMPERATURE_C / TEMPERATURE_C_PER_LSB) as i16;
        for _ in 0..layout.groups() {
            for _ in 0..3 {
                out.extend_from_slice(&t.to_be_bytes());
            }
            out.push(0);
        }
    }
    if layout.aux {
        put_i24(out, 0);
        out.push(0);
    }
    out.push(counter);
    out.extend_from_slice(&ENCODE_LATENCY_US.to_be_bytes());
    let crc = datagram_crc(&out[start..], layout.dummy_bytes);
    out.extend_from_slice(&crc.to_be_bytes());
    if crlf {
        out.extend_from_slice(b"\r\n");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn decode_all(codec: &mut Stim300Codec, bytes: &[u8]) -> Vec<Sample> {
        let mut buf = BytesMut::from(bytes);
        let mut out = Vec::new();
        while let Some(Record::Sample(s)) = codec.decode_eof(&mut buf).unwrap() {
            out.push(s);
        }
        assert!(buf.is_empty());
        out
    }

    /// Builds datagram bytes straight from the datasheet layout, independently of [`encode`]:
    /// ID, groups in order, counter, latency, then the CRC over all of that plus `dummies` zero
    /// bytes.
    fn datasheet_datagram(id: u8, groups: &[&[u8]], counter: u8, dummies: usize) -> Vec<u8> {
        let mut d = vec![id];
        for g in groups {
            d.extend_from_slice(g);
        }
        d.push(counter);
        d.extend_from_slice(&[0x01, 0x2C]); // latency 300 µs
        let mut covered = d.clone();
        covered.extend(std::iter::repeat_n(0u8, dummies));
        assert_eq!(
            covered.len() % 4,
            0,
            "covered length must be a multiple of 4"
        );
        let crc = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2).checksum(&covered);
        d.extend_from_slice(&crc.to_be_bytes());
        d
    }

    // Groups, as bytes, from the datasheet's field widths.
    const GYRO: [u8; 10] = [
        0x00, 0x40, 0x00, // X = 16384 LSB = 1 °/s
        0xFF, 0xC0, 0x00, // Y = −16384 LSB = −1 °/s
        0x00, 0x00, 0x01, // Z = 1 LSB
        0x00, // status OK
    ];
    const ACCEL: [u8; 10] = [
        0x00, 0x00, 0x00, // X = 0
        0x00, 0x00, 0x00, // Y = 0
        0x08, 0x00, 0x00, // Z = 524288 LSB = 1 g at 10 g range
        0x00, // status OK
    ];
    const INCL: [u8; 10] = [0, 0, 0, 0, 0, 0, 0x40, 0, 0, 0]; // Z = 1 g
    const TEMP: [u8; 7] = [0x19, 0x00, 0x19, 0x00, 0x19, 0x00, 0x00]; // 25 °C × 3, OK
    const AUX: [u8; 4] = [0, 0, 0, 0];

    #[test]
    fn datagrams_from_the_datasheet_layout_decode_for_every_id() {
        for id in IDS {
            let l = Layout::of(id).unwrap();
            let mut groups: Vec<&[u8]> = vec![&GYRO];
            if l.accel {
                groups.push(&ACCEL);
            }
            if l.incl {
                groups.push(&INCL);
            }
            if l.temperature {
                for _ in 0..l.groups() {
                    groups.push(&TEMP);
                }
            }
            if l.aux {
                groups.push(&AUX);
            }
            let bytes = datasheet_datagram(id, &groups, 42, l.dummy_bytes);
            assert_eq!(bytes.len(), l.frame_len(), "id {id:#04x}");
            let f = parse(&bytes).unwrap_or_else(|e| panic!("id {id:#04x}: {e}"));
            assert_eq!(f.gyro.raw, [16384, -16384, 1]);
            assert_eq!(f.counter, 42);
            assert_eq!(f.latency_us, 300);
            assert_eq!(f.accel.is_some(), l.accel);
            if l.temperature {
                assert_eq!(f.temperatures.unwrap()[0].0, [0x1900; 3]);
            }
            let mut codec = Stim300Codec::new(&Stim300Settings::default());
            let out = decode_all(&mut codec, &bytes);
            assert_eq!(out.len(), 1);
            assert!((out[0].gyro.x - 1f64.to_radians()).abs() < 1e-15);
            assert!((out[0].gyro.y + 1f64.to_radians()).abs() < 1e-15);
            if l.accel {
                assert!((out[0].accel.z - STANDARD_GRAVITY_M_S2).abs() < 1e-12);
                assert!(out[0].status.all_valid());
            } else {
                assert_eq!(out[0].status.accel_valid, [false; 3]);
            }
            // Wrong dummy count → CRC fails, for every ID.
            for wrong in 0..4 {
                if wrong != l.dummy_bytes {
                    let mut covered = bytes[..bytes.len() - 4].to_vec();
                    covered.extend(std::iter::repeat_n(0u8, wrong));
                    let crc = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2).checksum(&covered);
                    let mut b = bytes.clone();
                    let n = b.len();
                    b[n - 4..].copy_from_slice(&crc.to_be_bytes());
                    assert!(matches!(parse(&b), Err(Stim300Error::Crc { .. })));
                }
            }
        }
    }

    #[test]
    fn lengths_and_dummy_bytes_match_the_datasheet() {
        let len = |id| Layout::of(id).unwrap().frame_len();
        assert_eq!(len(0x90), 18);
        assert_eq!(len(0x93), 38);
        assert_eq!(len(0xA7), 59);
        assert_eq!(len(0xF7), 63);
        let dummies: Vec<usize> = [0x90, 0x91, 0x92, 0x93, 0x94, 0xA5, 0xA6, 0xA7]
            .iter()
            .map(|&id| Layout::of(id).unwrap().dummy_bytes)
            .collect();
        assert_eq!(dummies, [2, 0, 0, 2, 3, 2, 2, 1]);
        for id in IDS {
            let l = Layout::of(id).unwrap();
            assert_eq!((l.frame_len() - 4 + l.dummy_bytes) % 4, 0, "{id:#04x}");
        }
        // Twins: same groups plus PPS/AUX, same dummies.
        for (twin, base) in [
            (0xF0, 0x90),
            (0xF5, 0xA5),
            (0xF7, 0xA7),
            (0x98, 0x90),
            (0x9C, 0x94),
            (0xAF, 0xA7),
        ] {
            let (t, b) = (Layout::of(twin).unwrap(), Layout::of(base).unwrap());
            assert!(t.aux && !b.aux);
            assert_eq!(
                (t.accel, t.incl, t.temperature, t.dummy_bytes),
                (b.accel, b.incl, b.temperature, b.dummy_bytes)
            );
            assert_eq!(t.frame_len(), b.frame_len() + 4);
        }
        assert_eq!(Layout::of(0x95), None);
        assert_eq!(Layout::of(0xF8), None);
        assert_eq!(Layout::of(0xAC), None);
    }

    #[test]
    fn status_bytes_set_the_valid_flags() {
        let mut g = GYRO;
        g[9] = 0x02; // channel Y flagged
        let mut a = ACCEL;
        a[9] = 0x10; // overload: whole triad
        let bytes = datasheet_datagram(0x91, &[&g, &a], 0, 0);
        let out = decode_all(&mut Stim300Codec::new(&Stim300Settings::default()), &bytes);
        assert_eq!(out[0].status.gyro_valid, [true, false, true]);
        assert_eq!(out[0].status.accel_valid, [false; 3]);
        assert_eq!(out[0].status.raw, 0x1002);
    }

    #[test]
    fn counter_step_is_learned_and_gaps_counted() {
        let s = Stim300Settings {
            rate_hz: 500.0,
            ..Stim300Settings::default()
        };
        let sample = Sample::new(0.0, 2e-3, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
        let mut bytes = Vec::new();
        // Step 4 (2000 / 500), wrapping at 256, with one datagram lost (counter 8).
        for c in [248u8, 252, 0, 4, 12, 16] {
            encode(&sample, &s, 0x93, c, true, &mut bytes).unwrap();
        }
        let mut codec = Stim300Codec::new(&s);
        let out = decode_all(&mut codec, &bytes);
        assert_eq!(out.len(), 6);
        assert_eq!(codec.counts().dropped, 1);
        assert!((out[1].time_s - out[0].time_s - 2e-3).abs() < 1e-12);
        assert!((out[4].time_s - out[3].time_s - 4e-3).abs() < 1e-12);
        assert_eq!(out[0].dt_s, 2e-3);
        let c = codec.counts();
        assert_eq!((c.garbage_bytes, c.good), (0, 6));
    }

    #[test]
    fn unknown_id_in_step_is_counted_once() {
        let s = Stim300Settings::default();
        let sample = Sample::new(0.0, 5e-4, Vector3::zeros(), Vector3::zeros());
        let mut bytes = Vec::new();
        encode(&sample, &s, 0x91, 0, false, &mut bytes).unwrap();
        bytes.extend_from_slice(&[0x55, 0x00, 0x13]);
        encode(&sample, &s, 0x91, 1, false, &mut bytes).unwrap();
        let mut codec = Stim300Codec::new(&s);
        assert_eq!(decode_all(&mut codec, &bytes).len(), 2);
        let c = codec.counts();
        assert_eq!((c.unknown_id, c.garbage_bytes, c.crc), (1, 3, 0));
    }

    #[test]
    fn increments_are_divided_by_the_period() {
        let s = Stim300Settings {
            gyro_output: GyroOutput::Increment,
            accel_output: AccelOutput::Increment,
            accel_range_g: AccelRange::G80,
            rate_hz: 1000.0,
        };
        // 2^21 LSB = 1° in one 1 ms sample = 1000 °/s; 2^19 LSB = 1 m/s in 1 ms = 1000 m/s².
        let g = [0x20, 0x00, 0x00, 0, 0, 0, 0, 0, 0, 0];
        let a = [0, 0, 0, 0, 0, 0, 0x08, 0x00, 0x00, 0];
        let bytes = datasheet_datagram(0x91, &[&g, &a], 0, 0);
        let out = decode_all(&mut Stim300Codec::new(&s), &bytes);
        assert!((out[0].gyro.x - 1000f64.to_radians()).abs() < 1e-9);
        assert!((out[0].accel.z - 1000.0).abs() < 1e-9);
    }

    #[test]
    fn accel_ranges_scale() {
        for (range, lsb_per_g) in [(5u32, 1 << 20), (10, 1 << 19), (30, 1 << 18), (80, 1 << 16)] {
            let s = Stim300Settings {
                accel_range_g: AccelRange::try_from(range).unwrap(),
                ..Stim300Settings::default()
            };
            let raw: i32 = lsb_per_g;
            let mut a = [0u8; 10];
            a[6..9].copy_from_slice(&raw.to_be_bytes()[1..]);
            let bytes = datasheet_datagram(0x91, &[&GYRO, &a], 0, 0);
            let out = decode_all(&mut Stim300Codec::new(&s), &bytes);
            assert!(
                (out[0].accel.z - STANDARD_GRAVITY_M_S2).abs() < 1e-12,
                "{range} g"
            );
        }
    }

    #[test]
    fn settings_parse_with_the_config_spellings() {
        // What --check-config prints must read back the same.
        let d = Stim300Settings::default();
        assert_eq!(
            toml::from_str::<Stim300Settings>(&toml::to_string(&d).unwrap()).unwrap(),
            d
        );
        let s: Stim300Settings = toml::from_str(
            "gyro_output = \"increment\"\naccel_output = \"increment\"\naccel_range_g = 80\nrate_hz = 250.0",
        )
        .unwrap();
        assert_eq!(s.accel_range_g, AccelRange::G80);
        assert_eq!(s.gyro_output, GyroOutput::Increment);
        let d: Stim300Settings = toml::from_str("").unwrap();
        assert_eq!(d, Stim300Settings::default());
        assert_eq!(u32::from(d.accel_range_g), 10);
        assert_eq!(d.rate_hz, 2000.0);
        let e = toml::from_str::<Stim300Settings>("accel_range_g = 20").unwrap_err();
        assert!(e.to_string().contains("5, 10, 30 or 80"), "{e}");
        assert!(toml::from_str::<Stim300Settings>("gyro = \"rate\"").is_err());
    }

    #[test]
    fn split_at_every_boundary_decodes_the_same() {
        let s = Stim300Settings::default();
        let sample = Sample::new(
            0.0,
            5e-4,
            Vector3::new(0.01, -0.02, 0.03),
            Vector3::new(0.1, 0.2, 9.8),
        );
        let mut stream = Vec::new();
        encode(&sample, &s, 0x90, 0, true, &mut stream).unwrap();
        encode(&sample, &s, 0xA7, 1, false, &mut stream).unwrap();
        encode(&sample, &s, 0xF3, 2, true, &mut stream).unwrap();
        let whole = decode_all(&mut Stim300Codec::new(&s), &stream);
        assert_eq!(whole.len(), 3);
        for cut in 0..=stream.len() {
            for cut2 in (cut..=stream.len()).step_by(3) {
                let mut codec = Stim300Codec::new(&s);
                let mut buf = BytesMut::new();
                let mut out = Vec::new();
                for part in [&stream[..cut], &stream[cut..cut2], &stream[cut2..]] {
                    buf.extend_from_slice(part);
                    while let Some(Record::Sample(r)) = codec.decode(&mut buf).unwrap() {
                        out.push(r);
                    }
                }
                while let Some(Record::Sample(r)) = codec.decode_eof(&mut buf).unwrap() {
                    out.push(r);
                }
                assert_eq!(out, whole, "cuts at {cut}, {cut2}");
                assert_eq!(codec.counts().garbage_bytes, 0);
            }
        }
    }

    fn arb_settings() -> impl Strategy<Value = Stim300Settings> {
        (
            prop_oneof![Just(GyroOutput::Rate), Just(GyroOutput::Increment)],
            prop_oneof![
                Just(AccelOutput::Acceleration),
                Just(AccelOutput::Increment)
            ],
            prop_oneof![
                Just(AccelRange::G5),
                Just(AccelRange::G10),
                Just(AccelRange::G30),
                Just(AccelRange::G80)
            ],
            prop_oneof![Just(125.0), Just(500.0), Just(2000.0)],
        )
            .prop_map(|(gyro_output, accel_output, accel_range_g, rate_hz)| {
                Stim300Settings {
                    gyro_output,
                    accel_output,
                    accel_range_g,
                    rate_hz,
                }
            })
    }

    fn arb_sample() -> impl Strategy<Value = Sample> {
        let w = || -6.0f64..6.0; // rad/s, inside ±400 °/s
        let a = || -40.0f64..40.0; // m/s², inside ±5 g
        ((w(), w(), w()), (a(), a(), a()), any::<[bool; 6]>()).prop_map(|(g, acc, v)| Sample {
            time_s: 0.0,
            dt_s: 0.0,
            gyro: Vector3::new(g.0, g.1, g.2),
            accel: Vector3::new(acc.0, acc.1, acc.2),
            status: DeviceStatus {
                gyro_valid: [v[0], v[1], v[2]],
                accel_valid: [v[3], v[4], v[5]],
                raw: 0,
            },
            sequence: None,
        })
    }

    proptest! {
        #[test]
        fn round_trip(settings in arb_settings(), sample in arb_sample(), id in proptest::sample::select(IDS.to_vec()), counter in any::<u8>(), crlf in any::<bool>()) {
            let mut bytes = Vec::new();
            encode(&sample, &settings, id, counter, crlf, &mut bytes).unwrap();
            let l = Layout::of(id).unwrap();
            prop_assert_eq!(bytes.len(), l.frame_len() + if crlf { 2 } else { 0 });
            let mut codec = Stim300Codec::new(&settings);
            let out = decode_all(&mut codec, &bytes);
            prop_assert_eq!(out.len(), 1);
            let d = out[0];
            let half_g = settings.gyro_scale() / 2.0 + 1e-15;
            let half_a = settings.accel_scale() / 2.0 + 1e-12;
            for i in 0..3 {
                prop_assert!((d.gyro[i] - sample.gyro[i]).abs() <= half_g);
                if l.accel {
                    prop_assert!((d.accel[i] - sample.accel[i]).abs() <= half_a);
                }
            }
            prop_assert_eq!(d.status.gyro_valid, sample.status.gyro_valid);
            if l.accel {
                prop_assert_eq!(d.status.accel_valid, sample.status.accel_valid);
            }
            prop_assert_eq!(d.sequence, Some(u32::from(counter)));
            prop_assert_eq!(codec.counts().garbage_bytes, 0);
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut codec = Stim300Codec::new(&Stim300Settings::default());
            let mut buf = BytesMut::from(&bytes[..]);
            while codec.decode_eof(&mut buf).unwrap().is_some() {}
            prop_assert!(buf.is_empty());
        }

        #[test]
        fn garbage_between_datagrams_loses_nothing(
            frames in proptest::collection::vec((arb_sample(), proptest::sample::select(IDS.to_vec())), 1..15),
            garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..80), 15),
            crlf in any::<bool>(),
        ) {
            let settings = Stim300Settings::default();
            let mut stream = Vec::new();
            let mut garbage_len = 0;
            for (i, (s, id)) in frames.iter().enumerate() {
                let mut g = garbage[i].clone();
                // A CR LF right after a datagram is taken as its terminator, not garbage.
                if g.starts_with(b"\r\n") {
                    g.clear();
                }
                garbage_len += g.len();
                stream.extend_from_slice(&g);
                encode(s, &settings, *id, i as u8, crlf, &mut stream).unwrap();
            }
            let mut codec = Stim300Codec::new(&settings);
            let out = decode_all(&mut codec, &stream);
            prop_assert_eq!(out.len(), frames.len());
            for (d, (s, _)) in out.iter().zip(&frames) {
                prop_assert!((d.gyro.x - s.gyro.x).abs() <= 1e-6);
            }
            let c = codec.counts();
            prop_assert_eq!(c.garbage_bytes, garbage_len as u64);
            prop_assert_eq!(c.dropped, 0);
        }
    }
}
