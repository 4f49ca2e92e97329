//! KVH 1750 / 1775 fibre-optic IMU, RS-422 binary output (PROTOCOLS.md, "KVH 1750 / 1775").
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
//! which is what [`Sample::accel`](crate::Sample::accel) holds: no sign flip.
//!
//! Files: `wire.rs` the formats (`parse`, `KvhFrame`, headers and lengths), `settings.rs`
//! the device settings, `codec.rs` the decoder (`KvhCodec`), `encode.rs` the encoder.

mod codec;
mod encode;
mod settings;
mod wire;

#[cfg(test)]
mod tests;

// The device's settings and the encoder are the embedder's; the wire layout (headers,
// lengths, the parser) is the codec's own, reached through `SerialCodec`.
pub use crate::frame::bit::{BitMessage, BitReport};
pub(crate) use codec::KvhCodec;
pub use encode::{encode, encode_bit};
pub use settings::{KvhAcceleration, KvhRotation, KvhSettings};
pub use wire::KvhFormat;
