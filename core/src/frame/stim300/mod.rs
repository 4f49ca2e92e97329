//! Sensonor STIM300 MEMS IMU, RS-422 datagrams (PROTOCOLS.md, "Sensonor STIM300"; datasheet TS1524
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
//!
//! Files: `wire.rs` the datagrams (`parse`, [`Layout`], the datasheet's scales), `settings.rs`
//! the device settings, `codec.rs` the decoder (`Stim300Codec`), `encode.rs` the encoder.

mod codec;
mod encode;
mod settings;
mod wire;

#[cfg(test)]
mod tests;

// The device's settings and the encoder are the embedder's; the wire layout (scales, the
// datagram IDs, the parser) is the codec's own, reached through `SerialCodec`.
pub(crate) use codec::Stim300Codec;
pub(crate) use encode::counter_step;
pub use encode::{LineEnd, encode};
pub use settings::{AccelOutput, AccelRange, GyroOutput, Stim300Settings};
pub use wire::{Layout, Stim300Error};
