//! Device frames: bytes in, [`Sample`]s out. Pure code, no I/O, no clock, no logging.
//!
//! Each serial protocol is a [`tokio_util::codec::Decoder`] that yields [`Record`]s, never
//! consumes bytes it has not decoded, caps the frame length, and resynchronises after garbage or
//! a bad checksum by skipping one byte and counting it ([`FrameCounts`]). Decoding problems are
//! counted, never returned as errors: the codec's error type is `io::Error` only so that it fits
//! `Framed`. CAN frames are decoded through a DBC ([`dbc`]); candump logs are read by [`candump`].
//!
//! | module | device | wire |
//! |---|---|---|
//! | [`kvh`] | KVH 1750 / 1775 (FOG) | RS-422 binary, Formats A/B/C and BIT messages |
//! | [`stim300`] | Sensonor STIM300 (MEMS) | RS-422 binary datagrams |
//! | [`text`] | anything that prints lines | ASCII `t gx gy gz ax ay az [*hh]` |
//! | [`dbc`] | a CAN IMU described by a DBC file | CAN / CAN FD frames |
//! | [`candump`] | can-utils logs | `(t) can0 123#DEADBEEF` lines |
//! | [`can`] | (shared) | the pure [`can::CanFrame`] type both of the above use |
//!
//! Every decoder also has an encoder (the inverse, with the format's quantisation), used by the
//! simulator and by the round-trip tests.
//!
//! # How the counts are defined
//!
//! The same rules hold for every codec, so the numbers can be added and compared:
//!
//! - `good` counts records yielded (samples and BIT reports).
//! - A frame whose header or id matched and whose checksum failed counts **one** `crc`; the
//!   decoder then skips **one** byte and searches again, so a bad frame's bytes end up in
//!   `garbage_bytes`, not lost with it. A checksummed frame is thus never counted twice unless a
//!   second header happens to sit inside it.
//! - `garbage_bytes` counts every byte consumed that was not part of a yielded record, except
//!   benign separators (STIM300 CR LF, blank and `#` lines of the text protocol). So for any
//!   stream: bytes in = bytes of good records + `garbage_bytes` + separators.
//! - `length`: a frame cut short by the end of the stream, a text line over its cap, a CAN frame
//!   shorter than its DBC message.
//! - `parse`: a frame that passed its checksum but holds an impossible value (a non-finite
//!   float, a KVH sequence number over 127), or a text line that does not parse.
//! - `dropped`: samples the device sent that never arrived, from sequence and counter gaps (and
//!   CAN samples that lost their partner message). See each module for how a counter is read.

use crate::sample::Sample;

pub mod can;
pub mod candump;
pub mod dbc;
pub mod kvh;
pub mod stim300;
pub mod text;

mod counter;
mod lines;

use bytes::{Buf, BytesMut};
use tokio_util::codec::Decoder;

/// Standard gravity, m/s², the conversion factor from g (the one constant of
/// [`crate::physics::STANDARD_GRAVITY`]).
pub const STANDARD_GRAVITY_M_S2: f64 = crate::physics::STANDARD_GRAVITY;

/// Degrees to radians.
pub(crate) const DEG: f64 = std::f64::consts::PI / 180.0;

/// The CRC-32/MPEG-2 used by both KVH and STIM300 (protocols.md): poly `0x04C11DB7`, init
/// `0xFFFFFFFF`, no reflection, no xor-out. From the `crc` crate, with its 16-lane ("slice-by-16")
/// table: 16 KiB, computed at compile time, and several times faster than the one-lane table on
/// 32-byte frames. A `const`, not a `static`, on purpose: the crate reads the algorithm's
/// parameters at run time, and only a `const` lets the compiler fold them away in every crate
/// that inlines a decoder (measured: docs/BENCHMARKS.md).
pub const CRC32_MPEG2: crc::Crc<u32, crc::Table<16>> =
    crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_MPEG_2);

/// CRC-32/MPEG-2 of `bytes` (see [`CRC32_MPEG2`]).
#[inline]
pub fn crc32_mpeg2(bytes: &[u8]) -> u32 {
    CRC32_MPEG2.checksum(bytes)
}

