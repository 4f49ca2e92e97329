//! The KVH encoder: samples to the frames the device would send (the simulator's, and the
//! round-trip tests').

use super::settings::KvhSettings;
use super::wire::{KvhFormat, SEQUENCE_MODULUS};
use crate::frame::bit::{BIT_ALL_PASS, BitMessage};
use crate::frame::crc::CRC32_MPEG2;
use crate::sample::Sample;

/// Temperature written by [`encode`] (the `Sample` carries none), °C.
pub(super) const ENCODE_TEMPERATURE_C: i16 = 25;

/// Writes `sample` as one IMU frame of `format`, as the device would send it with `settings`:
/// the inverse of the decoder, with f32 quantisation. `sequence` is taken modulo 128. Format B's
/// timestamp is `time_s` in µs (modulo 2^32); Format C's aux field carries the temperature
/// (`ENCODE_TEMPERATURE_C`) when `sequence % 4 == 0`, else a zero magnetometer reading. The
/// status byte comes from the valid flags.
pub fn encode(
    sample: &Sample,
    settings: &KvhSettings,
    format: KvhFormat,
    sequence: u8,
    out: &mut Vec<u8>,
) {
    let start = out.len();
    let sequence = sequence % SEQUENCE_MODULUS as u8;
    let g = settings.gyro_scale();
    let a = settings.accel_scale();
    out.extend_from_slice(&format.header());
    for v in sample.gyro.iter() {
        out.extend_from_slice(&((v / g) as f32).to_be_bytes());
    }
    for v in sample.accel.iter() {
        out.extend_from_slice(&((v / a) as f32).to_be_bytes());
    }
    let st = &sample.status;
    let mut status = 0u8;
    for i in 0..3 {
        status |= u8::from(st.gyro_valid()[i]) << i;
        status |= u8::from(st.accel_valid()[i]) << (4 + i);
    }
    match format {
        KvhFormat::A => {
            out.extend_from_slice(&[status, sequence]);
            out.extend_from_slice(&ENCODE_TEMPERATURE_C.to_be_bytes());
        }
        KvhFormat::B => {
            let ts = (sample.time_s * 1e6).round() as u64 as u32;
            out.extend_from_slice(&ts.to_be_bytes());
            out.extend_from_slice(&[status, sequence]);
            out.extend_from_slice(&ENCODE_TEMPERATURE_C.to_be_bytes());
        }
        KvhFormat::C => {
            let aux = if sequence.is_multiple_of(4) {
                f32::from(ENCODE_TEMPERATURE_C)
            } else {
                0.0
            };
            out.extend_from_slice(&aux.to_be_bytes());
            out.extend_from_slice(&[status, sequence]);
        }
    }
    let crc = CRC32_MPEG2.checksum(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// Writes an extended BIT message with these result bytes (padded with `BIT_ALL_PASS` or cut
/// to the message's 6 or 8) and its checksum.
pub fn encode_bit(message: BitMessage, results: &[u8], out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(&message.header());
    let n = message.result_len();
    for i in 0..n {
        out.push(results.get(i).copied().unwrap_or(BIT_ALL_PASS));
    }
    let sum = out[start..].iter().fold(0u8, |s, &b| s.wrapping_add(b));
    out.push(sum);
}
