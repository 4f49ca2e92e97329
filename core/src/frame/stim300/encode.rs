//! The STIM300 encoder: samples to the datagrams the device would send (the simulator's, and the
//! round-trip tests').

use super::settings::Stim300Settings;
use super::wire::{
    INCL_G_PER_LSB, Layout, SAMPLE_CLOCK_HZ, Stim300Error, TEMPERATURE_C_PER_LSB, datagram_crc,
};
use crate::frame::units::STANDARD_GRAVITY_M_S2;
use crate::sample::Sample;

/// Temperature written by [`encode`] (a `Sample` carries none), °C.
pub(super) const ENCODE_TEMPERATURE_C: f64 = 25.0;
/// Latency written by [`encode`], µs.
pub(super) const ENCODE_LATENCY_US: u16 = 0;

fn quantise(x: f64, scale: f64) -> i32 {
    const MAX: f64 = 8_388_607.0; // 2^23 − 1
    (x / scale).round().clamp(-MAX - 1.0, MAX) as i32
}

fn put_i24(out: &mut Vec<u8>, v: i32) {
    out.extend_from_slice(&v.to_be_bytes()[1..]);
}

fn status_byte(valid: [bool; 3]) -> u8 {
    (0..3).fold(0, |s, i| s | (u8::from(!valid[i]) << i))
}

/// The counter's step per datagram at `rate_hz`: it counts the unit's internal
/// [`SAMPLE_CLOCK_HZ`] samples per second (module doc), at least 1, at most 255.
pub(crate) fn counter_step(rate_hz: f64) -> u8 {
    (SAMPLE_CLOCK_HZ / rate_hz).round().clamp(1.0, 255.0) as u8
}

/// What follows a written datagram: nothing, or the CR LF of a unit configured to send it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LineEnd {
    /// The datagram alone.
    #[default]
    Bare,
    /// The datagram and CR LF.
    CrLf,
}

/// Writes `sample` as datagram `id`, as the device would with `settings`: the inverse of the
/// decoder, quantised to the datasheet's LSBs (and saturated at ±2^23). The inclinometer group,
/// where the ID has one, carries the accelerometer's reading (both measure specific force);
/// temperatures are `ENCODE_TEMPERATURE_C`, the PPS/AUX value 0. Status bytes flag the invalid
/// channels. Returns `UnknownId` for an ID outside the table.
pub fn encode(
    sample: &Sample,
    settings: &Stim300Settings,
    id: u8,
    counter: u8,
    line_end: LineEnd,
    out: &mut Vec<u8>,
) -> Result<(), Stim300Error> {
    let layout = Layout::of(id).ok_or(Stim300Error::UnknownId(id))?;
    let start = out.len();
    out.push(id);
    let g = settings.gyro_scale();
    for v in sample.gyro.iter() {
        put_i24(out, quantise(*v, g));
    }
    out.push(status_byte(sample.status.gyro_valid()));
    if layout.accel {
        let a = settings.accel_scale();
        for v in sample.accel.iter() {
            put_i24(out, quantise(*v, a));
        }
        out.push(status_byte(sample.status.accel_valid()));
    }
    if layout.incl {
        for v in sample.accel.iter() {
            put_i24(out, quantise(*v, INCL_G_PER_LSB * STANDARD_GRAVITY_M_S2));
        }
        out.push(0);
    }
    if layout.temperature {
        let t = (ENCODE_TEMPERATURE_C / TEMPERATURE_C_PER_LSB) as i16;
        for _ in 0..layout.groups() {
            for _ in 0..3 {
                out.extend_from_slice(&t.to_be_bytes());
            }
            out.push(0);
        }
    }
    if layout.aux {
        put_i24(out, 0);
        out.push(0);
    }
    out.push(counter);
    out.extend_from_slice(&ENCODE_LATENCY_US.to_be_bytes());
    let crc = datagram_crc(&out[start..], layout.dummy_bytes);
    out.extend_from_slice(&crc.to_be_bytes());
    if line_end == LineEnd::CrLf {
        out.extend_from_slice(b"\r\n");
    }
    Ok(())
}
