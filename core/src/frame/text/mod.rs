//! The text protocol: one sample a line (INTERFACE.md §2).
//!
//! ```text
//! t  gx  gy  gz  ax  ay  az  [*hh]
//! 12.001 0.1 -3.2 15.0, 0.01 -0.02 9.81*37
//! ```
//!
//! `t` in seconds (any origin, increasing), the gyro in [`TextSettings::gyro_unit`], the
//! accelerometer in [`TextSettings::accel_unit`]. Fields are separated by commas and/or spaces
//! (tabs too). Blank lines and lines starting with `#` are skipped. A line may end in `*hh`, the
//! NMEA-style XOR of every byte before the `*`, two hex digits; when present it is verified and a
//! mismatch counts as `crc`. A CR before the LF is ignored.
//!
//! Lines are capped at `MAX_LINE_LEN` bytes: a longer one counts one `length` and the decoder
//! resynchronises on the next newline without buffering the rest.
//!
//! # Time and dt
//!
//! A line carries a time but no interval, so the decoder derives `dt_s` from the times:
//!
//! - The first line gets `dt_s = 0`: "no weight" (the estimator ignores it), since nothing says
//!   what interval it covers.
//! - A `t` not greater than the previous good line's is a `parse` error; the line is dropped and
//!   the previous time kept.
//! - The typical period is learned from the steps between lines (the first step, then a slow
//!   running mean of normal steps). A step over `GAP_FACTOR` periods is a gap: the
//!   `round(step / period) − 1` missing lines count as `dropped`, and the line after the gap gets
//!   one period as `dt_s` (its values are one sample's, not the gap's). A step under
//!   1 / `GAP_FACTOR` periods means the learned period was itself a gap: it is learned anew.
//! - Otherwise `dt_s` is the step itself, so jittery or coarsely printed times still add up to
//!   the true span.

use bytes::BytesMut;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::frame::counts::FrameCounts;
use crate::frame::health::{DeviceHealth, DeviceKind};
use crate::frame::lines::{self, LineCodec};
use crate::frame::units::{DEG, STANDARD_GRAVITY_M_S2};
use crate::sample::{Record, Sample};

/// The longest line accepted, bytes, without its newline. A full-precision line is under 200.
pub(crate) const MAX_LINE_LEN: usize = 512;
/// A step between lines over this many periods is a gap (and under its inverse, a new period).
pub(crate) const GAP_FACTOR: f64 = 1.5;
/// Weight of a new step in the running mean of the period.
const PERIOD_SMOOTHING: f64 = 1.0 / 8.0;
/// Default `gyro_unit`: °/h, the natural unit of Earth rate.
pub(crate) const DEFAULT_GYRO_UNIT: GyroUnit = GyroUnit::DegH;
/// Default `accel_unit`: m/s².
pub(crate) const DEFAULT_ACCEL_UNIT: AccelUnit = AccelUnit::MS2;

/// Unit of the gyro fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
pub enum GyroUnit {
    /// rad/s.
    #[serde(rename = "rad/s")]
    RadS,
    /// °/s.
    #[serde(rename = "deg/s")]
    DegS,
    /// °/h.
    #[serde(rename = "deg/h")]
    DegH,
}

impl GyroUnit {
    /// Factor to rad/s.
    pub fn to_rad_s(self) -> f64 {
        match self {
            GyroUnit::RadS => 1.0,
            GyroUnit::DegS => DEG,
            GyroUnit::DegH => DEG / 3600.0,
        }
    }
}

impl std::str::FromStr for GyroUnit {
    type Err = String;
    /// The config's spellings: `rad/s`, `deg/s`, `deg/h` (for command lines too).
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rad/s" => Ok(GyroUnit::RadS),
            "deg/s" => Ok(GyroUnit::DegS),
            "deg/h" => Ok(GyroUnit::DegH),
            _ => Err(format!("{s:?}: one of rad/s, deg/s, deg/h")),
        }
    }
}