/// Frame counts by kind, since the decoder was made. The daemon publishes them as `frames`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameCounts {
    /// Frames that decoded and passed their checks.
    pub good: u64,
    /// Frames whose CRC or checksum failed.
    pub crc: u64,
    /// Frames whose length was wrong (too long, truncated, over the cap).
    pub length: u64,
    /// Frames with an identifier the decoder does not know (CAN ids not in the DBC mapping,
    /// STIM300 datagram ids outside the table).
    pub unknown_id: u64,
    /// Frames or lines that did not parse (bad numbers, wrong field count, ...).
    pub parse: u64,
    /// Bytes skipped while resynchronising (not frames).
    pub garbage_bytes: u64,
    /// Samples the device sent that never arrived, from sequence or counter gaps, plus CAN
    /// samples that lost their partner message.
    pub dropped: u64,
    /// CAN error frames: the bus or controller reporting a frame it could not receive (CRC,
    /// stuffing, bus-off...). Each stands for a frame lost on the wire.
    pub bus_errors: u64,
}

impl FrameCounts {
    /// Frames that were seen but could not be used: CRC, length, unknown id and parse errors,
    /// and CAN error frames.
    pub fn bad(&self) -> u64 {
        self.crc + self.length + self.unknown_id + self.parse + self.bus_errors
    }

    /// Adds another decoder's counts to these (a daemon that reopens its port keeps one total).
    pub fn add(&mut self, other: &FrameCounts) {
        self.good += other.good;
        self.crc += other.crc;
        self.length += other.length;
        self.unknown_id += other.unknown_id;
        self.parse += other.parse;
        self.garbage_bytes += other.garbage_bytes;
        self.dropped += other.dropped;
        self.bus_errors += other.bus_errors;
    }
}

/// One decoded record from a serial stream. `Copy`: no allocation, no drop glue.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Record {
    /// An IMU sample, in SI units.
    Sample(Sample),
    /// A built-in-test report (KVH extended BIT messages).
    Bit(BitReport),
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
    pub message: kvh::BitMessage,
    /// The result bytes, zero-padded to 8.
    results: [u8; 8],
}

