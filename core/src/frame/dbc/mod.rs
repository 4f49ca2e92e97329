//! CAN IMUs described by a DBC file: signals mapped by config `[source.can_signals]`.
//!
//! `can-dbc` parses the file; the bit extraction is ours (PROTOCOLS.md, "CAN and DBC"). A signal is
//! `SG_ NAME : start|size@order sign (factor,offset) [min|max] "unit"`:
//!
//! - Intel (`@1`, little-endian): `start` is the LSB; bit `i` of the frame is bit `i % 8` of byte
//!   `i / 8`, and the signal takes bits `start … start + size − 1` of the little-endian number
//!   the bytes make.
//! - Motorola (`@0`, big-endian): `start` is the MSB, in the same numbering; the signal runs from
//!   there down through the byte's lower bits and on into the next byte's bit 7 ("sawtooth").
//!
//! ```text
//! byte:      0                1                2
//! bit:   7 6 5 4 3 2 1 0  15 14 ... 8  23 ... 16
//! Motorola 11|12@0+ : MSB at bit 11 ─┐
//!                          byte 1 bits 3..0, then byte 2 bits 7..0  → 12 bits, MSB first
//! ```
//!
//! `+` unsigned, `-` signed (two's complement); `SIG_VALTYPE_ … : 1;` makes a 32-bit IEEE float,
//! `: 2;` a 64-bit one. Physical value = raw × factor + offset, in the signal's unit, which must
//! be one of `GYRO_UNITS` or `ACCEL_UNITS`; angle and velocity units (`rad`, `deg`, `m/s`)
//! are increments per sample and are divided by the sample period.
//!
//! The gyro signals must sit in one message and the accelerometer signals in one message (the
//! same one, or another). A sample is assembled from the two: by the counter signal when one is
//! mapped (it must then be in both messages, under the same signal name), else by arrival: the
//! two halves pair when their frame times are within `PAIR_WINDOW_PERIODS` of a period. That
//! is half a period, not a whole one: after one lost message, a whole-period window would pair
//! one sample's accelerometer with the next sample's gyro, and keep doing so. A half that loses
//! its partner counts one `dropped`; with a counter, samples whose messages were both lost count
//! too. The sample period comes from the DBC's `BA_ "GenMsgCycleTime"` (ms) on the gyro message
//! (or its `BA_DEF_DEF_` default, if positive), else from the `rate_hz` given to
//! [`DbcMapping::new`].
//!
//! Time: with a counter, the sample index × period, counted from the first counter value seen
//! with gaps added (so a gap advances time, and a step learned smaller never steps back);
//! without, the receive time of the frame that completed the sample. `dt_s` is the period.
//! Frames with ids not in the mapping count as `unknown_id`; error frames count as `bus_errors`;
//! remote frames are ignored.
//!
//! Files: `signal.rs` the bit extraction (Intel and Motorola order, signed, float,
//! factor/offset), `mapping.rs` the DBC and the `[source.can_signals]` mapping resolved into
//! signals ([`DbcMapping`], [`CanSignals`], [`DbcError`]), `decoder.rs` the pairing of messages
//! into samples ([`DbcDecoder`]), `encode.rs` the encoder ([`DbcMapping::encode`]).

mod decoder;
mod encode;
mod mapping;
mod signal;

#[cfg(test)]
mod tests;

pub use decoder::DbcDecoder;
pub use mapping::{CanSignals, DbcError, DbcMapping};