/// Unit of the accelerometer fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
pub enum AccelUnit {
    /// m/s².
    #[serde(rename = "m/s2")]
    MS2,
    /// g (standard gravity, `STANDARD_GRAVITY_M_S2`).
    #[serde(rename = "g")]
    G,
}

impl AccelUnit {
    /// Factor to m/s².
    pub fn to_m_s2(self) -> f64 {
        match self {
            AccelUnit::MS2 => 1.0,
            AccelUnit::G => STANDARD_GRAVITY_M_S2,
        }
    }
}

impl std::str::FromStr for AccelUnit {
    type Err = String;
    /// The config's spellings: `m/s2`, `g`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "m/s2" => Ok(AccelUnit::MS2),
            "g" => Ok(AccelUnit::G),
            _ => Err(format!("{s:?}: one of m/s2, g")),
        }
    }
}

/// Config `[source.text]` (INTERFACE.md §2).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct TextSettings {
    /// `gyro_unit`: `"rad/s"` | `"deg/s"` | `"deg/h"`.
    pub gyro_unit: GyroUnit,
    /// `accel_unit`: `"m/s2"` | `"g"`.
    pub accel_unit: AccelUnit,
}

impl Default for TextSettings {
    fn default() -> Self {
        TextSettings {
            gyro_unit: DEFAULT_GYRO_UNIT,
            accel_unit: DEFAULT_ACCEL_UNIT,
        }
    }
}

/// One parsed line, in the line's own units.
///
/// ```text
/// 12.001  0.1  -3.2  15.0 ,  0.01  -0.02  9.81 *37
/// t       gx   gy    gz      ax    ay     az    checksum (optional)
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TextLine {
    /// Time, s.
    pub t: f64,
    /// Gyro x, y, z in the configured unit.
    pub gyro: [f64; 3],
    /// Accelerometer x, y, z in the configured unit.
    pub accel: [f64; 3],
    /// The `*hh` checksum, if the line had one (already verified).
    pub checksum: Option<u8>,
}

/// Why a line is not a sample.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub(crate) enum TextError {
    /// Over [`MAX_LINE_LEN`].
    #[error("line of {len} bytes is over the {MAX_LINE_LEN}-byte cap")]
    TooLong {
        /// Its length, bytes (at least).
        len: usize,
    },
    /// Not UTF-8.
    #[error("line is not UTF-8")]
    NotUtf8,
    /// Not seven fields.
    #[error("expected 7 fields (t gx gy gz ax ay az), found {found}")]
    FieldCount {
        /// Fields found.
        found: usize,
    },
    /// A field that is not a finite number.
    #[error("field {field} is not a finite number: {text:?}")]
    Number {
        /// 0-based field index (0 = t).
        field: usize,
        /// The field's text, cut to 32 characters.
        text: String,
    },
    /// A `*` not followed by exactly two hex digits.
    #[error("malformed checksum after '*'")]
    ChecksumField,
    /// A time before 0 or after [`MAX_TIME_S`](crate::frame::settings::MAX_TIME_S): no clock says it.
    #[error("time {t} s is outside 0 … 1e10 s")]
    Time {
        /// The line's time.
        t: f64,
    },
    /// The `*hh` checksum does not match.
    #[error("checksum mismatch: calculated {calculated:02X}, found {found:02X}")]
    ChecksumMismatch {
        /// XOR of the bytes before `*`.
        calculated: u8,
        /// The line's `hh`.
        found: u8,
    },
    /// `t` does not increase.
    #[error("time {t} does not increase (previous {previous})")]
    NonIncreasing {
        /// This line's time.
        t: f64,
        /// The previous good line's.
        previous: f64,
    },
    /// The step from the previous time overflows (|t| near the f64 limit).
    #[error("time step from {previous} to {t} overflows")]
    TimeStep {
        /// This line's time.
        t: f64,
        /// The previous good line's.
        previous: f64,
    },
}