impl BitReport {
    /// A report from the test-result bytes (at most 8 are kept).
    pub fn new(message: kvh::BitMessage, results: &[u8]) -> BitReport {
        let mut r = [0u8; 8];
        let n = results.len().min(8).min(message.result_len());
        r[..n].copy_from_slice(&results[..n]);
        BitReport {
            ok: r[..message.result_len()]
                .iter()
                .all(|&b| b & kvh::BIT_ALL_PASS == kvh::BIT_ALL_PASS),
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

/// The serial protocols, with their device settings (config `[source] protocol` and the
/// matching `[source.<protocol>]` table).
#[derive(Clone, Debug, PartialEq)]
pub enum SerialProtocol {
    /// KVH 1750 / 1775.
    Kvh1750(kvh::KvhSettings),
    /// Sensonor STIM300.
    Stim300(stim300::Stim300Settings),
    /// The line-based text protocol.
    Text(text::TextSettings),
}

/// A decoder for any [`SerialProtocol`], for `Framed::new(port, codec)`.
#[derive(Clone, Debug)]
pub enum SerialCodec {
    /// KVH 1750 / 1775.
    Kvh1750(kvh::KvhCodec),
    /// Sensonor STIM300.
    Stim300(stim300::Stim300Codec),
    /// Text lines.
    Text(text::TextCodec),
}

impl SerialCodec {
    /// A fresh decoder for `protocol` (counts at zero, no sequence history).
    pub fn new(protocol: &SerialProtocol) -> SerialCodec {
        match protocol {
            SerialProtocol::Kvh1750(s) => SerialCodec::Kvh1750(kvh::KvhCodec::new(s)),
            SerialProtocol::Stim300(s) => SerialCodec::Stim300(stim300::Stim300Codec::new(s)),
            SerialProtocol::Text(s) => SerialCodec::Text(text::TextCodec::new(s)),
        }
    }

    /// The counts since this decoder was made.
    pub fn counts(&self) -> FrameCounts {
        match self {
            SerialCodec::Kvh1750(c) => c.counts(),
            SerialCodec::Stim300(c) => c.counts(),
            SerialCodec::Text(c) => c.counts(),
        }
    }

    /// Reads the device's steady state at the start of `buf`, up to `max` frames, with `read`:
    /// for a KVH, whole valid Format A frames with every channel valid and no sequence gap (what
    /// a healthy device sends all the time), as (time, rate, specific force) for
    /// [`crate::estimator::Estimator::extend_valid`], and the sample interval. Every frame of
    /// the run is then counted and taken out of `buf`: `read` is to take them all. `None` (and
    /// `read` not called) when the next bytes are anything else, or for a protocol with no such
    /// path: `decode` them.
    pub(crate) fn steady<R>(
        &mut self,
        buf: &mut BytesMut,
        max: usize,
        read: impl FnOnce(f64, SteadyRun<'_>) -> R,
    ) -> Option<R> {
        let SerialCodec::Kvh1750(codec) = self else {
            return None;
        };
        let len = codec.steady_len(buf, max);
        if len == 0 {
            return None;
        }
        let (frames, _) = buf[..len * kvh::LEN_FORMAT_A].as_chunks::<{ kvh::LEN_FORMAT_A }>();
        let last = frames[len - 1][kvh::SEQUENCE_AT_A];
        let (units, ticks) = codec.steady_start();
        let result = read(
            units.period_s,
            SteadyRun {
                units,
                ticks,
                frames: frames.iter(),
            },
        );
        codec.end_steady(len, last);
        buf.advance(len * kvh::LEN_FORMAT_A);
        Some(result)
    }

    /// Whether the bytes at the start of `bytes` are the steady state [`SerialCodec::steady`]
    /// reads.
    pub(crate) fn is_steady(&self, bytes: &[u8]) -> bool {
        matches!(self, SerialCodec::Kvh1750(codec) if codec.steady_len(bytes, 1) > 0)
    }
}

/// The frames of a steady run, as [`SerialCodec::steady`] hands them to its reader. Plain
/// values, so that the loop reading it keeps them in registers.
pub(crate) struct SteadyRun<'a> {
    units: kvh::Units,
    /// The sequence count of the frame before the next.
    ticks: u64,
    frames: std::slice::Iter<'a, [u8; kvh::LEN_FORMAT_A]>,
}

impl Iterator for SteadyRun<'_> {
    type Item = (f64, nalgebra::Vector3<f64>, nalgebra::Vector3<f64>);

    #[inline(always)]
    fn next(&mut self) -> Option<Self::Item> {
        let frame = self.frames.next()?;
        // The sequence advances by one a frame.
        self.ticks = self.ticks.saturating_add(1);
        Some(self.units.steady_sample(frame, self.ticks))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        self.frames.size_hint()
    }
}

impl Decoder for SerialCodec {
    type Item = Record;
    type Error = std::io::Error;

    #[inline]
    fn decode(&mut self, buf: &mut BytesMut) -> Result<Option<Record>, std::io::Error> {
        match self {
            SerialCodec::Kvh1750(c) => c.decode(buf),
            SerialCodec::Stim300(c) => c.decode(buf),
            SerialCodec::Text(c) => c.decode(buf),
        }
    }

    fn decode_eof(&mut self, buf: &mut BytesMut) -> Result<Option<Record>, std::io::Error> {
        match self {
            SerialCodec::Kvh1750(c) => c.decode_eof(buf),
            SerialCodec::Stim300(c) => c.decode_eof(buf),
            SerialCodec::Text(c) => c.decode_eof(buf),
        }
    }
}

/// An error in a device-settings value, naming the config key (relative to its
/// `[source.<protocol>]` table).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct SettingsError {
    /// The key, e.g. `rate_hz`.
    pub key: &'static str,
    /// What is wrong with it.
    pub message: String,
}

/// Checks a sample rate setting: finite and positive.
pub(crate) fn check_rate(key: &'static str, rate_hz: f64) -> Result<(), SettingsError> {
    if rate_hz.is_finite() && rate_hz > 0.0 {
        Ok(())
    } else {
        Err(SettingsError {
            key,
            message: format!("must be a positive number of samples per second, not {rate_hz}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The check value of CRC-32/MPEG-2 (protocols.md, and the CRC catalogue): if the crate's
    /// parameters or our table choice were wrong, every device frame would fail.
    #[test]
    fn crc32_mpeg2_check_value() {
        assert_eq!(crc32_mpeg2(b"123456789"), 0x0376_E6E7);
        // The one-lane table of the same algorithm agrees (the 16-lane table is only faster).
        let one_lane = crc::Crc::<u32>::new(&crc::CRC_32_MPEG_2);
        let data: Vec<u8> = (0..=255u8).cycle().take(1000).collect();
        for len in 0..data.len() {
            assert_eq!(crc32_mpeg2(&data[..len]), one_lane.checksum(&data[..len]));
        }
    }

    #[test]
    fn bit_report_lists_failed_tests() {
        let report = BitReport::new(kvh::BitMessage::Bit, &[0x77, 0x7F, 0x7B, 0x7F, 0x7F, 0x7F]);
        assert!(!report.ok);
        assert_eq!(report.failed_tests().collect::<Vec<_>>(), vec![3, 18]);
        assert!(BitReport::new(kvh::BitMessage::Bit2, &[0x7F; 8]).ok);
        // A short report is padded with zeros: failed, not passed.
        assert!(!BitReport::new(kvh::BitMessage::Bit2, &[0x7F; 6]).ok);
    }

    #[test]
    fn counts_add_and_bad() {
        let mut a = FrameCounts {
            good: 1,
            crc: 2,
            length: 3,
            unknown_id: 4,
            parse: 5,
            garbage_bytes: 6,
            dropped: 7,
            bus_errors: 8,
        };
        assert_eq!(a.bad(), 22);
        let b = a;
        a.add(&b);
        assert_eq!(a.good, 2);
        assert_eq!(a.dropped, 14);
        assert_eq!(a.bus_errors, 16);
    }

    /// One KVH stream piece for the steady-run tests.
    #[derive(Clone, Debug)]
    enum Piece {
        Frame(kvh::KvhFormat, u8),
        Bit,
        Garbage(Vec<u8>),
        /// A Format A frame with one bit flipped, and its sequence number.
        Corrupt(usize, u8),
        /// A Format A frame with this status byte (any bits), and its sequence number.
        Status(u8, u8),
    }

    fn kvh_stream(pieces: &[Piece]) -> Vec<u8> {
        let settings = kvh::KvhSettings::default();
        let mut out = Vec::new();
        for (i, p) in pieces.iter().enumerate() {
            let s = Sample::new(
                i as f64 * 1e-3,
                1e-3,
                nalgebra::Vector3::new(7e-5, -1e-6 * i as f64, 3e-5),
                nalgebra::Vector3::new(0.01, -0.02, 9.81),
            );
            match p {
                Piece::Frame(format, seq) => kvh::encode(&s, &settings, *format, *seq, &mut out),
                Piece::Bit => kvh::encode_bit(kvh::BitMessage::Bit, &[], &mut out),
                Piece::Garbage(g) => out.extend_from_slice(g),
                Piece::Status(status, seq) => {
                    let start = out.len();
                    kvh::encode(&s, &settings, kvh::KvhFormat::A, *seq, &mut out);
                    let frame = &mut out[start..];
                    frame[28] = *status;
                    let crc = crc32_mpeg2(&frame[..32]);
                    frame[32..].copy_from_slice(&crc.to_be_bytes());
                }
                Piece::Corrupt(bit, seq) => {
                    let start = out.len();
                    kvh::encode(&s, &settings, kvh::KvhFormat::A, *seq, &mut out);
                    out[start + bit / 8 % kvh::LEN_FORMAT_A] ^= 1 << (bit % 8);
                }
            }
        }
        out
    }

    /// What a stream decodes to, compared bit for bit: a sample's time, rate, specific force
    /// and whether every channel is valid, or a BIT report's verdict.
    #[derive(Debug, PartialEq)]
    enum Out {
        Sample(f64, nalgebra::Vector3<f64>, nalgebra::Vector3<f64>, bool),
        Bit(bool),
    }

    fn out(r: Record) -> Out {
        match r {
            Record::Sample(s) => Out::Sample(s.time_s, s.gyro, s.accel, s.status.all_valid()),
            Record::Bit(b) => Out::Bit(b.ok),
        }
    }

    /// `chunks` fed in turn, decoded by `decode` alone, or by steady runs (each of at most
    /// `take` frames, the rest left for the next) and `decode` for everything else, as
    /// `Pipeline::feed_serial` does.
    fn decode_chunks(chunks: &[&[u8]], steady: Option<usize>) -> (Vec<Out>, FrameCounts, BytesMut) {
        let protocol = SerialProtocol::Kvh1750(kvh::KvhSettings::default());
        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::new();
        let mut outs = Vec::new();
        for chunk in chunks {
            buf.extend_from_slice(chunk);
            loop {
                if let Some(take) = steady {
                    let read = codec.steady(&mut buf, take, |dt, run| {
                        assert_eq!(dt, 1e-3);
                        outs.extend(run.map(|(t, g, a)| Out::Sample(t, g, a, true)));
                    });
                    if read.is_some() {
                        continue;
                    }
                }
                match codec.decode(&mut buf).unwrap() {
                    Some(r) => outs.push(out(r)),
                    None => break,
                }
            }
        }
        (outs, codec.counts(), buf)
    }

    fn piece() -> impl Strategy<Value = Piece> {
        use kvh::KvhFormat::{A, B, C};
        prop_oneof![
            8 => (0u8..128).prop_map(|q| Piece::Frame(A, q)),
            1 => (prop_oneof![Just(B), Just(C)], 0u8..128).prop_map(|(f, q)| Piece::Frame(f, q)),
            1 => Just(Piece::Bit),
            1 => proptest::collection::vec(any::<u8>(), 1..40).prop_map(Piece::Garbage),
            1 => (0usize..288).prop_map(|b| Piece::Corrupt(b, 0)),
            1 => any::<u8>().prop_map(|status| Piece::Status(status, 0)),
        ]
    }

    /// Pieces mostly in sequence, as a device sends them, with the odd gap, repeat or step back.
    fn pieces() -> impl Strategy<Value = Vec<Piece>> {
        proptest::collection::vec((piece(), 0u8..20), 0..200).prop_map(|v| {
            let mut seq = 0u8;
            v.into_iter()
                .map(|(p, jump)| {
                    let mut next = || {
                        seq = match jump {
                            0 => seq.wrapping_add(5),
                            1 => seq,
                            2 => seq.wrapping_sub(1),
                            _ => seq.wrapping_add(1),
                        } % 128;
                        seq
                    };
                    match p {
                        Piece::Frame(format, _) => Piece::Frame(format, next()),
                        Piece::Corrupt(bit, _) => Piece::Corrupt(bit, next()),
                        Piece::Status(status, _) => Piece::Status(status, next()),
                        other => other,
                    }
                })
                .collect()
        })
    }

    use proptest::prelude::*;

    proptest! {
        /// The steady runs are the decoder's fast path, not a second decoder: the same samples
        /// bit for bit, the same counts and the same bytes left, however the stream is cut into
        /// reads and however long the runs may be.
        #[test]
        fn steady_runs_decode_what_decode_decodes(
            pieces in pieces(),
            cuts in proptest::collection::vec(any::<prop::sample::Index>(), 0..4),
            take in prop_oneof![Just(usize::MAX), 1usize..70],
        ) {
            let stream = kvh_stream(&pieces);
            let mut at: Vec<usize> = cuts.iter().map(|c| c.index(stream.len() + 1)).collect();
            at.sort();
            let mut chunks = Vec::new();
            let mut from = 0;
            for to in at.into_iter().chain([stream.len()]) {
                chunks.push(&stream[from..to]);
                from = to;
            }
            let by_decode = decode_chunks(&chunks, None);
            prop_assert_eq!(&decode_chunks(&chunks, Some(take)), &by_decode);
            prop_assert_eq!(decode_chunks(&[&stream[..]], Some(take)), by_decode);
        }
    }

    #[test]
    fn steady_runs_are_most_of_a_clean_stream() {
        let pieces: Vec<Piece> = (0..1000)
            .map(|i| Piece::Frame(kvh::KvhFormat::A, (i % 128) as u8))
            .collect();
        let stream = kvh_stream(&pieces);
        let protocol = SerialProtocol::Kvh1750(kvh::KvhSettings::default());
        let mut codec = SerialCodec::new(&protocol);
        let mut buf = BytesMut::from(&stream[..]);
        // The first frame starts the sequence; every other one is in a run.
        assert!(!codec.is_steady(&buf));
        assert!(codec.steady(&mut buf, 64, |_, _| ()).is_none());
        codec.decode(&mut buf).unwrap().unwrap();
        let mut in_runs = 0;
        while let Some(n) = codec.steady(&mut buf, 64, |_, run| run.count()) {
            assert!((1..=64).contains(&n));
            in_runs += n;
        }
        assert_eq!(in_runs, 999);
        assert!(buf.is_empty());
        assert_eq!(codec.counts().good, 1000);
        // Nor for settings whose scale could overflow a field: only the records path's finite
        // test keeps such samples out of the sums.
        let huge = kvh::KvhSettings {
            rate_hz: 1e300,
            ..kvh::KvhSettings::default()
        };
        let mut codec = SerialCodec::new(&SerialProtocol::Kvh1750(huge));
        let mut buf = BytesMut::from(&stream[..]);
        codec.decode(&mut buf).unwrap().unwrap();
        assert!(!codec.is_steady(&buf));
        // No steady path for the other protocols.
        let mut text = SerialCodec::new(&SerialProtocol::Text(text::TextSettings::default()));
        let mut line = BytesMut::from(&b"1.0 0 0 0 0 0 9.8\n"[..]);
        assert!(!text.is_steady(&line));
        assert!(text.steady(&mut line, 64, |_, _| ()).is_none());
        assert_eq!(line.len(), 18);
    }

    #[test]
    fn serial_codec_dispatches() {
        use std::io::Write;
        let settings = text::TextSettings::default();
        let mut codec = SerialCodec::new(&SerialProtocol::Text(settings));
        let mut buf = BytesMut::new();
        let mut line = Vec::new();
        writeln!(line, "1.0 0 0 0 0 0 9.8").unwrap();
        buf.extend_from_slice(&line);
        let rec = codec.decode(&mut buf).unwrap();
        assert!(matches!(rec, Some(Record::Sample(_))));
        assert_eq!(codec.counts().good, 1);
    }
}
