//! Any serial protocol's decoder: [`SerialProtocol`] says which, with its device settings, and
//! [`SerialCodec`] decodes its bytes.

use super::counts::FrameCounts;
use super::health::DeviceHealth;
use super::settings::SettingsError;
use super::{kvh, stim300, text};
use crate::sample::Record;
use bytes::{Buf, BytesMut};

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

impl SerialProtocol {
    /// Checks the settings serde cannot (a rate finite, positive and at most
    /// [`MAX_RATE_HZ`](super::MAX_RATE_HZ)); the error names the key in the protocol's table.
    pub fn validate(&self) -> Result<(), SettingsError> {
        match self {
            SerialProtocol::Kvh1750(k) => k.validate(),
            SerialProtocol::Stim300(s) => s.validate(),
            SerialProtocol::Text(_) => Ok(()),
        }
    }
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
    pub fn records<'a>(&'a mut self, buf: &'a mut BytesMut) -> impl Iterator<Item = Record> + 'a {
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
struct Records<'a> {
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