/// Parses one line (without its LF; a trailing CR is ignored). `Ok(None)` for a blank or `#`
/// line.
pub(crate) fn parse_line(line: &[u8]) -> Result<Option<TextLine>, TextError> {
    if line.len() > MAX_LINE_LEN {
        return Err(TextError::TooLong { len: line.len() });
    }
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    let text = std::str::from_utf8(line).map_err(|_| TextError::NotUtf8)?;
    let trimmed = text.trim_start();
    if trimmed.is_empty() || trimmed.starts_with('#') {
        return Ok(None);
    }
    let (body, checksum) = match text.rfind('*') {
        None => (text, None),
        Some(star) => {
            let hex = text[star + 1..].trim_end();
            if hex.len() != 2 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(TextError::ChecksumField);
            }
            let found = u8::from_str_radix(hex, 16).map_err(|_| TextError::ChecksumField)?;
            let calculated = text.as_bytes()[..star].iter().fold(0u8, |x, &b| x ^ b);
            if calculated != found {
                return Err(TextError::ChecksumMismatch { calculated, found });
            }
            (&text[..star], Some(found))
        }
    };
    let mut values = [0.0f64; 7];
    let mut n = 0;
    for field in body
        .split(|c: char| c == ',' || c.is_ascii_whitespace())
        .filter(|f| !f.is_empty())
    {
        if n < 7 {
            values[n] = match field.parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => {
                    return Err(TextError::Number {
                        field: n,
                        text: field.chars().take(32).collect(),
                    });
                }
            };
        }
        n += 1;
    }
    if n != 7 {
        return Err(TextError::FieldCount { found: n });
    }
    Ok(Some(TextLine {
        t: values[0],
        gyro: [values[1], values[2], values[3]],
        accel: [values[4], values[5], values[6]],
        checksum,
    }))
}

/// The text decoder: lines to [`Record::Sample`]s, with the time rules of the module doc.
#[derive(Clone, Debug)]
pub(crate) struct TextCodec {
    gyro_scale: f64,
    accel_scale: f64,
    last_t: Option<f64>,
    period: Option<f64>,
    /// Inside an over-long line: dropping bytes until the next newline.
    discarding: bool,
    counts: FrameCounts,
}

impl TextCodec {
    /// A decoder for lines in these units.
    pub(crate) fn new(settings: &TextSettings) -> TextCodec {
        TextCodec {
            gyro_scale: settings.gyro_unit.to_rad_s(),
            accel_scale: settings.accel_unit.to_m_s2(),
            last_t: None,
            period: None,
            discarding: false,
            counts: FrameCounts::default(),
        }
    }

    /// The counts since this decoder was made.
    pub(crate) fn counts(&self) -> FrameCounts {
        self.counts
    }

    /// What the device has said of itself: nothing, text lines carry no status.
    pub(crate) fn health(&self) -> DeviceHealth {
        DeviceHealth::new(DeviceKind::Text)
    }

    /// Handles one complete line of `consumed` bytes (newline included).
    fn line(&mut self, line: &[u8], consumed: usize) -> Option<Record> {
        let result = parse_line(line).and_then(|l| match l {
            None => Ok(None),
            Some(l) => self.timed(&l).map(Some),
        });
        match result {
            Ok(None) => None,
            Ok(Some(sample)) => {
                self.counts.good += 1;
                Some(Record::Sample(sample))
            }
            Err(e) => {
                match e {
                    TextError::ChecksumMismatch { .. } => self.counts.crc += 1,
                    TextError::TooLong { .. } => self.counts.length += 1,
                    _ => self.counts.parse += 1,
                }
                self.counts.garbage_bytes += consumed as u64;
                None
            }
        }
    }

