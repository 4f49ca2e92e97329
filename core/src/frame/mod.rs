//! Device frames: bytes in, [`Sample`](crate::sample::Sample)s out. Pure code, no I/O, no clock, no logging.
//!
//! Each serial protocol is a codec whose `decode` yields [`Record`]s, never consumes bytes it
//! has not decoded, caps the frame length, and resynchronises after garbage or a bad checksum by
//! skipping one byte and counting it ([`FrameCounts`]). Decoding problems are counted, never
//! returned as errors. CAN frames are decoded through a DBC ([`dbc`]); candump logs are read by
//! [`candump`].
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
//! What the codecs share sits in rooms of its own: `resync.rs` the resynchronising rule of the
//! binary codecs (written once, each codec says only what its bytes are), `lines.rs` the capped
//! lines of the text ones, `counts.rs` the [`FrameCounts`], `counter.rs` the reading of a
//! wrapping counter, `crc.rs` the CRC-32/MPEG-2, `settings.rs` the [`SettingsError`] of every
//! settings table, `units.rs` the unit factors. This file is only the list and the dispatch
//! ([`SerialProtocol`], [`SerialCodec`]).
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

pub mod can;
pub mod candump;
pub mod dbc;
pub mod kvh;
pub mod stim300;
pub mod text;

mod capture;
mod health;

mod counter;
mod counts;
mod crc;
mod lines;
mod resync;
mod settings;
mod units;

#[cfg(test)]
mod tests;

pub use capture::{CaptureDecoder, Emit, write_candump};

/// The latest time a capture's timestamp may say, seconds: Unix time in the year 2286. Past it
/// (or before 0) a timestamp is no clock's, and its line or frame is counted bad: pacing a
/// replay by it would wait for ever.
pub(crate) const MAX_TIME_S: f64 = 1e10;
pub use counts::FrameCounts;
#[cfg(test)]
use crc::crc32_mpeg2;
pub use health::{DeviceHealth, DeviceKind};
pub use settings::{MAX_RATE_HZ, SettingsError};

use bytes::{Buf, BytesMut};

use crate::sample::Record;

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

/// A decoder for any [`SerialProtocol`].
#[derive(Clone, Debug)]
pub struct SerialCodec(Codec);

/// The device's own codec, behind [`SerialCodec`]: its wire layout is not the embedder's.
#[derive(Clone, Debug)]
enum Codec {
    Kvh1750(kvh::KvhCodec),
    Stim300(stim300::Stim300Codec),
    Text(text::TextCodec),
}

impl SerialCodec {
    /// A fresh decoder for `protocol` (counts at zero, no sequence history).
    pub fn new(protocol: &SerialProtocol) -> SerialCodec {
        match protocol {
            SerialProtocol::Kvh1750(s) => SerialCodec(Codec::Kvh1750(kvh::KvhCodec::new(s))),
            SerialProtocol::Stim300(s) => {
                SerialCodec(Codec::Stim300(stim300::Stim300Codec::new(s)))
            }
            SerialProtocol::Text(s) => SerialCodec(Codec::Text(text::TextCodec::new(s))),
        }
    }

    /// The counts since this decoder was made.
    pub fn counts(&self) -> FrameCounts {
        match &self.0 {
            Codec::Kvh1750(c) => c.counts(),
            Codec::Stim300(c) => c.counts(),
            Codec::Text(c) => c.counts(),
        }
    }

    /// What the device has said of itself ([`DeviceHealth`]).
    pub fn health(&self) -> DeviceHealth {
        match &self.0 {
            Codec::Kvh1750(c) => c.health(),
            Codec::Stim300(c) => c.health(),
            Codec::Text(c) => c.health(),
        }
    }

    /// The records of the whole frames in `buf`, which are taken out of it once the iterator
    /// is dropped: what is left then is the start of a frame. Bad input is counted, never an
    /// error. The one way from serial bytes to records, for the serial and replay sources,
    /// `gyrolat replay`, the evaluation and the benchmarks.
    pub fn records<'a>(&'a mut self, buf: &'a mut BytesMut) -> Records<'a> {
        Records {
            codec: self,
            buf,
            used: 0,
        }
    }

    /// The next record from the bytes at the start of `bytes`, and how many it took.
    #[inline(always)]
    fn decode_slice(&mut self, bytes: &[u8]) -> (Option<Record>, usize) {
        match &mut self.0 {
            Codec::Kvh1750(c) => c.decode_slice(bytes),
            Codec::Stim300(c) => c.decode_slice(bytes),
            Codec::Text(c) => c.decode_slice(bytes),
        }
    }
}

/// The records of a buffer's whole frames: [`SerialCodec::records`]. The bytes they came from
/// are taken out of the buffer in one step, when this is dropped.
pub struct Records<'a> {
    codec: &'a mut SerialCodec,
    buf: &'a mut BytesMut,
    /// Bytes of `buf` decoded so far.
    used: usize,
}

impl Iterator for Records<'_> {
    type Item = Record;

    #[inline(always)]
    fn next(&mut self) -> Option<Record> {
        let (record, used) = self.codec.decode_slice(&self.buf[self.used..]);
        self.used += used;
        record
    }
}

impl Drop for Records<'_> {
    fn drop(&mut self) {
        self.buf.advance(self.used);
    }
}

/// Decoding, one item at a time; bad input is counted ([`FrameCounts`]), never an error.
impl SerialCodec {
    /// The next item from the start of `buf`, which loses the bytes it took; `None` when
    /// `buf` holds no whole frame (what is left is the start of one).
    #[inline]
    #[cfg(test)]
    pub(crate) fn decode(&mut self, buf: &mut BytesMut) -> Option<Record> {
        match &mut self.0 {
            Codec::Kvh1750(c) => c.decode(buf),
            Codec::Stim300(c) => c.decode(buf),
            Codec::Text(c) => c.decode(buf),
        }
    }

    /// The next record from the start of `buf`, at the end of the stream (where
    /// [`Self::records`] stops at a frame cut short): a frame cut short is counted
    /// (`length`) and dropped, so that `buf` ends empty.
    pub fn decode_eof(&mut self, buf: &mut BytesMut) -> Option<Record> {
        match &mut self.0 {
            Codec::Kvh1750(c) => c.decode_eof(buf),
            Codec::Stim300(c) => c.decode_eof(buf),
            Codec::Text(c) => c.decode_eof(buf),
        }
    }
}
