//! Device frames: bytes in, [`Sample`](crate::Sample)s out. Pure code, no I/O, no clock, no logging.
//!
//! Each serial protocol is a codec whose `decode` yields [`Record`](crate::Record)s, never consumes bytes it
//! has not decoded, caps the frame length, and resynchronises after garbage or a bad checksum by
//! skipping one byte and counting it ([`FrameCounts`]). Decoding problems are counted, never
//! returned as errors. CAN frames are decoded through a DBC ([`dbc`]); candump logs are read by
//! [`CaptureDecoder::candump`] and written line by line by [`format_candump_line`].
//!
//! | module | device | wire |
//! |---|---|---|
//! | [`kvh`] | KVH 1750 / 1775 (FOG) | RS-422 binary, Formats A/B/C and BIT messages |
//! | [`stim300`] | Sensonor STIM300 (MEMS) | RS-422 binary datagrams |
//! | [`text`] | anything that prints lines | ASCII `t gx gy gz ax ay az [*hh]` |
//! | [`dbc`] | a CAN IMU described by a DBC file | CAN / CAN FD frames |
//! | `candump` ([`CaptureDecoder`]) | can-utils logs | `(t) can0 123#DEADBEEF` lines |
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
pub(crate) mod candump;
pub mod dbc;
pub mod kvh;
pub mod stim300;
pub mod text;

mod bit;
mod capture;
mod health;

mod counter;
mod counts;
mod crc;
mod lines;
mod resync;
mod serial;
mod settings;
mod units;

#[cfg(test)]
mod tests;

pub use candump::format_candump_line;
pub use capture::{CaptureDecoder, Emit, write_candump};

pub use counts::FrameCounts;
#[cfg(test)]
use crc::crc32_mpeg2;
pub use health::{DeviceHealth, DeviceKind};
pub use serial::{SerialCodec, SerialProtocol};
#[cfg(fuzzing)]
pub(crate) use settings::MAX_TIME_S;
pub use settings::{MAX_RATE_HZ, SettingsError};