    /// Applies the time rules, then makes the sample.
    fn timed(&mut self, l: &TextLine) -> Result<Sample, TextError> {
        if !(0.0..=crate::frame::settings::MAX_TIME_S).contains(&l.t) {
            return Err(TextError::Time { t: l.t });
        }
        let dt = match self.last_t {
            None => 0.0,
            Some(previous) => {
                let step = l.t - previous;
                if step.is_nan() || step <= 0.0 {
                    return Err(TextError::NonIncreasing { t: l.t, previous });
                }
                if !step.is_finite() {
                    return Err(TextError::TimeStep { t: l.t, previous });
                }
                match self.period {
                    None => {
                        self.period = Some(step);
                        step
                    }
                    Some(p) if step > GAP_FACTOR * p => {
                        // Saturating: absurd times must not overflow the count.
                        let samples = (step / p).round() as u64;
                        self.counts.dropped = self
                            .counts
                            .dropped
                            .saturating_add(samples.saturating_sub(1));
                        p
                    }
                    Some(p) if step * GAP_FACTOR < p => {
                        self.period = Some(step);
                        step
                    }
                    Some(p) => {
                        self.period = Some(p + (step - p) * PERIOD_SMOOTHING);
                        step
                    }
                }
            }
        };
        self.last_t = Some(l.t);
        let (g, a) = (self.gyro_scale, self.accel_scale);
        Ok(Sample::new(
            l.t,
            dt,
            Vector3::new(l.gyro[0] * g, l.gyro[1] * g, l.gyro[2] * g),
            Vector3::new(l.accel[0] * a, l.accel[1] * a, l.accel[2] * a),
        ))
    }
}

impl LineCodec for TextCodec {
    type Item = Record;
    const MAX_LINE: usize = MAX_LINE_LEN;

    fn line(&mut self, line: &[u8], consumed: usize) -> Option<Record> {
        TextCodec::line(self, line, consumed)
    }

    fn framing(&mut self) -> (&mut bool, &mut FrameCounts) {
        (&mut self.discarding, &mut self.counts)
    }
}

impl TextCodec {
    /// The next record from the bytes at the start of `bytes`, and how many bytes it took: see
    /// `lines::decode_slice`.
    pub(crate) fn decode_slice(&mut self, bytes: &[u8]) -> (Option<Record>, usize) {
        lines::decode_slice(self, bytes)
    }
}

/// Decoding, one item at a time; bad input is counted ([`FrameCounts`]), never an error.
impl TextCodec {
    /// The next item from the start of `buf`, which loses the bytes it took; `None` when
    /// `buf` holds no whole frame (what is left is the start of one).
    #[cfg(test)]
    pub(crate) fn decode(&mut self, buf: &mut BytesMut) -> Option<Record> {
        lines::decode(self, buf)
    }

    /// The next item of `buf` at the end of the stream: a frame cut short is counted
    /// (`length`) and dropped, so that `buf` ends empty.
    pub(crate) fn decode_eof(&mut self, buf: &mut BytesMut) -> Option<Record> {
        lines::decode_eof(self, buf)
    }
}

/// Appends a number in its shortest round-trip form, with an exponent where plain digits would
/// be long.
fn write_number(out: &mut Vec<u8>, x: f64) {
    use std::io::Write;
    let a = x.abs();
    // Writing to a Vec cannot fail.
    let _ = if a == 0.0 || (1e-5..1e16).contains(&a) {
        write!(out, "{x}")
    } else {
        write!(out, "{x:e}")
    };
}

/// Whether a written line carries the optional `*hh` checksum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Checksum {
    /// No checksum.
    #[default]
    Omitted,
    /// `*hh` before the newline.
    Appended,
}

/// Writes `sample` as one line in `settings`' units, ending in `\n`, with a `*hh` checksum if
/// `checksum` says so. Numbers are written in their shortest round-trip form, so decoding gives back the
/// values up to the unit conversion's rounding. `dt_s` and status are not carried.
pub fn encode(sample: &Sample, settings: &TextSettings, checksum: Checksum, out: &mut Vec<u8>) {
    let start = out.len();
    write_number(out, sample.time_s);
    let g = settings.gyro_unit.to_rad_s();
    let a = settings.accel_unit.to_m_s2();
    for v in sample.gyro.iter() {
        out.push(b' ');
        write_number(out, v / g);
    }
    for v in sample.accel.iter() {
        out.push(b' ');
        write_number(out, v / a);
    }
    if checksum == Checksum::Appended {
        let x = out[start..].iter().fold(0u8, |x, &b| x ^ b);
        out.push(b'*');
        out.extend_from_slice(format!("{x:02X}").as_bytes());
    }
    out.push(b'\n');
}

#[cfg(test)]
mod tests;
