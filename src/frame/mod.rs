//! Device frames: bytes in, [`Sample`](crate::sample::Sample)s out. Pure code, no I/O, no clock, no logging.
//!
//! Each serial protocol is a [`tokio_util::codec::Decoder`] that yields [`Record`]s, never
//! consumes bytes it has not decoded, caps the frame length, and resynchronises after garbage or
//! a bad checksum by skipping one byte and counting it ([`FrameCounts`]). Decoding problems are
//! counted, never returned as errors: the codec's error type is `io::Error` only so that it fits
//! `Framed`. CAN frames are decoded through a DBC ([`dbc`]); candump logs are read by [`candump`].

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
}

impl FrameCounts {
    /// Frames that were seen but could not be used: CRC, length, unknown id and parse errors.
    pub fn bad(&self) -> u64 {
        self.crc + self.length + self.unknown_id + self.parse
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
    }
}
