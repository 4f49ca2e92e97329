//! The KVH decoder: bytes to [`Record`]s, by the shared resynchronising rule
//! ([`crate::frame::resync`]).

use bytes::BytesMut;
use nalgebra::Vector3;

use super::settings::KvhSettings;
use super::wire::{
    HEADER_FORMAT_A, KvhError, KvhFormat, KvhFrame, KvhMessage, LEN_FORMAT_A, LEN_FORMAT_B,
    LEN_FORMAT_C, SEQUENCE_MODULUS, SYNC, check_imu, parse, read_imu,
};
use crate::frame::counter::Counter;
use crate::frame::counts::FrameCounts;
use crate::frame::health::{DeviceHealth, DeviceKind};
use crate::frame::resync::{self, FrameCodec, Start};
use crate::sample::{DeviceStatus, Record, Sample};

/// The device status of every status byte: bits 0–2 gyro X/Y/Z valid, bits 4–6 accelerometer
/// X/Y/Z valid (manual table 5-8). A table, because one 12-byte copy is cheaper than six bit
/// tests on the hot path.
static STATUS: [DeviceStatus; 256] = {
    let mut table = [DeviceStatus::OK; 256];
    let mut i = 0;
    while i < 256 {
        let s = i as u8;
        table[i] = DeviceStatus::new(
            [s & 0x01 != 0, s & 0x02 != 0, s & 0x04 != 0],
            [s & 0x10 != 0, s & 0x20 != 0, s & 0x40 != 0],
            s as u32,
        );
        i += 1;
    }
    table
};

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
pub(crate) struct KvhCodec {
    units: Units,
    period_us: u64,
    sequence: Counter,
    /// Last raw timestamp and the unwrapped µs count (Format B).
    clock: Option<(u32, u64)>,
    counts: FrameCounts,
    health: DeviceHealth,
}

impl KvhCodec {
    /// A decoder for a device with these settings.
    pub(crate) fn new(settings: &KvhSettings) -> KvhCodec {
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
            health: DeviceHealth::new(DeviceKind::Kvh1750),
        }
    }

    /// The counts since this decoder was made.
    pub(crate) fn counts(&self) -> FrameCounts {
        self.counts
    }

    /// What the device has said of itself: status, temperature, built-in test.
    pub(crate) fn health(&self) -> DeviceHealth {
        self.health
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
        let status = STATUS[usize::from(f.status)];
        self.health.observe(&status, time_s);
        self.health.status = Some(u32::from(f.status));
        // Formats A and B carry the temperature in every frame, C in every fourth.
        match (f.temperature, f.aux) {
            (Some(t), _) => self.health.temperature_c = f32::from(t),
            (None, Some(t)) if f.sequence.is_multiple_of(4) => self.health.temperature_c = t,
            _ => {}
        }
        Sample {
            time_s,
            dt_s: self.units.period_s,
            gyro,
            accel,
            status,
        }
    }
}

impl KvhCodec {
    /// The next record from the bytes at the start of `bytes`, and how many bytes it took: see
    /// [`resync::decode_slice`].
    #[inline(always)]
    pub(crate) fn decode_slice(&mut self, bytes: &[u8]) -> (Option<Record>, usize) {
        // The steady state of a default-configured device, a whole Format A frame at the start,
        // checked and read with constant offsets; everything else by the rule.
        if let Some(frame) = bytes.first_chunk::<LEN_FORMAT_A>()
            && frame[..4] == HEADER_FORMAT_A
            && check_imu(KvhFormat::A, frame).is_ok()
        {
            self.counts.good += 1;
            let f = read_imu(KvhFormat::A, frame);
            return (Some(Record::Sample(self.sample(&f))), LEN_FORMAT_A);
        }
        self.decode_slow(bytes)
    }

    /// Everything but a whole, good Format A frame: other formats, BIT messages, garbage, bad
    /// frames.
    #[inline(never)]
    fn decode_slow(&mut self, bytes: &[u8]) -> (Option<Record>, usize) {
        resync::decode_slice(self, bytes)
    }
}

/// Decoding, one item at a time; bad input is counted ([`FrameCounts`]), never an error.
impl KvhCodec {
    /// The next item from the start of `buf`, which loses the bytes it took; `None` when
    /// `buf` holds no whole frame (what is left is the start of one).
    #[inline]
    #[cfg(test)]
    pub(crate) fn decode(&mut self, buf: &mut BytesMut) -> Option<Record> {
        let (record, used) = self.decode_slice(buf);
        bytes::Buf::advance(buf, used);
        record
    }

    /// The next item of `buf` at the end of the stream: a frame cut short is counted
    /// (`length`) and dropped, so that `buf` ends empty.
    pub(crate) fn decode_eof(&mut self, buf: &mut BytesMut) -> Option<Record> {
        resync::decode_eof(self, buf)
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
            KvhMessage::Bit(report) => {
                self.health.bit = Some(report);
                Record::SelfTest { passed: report.ok }
            }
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
