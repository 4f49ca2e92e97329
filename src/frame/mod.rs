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

use crate::sample::Record;

pub mod can;
pub mod candump;
pub mod dbc;
pub mod kvh;
pub mod stim300;
pub mod text;

mod counter;
mod lines;

use bytes::BytesMut;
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

    /// The records of the whole frames in `buf`, each taken out of it as it is decoded: what is
    /// left is the start of a frame. Bad input is counted, never an error. The one way from
    /// serial bytes to records, for the serial and replay sources, `gyrolat replay`, the
    /// evaluation and the benchmarks.
    pub fn records<'a>(&'a mut self, buf: &'a mut BytesMut) -> impl Iterator<Item = Record> + 'a {
        std::iter::from_fn(move || self.decode(buf).ok().flatten())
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
