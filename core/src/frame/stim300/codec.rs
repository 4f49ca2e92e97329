//! The STIM300 decoder: bytes to [`Record::Sample`]s, by the shared resynchronising rule
//! ([`crate::frame::resync`]).

use bytes::BytesMut;
use nalgebra::Vector3;

use super::settings::Stim300Settings;
use super::wire::{SAMPLE_CLOCK_HZ, STATUS_TRIAD_BITS, Stim300Error, Stim300Frame, parse};
use crate::frame::counter::Counter;
use crate::frame::counts::FrameCounts;
use crate::frame::health::{DeviceHealth, DeviceKind};
use crate::frame::resync::{self, FrameCodec, Start};
use crate::sample::{DeviceStatus, Record, Sample};

/// °C per LSB of a temperature (PROTOCOLS.md, "Scales").
const TEMPERATURE_SCALE_C: f32 = 1.0 / 256.0;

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
pub(crate) struct Stim300Codec {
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
    health: DeviceHealth,
}

impl Stim300Codec {
    /// A decoder for a device with these settings.
    pub(crate) fn new(settings: &Stim300Settings) -> Stim300Codec {
        Stim300Codec {
            gyro_scale: settings.gyro_scale(),
            accel_scale: settings.accel_scale(),
            period_s: 1.0 / settings.rate_hz,
            counter: Counter::learned(8),
            in_step: false,
            crlf_may_follow: false,
            counts: FrameCounts::default(),
            health: DeviceHealth::new(DeviceKind::Stim300),
        }
    }

    /// The counts since this decoder was made.
    pub(crate) fn counts(&self) -> FrameCounts {
        self.counts
    }

    /// What the device has said of itself: status bytes, temperatures.
    pub(crate) fn health(&self) -> DeviceHealth {
        self.health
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
        let time_s = self.counter.ticks() as f64 / SAMPLE_CLOCK_HZ;
        let status = DeviceStatus::new(valid(f.gyro.status), accel_valid, raw);
        self.health.observe(&status, time_s);
        self.health.status = Some(raw);
        if let Some(groups) = f.temperatures {
            let present = [true, f.accel.is_some(), f.incl.is_some()];
            for (g, ((t, _), here)) in groups.iter().zip(present).enumerate() {
                for (axis, &lsb) in t.iter().enumerate() {
                    self.health.temperatures_c[3 * g + axis] = if here {
                        f32::from(lsb) * TEMPERATURE_SCALE_C
                    } else {
                        f32::NAN
                    };
                }
            }
        }
        Sample {
            time_s,
            dt_s: self.period_s,
            gyro,
            accel,
            status,
        }
    }
}

impl Stim300Codec {
    /// The next record from the bytes at the start of `bytes`, and how many bytes it took: see
    /// [`resync::decode_slice`].
    #[inline]
    pub(crate) fn decode_slice(&mut self, bytes: &[u8]) -> (Option<Record>, usize) {
        resync::decode_slice(self, bytes)
    }
}

/// Decoding, one item at a time; bad input is counted ([`FrameCounts`]), never an error.
impl Stim300Codec {
    /// The next item from the start of `buf`, which loses the bytes it took; `None` when
    /// `buf` holds no whole frame (what is left is the start of one).
    #[cfg(test)]
    pub(crate) fn decode(&mut self, buf: &mut BytesMut) -> Option<Record> {
        resync::decode(self, buf)
    }

    /// The next item of `buf` at the end of the stream: a frame cut short is counted
    /// (`length`) and dropped, so that `buf` ends empty.
    pub(crate) fn decode_eof(&mut self, buf: &mut BytesMut) -> Option<Record> {
        resync::decode_eof(self, buf)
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
