//! The text protocol: one sample a line (interface §2).
//!
//! ```text
//! t  gx  gy  gz  ax  ay  az  [*hh]
//! 12.001 0.1 -3.2 15.0, 0.01 -0.02 9.81*5C
//! ```
//!
//! `t` in seconds (any origin, increasing), the gyro in [`TextSettings::gyro_unit`], the
//! accelerometer in [`TextSettings::accel_unit`]. Fields are separated by commas and/or spaces
//! (tabs too). Blank lines and lines starting with `#` are skipped. A line may end in `*hh`, the
//! NMEA-style XOR of every byte before the `*`, two hex digits; when present it is verified and a
//! mismatch counts as `crc`. A CR before the LF is ignored.
//!
//! Lines are capped at [`MAX_LINE_LEN`] bytes: a longer one counts one `length` and the decoder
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
//!   running mean of normal steps). A step over [`GAP_FACTOR`] periods is a gap: the
//!   `round(step / period) − 1` missing lines count as `dropped`, and the line after the gap gets
//!   one period as `dt_s` (its values are one sample's, not the gap's). A step under
//!   1 / [`GAP_FACTOR`] periods means the learned period was itself a gap: it is learned anew.
//! - Otherwise `dt_s` is the step itself, so jittery or coarsely printed times still add up to
//!   the true span.

use std::io;

use bytes::BytesMut;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use tokio_util::codec::Decoder;

use super::counts::FrameCounts;
use super::units::{DEG, STANDARD_GRAVITY_M_S2};
use crate::sample::{Record, Sample};

/// The longest line accepted, bytes, without its newline. A full-precision line is under 200.
pub const MAX_LINE_LEN: usize = 512;
/// A step between lines over this many periods is a gap (and under its inverse, a new period).
pub const GAP_FACTOR: f64 = 1.5;
/// Weight of a new step in the running mean of the period.
const PERIOD_SMOOTHING: f64 = 1.0 / 8.0;
/// Default `gyro_unit`: °/h, the natural unit of Earth rate.
pub const DEFAULT_GYRO_UNIT: GyroUnit = GyroUnit::DegH;
/// Default `accel_unit`: m/s².
pub const DEFAULT_ACCEL_UNIT: AccelUnit = AccelUnit::MS2;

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
    /// g (standard gravity, [`STANDARD_GRAVITY_M_S2`]).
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

/// Config `[source.text]` (interface §2).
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
/// 12.001  0.1  -3.2  15.0 ,  0.01  -0.02  9.81 *5C
/// t       gx   gy    gz      ax    ay     az    checksum (optional)
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextLine {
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
pub enum TextError {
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
pub fn parse_line(line: &[u8]) -> Result<Option<TextLine>, TextError> {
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
pub struct TextCodec {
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
    pub fn new(settings: &TextSettings) -> TextCodec {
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
    pub fn counts(&self) -> FrameCounts {
        self.counts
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

impl super::lines::LineCodec for TextCodec {
    type Item = Record;
    const MAX_LINE: usize = MAX_LINE_LEN;

    fn line(&mut self, line: &[u8], consumed: usize) -> Option<Record> {
        TextCodec::line(self, line, consumed)
    }

    fn framing(&mut self) -> (&mut bool, &mut FrameCounts) {
        (&mut self.discarding, &mut self.counts)
    }
}

impl Decoder for TextCodec {
    type Item = Record;
    type Error = io::Error;

    fn decode(&mut self, buf: &mut BytesMut) -> io::Result<Option<Record>> {
        Ok(super::lines::decode(self, buf))
    }

    fn decode_eof(&mut self, buf: &mut BytesMut) -> io::Result<Option<Record>> {
        Ok(super::lines::decode_eof(self, buf))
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

/// Writes `sample` as one line in `settings`' units, ending in `\n`, with a `*hh` checksum if
/// `checksum`. Numbers are written in their shortest round-trip form, so decoding gives back the
/// values up to the unit conversion's rounding. `dt_s`, status and sequence are not carried.
pub fn encode(sample: &Sample, settings: &TextSettings, checksum: bool, out: &mut Vec<u8>) {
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
    if checksum {
        let x = out[start..].iter().fold(0u8, |x, &b| x ^ b);
        out.push(b'*');
        out.extend_from_slice(format!("{x:02X}").as_bytes());
    }
    out.push(b'\n');
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn decode_all(codec: &mut TextCodec, bytes: &[u8]) -> Vec<Sample> {
        let mut buf = BytesMut::from(bytes);
        let mut out = Vec::new();
        while let Some(r) = codec.decode_eof(&mut buf).unwrap() {
            let Record::Sample(s) = r else { panic!() };
            out.push(s);
        }
        assert!(buf.is_empty());
        out
    }

    #[test]
    fn parses_separators_comments_and_units() {
        let input = b"# t gx gy gz ax ay az\n\n  \n\
            0.000 15.041 0 0, 0 0 9.81\n\
            0.001,15.041,0,0,0,0,9.81\r\n\
            0.002  ,  15.041 0 0 0 0 9.81";
        let mut codec = TextCodec::new(&TextSettings::default());
        let out = decode_all(&mut codec, input);
        assert_eq!(out.len(), 3);
        let earth = 15.041_f64.to_radians() / 3600.0;
        for s in &out {
            assert!((s.gyro.x - earth).abs() < 1e-18);
            assert_eq!(s.accel.z, 9.81);
        }
        assert_eq!(out[0].dt_s, 0.0);
        assert!((out[1].dt_s - 0.001).abs() < 1e-15);
        let c = codec.counts();
        assert_eq!((c.good, c.parse, c.garbage_bytes), (3, 0, 0));

        let g = TextSettings {
            gyro_unit: GyroUnit::DegS,
            accel_unit: AccelUnit::G,
        };
        let out = decode_all(&mut TextCodec::new(&g), b"1 1 0 0 0 0 1\n");
        assert!((out[0].gyro.x - 1f64.to_radians()).abs() < 1e-15);
        assert_eq!(out[0].accel.z, STANDARD_GRAVITY_M_S2);
    }

    #[test]
    fn checksum_is_verified_when_present() {
        let body = "1.5 0 0 0 0 0 9.8";
        let x = body.bytes().fold(0u8, |x, b| x ^ b);
        let good = format!("{body}*{x:02X}\n{body}*{x:02x}  \n");
        assert_eq!(
            parse_line(format!("{body}*{x:02X}").as_bytes())
                .unwrap()
                .unwrap()
                .checksum,
            Some(x)
        );
        let bad = format!("{body}*{:02X}\n", x ^ 1);
        let mut codec = TextCodec::new(&TextSettings::default());
        let out = decode_all(&mut codec, format!("{good}{bad}").as_bytes());
        // The second good line repeats t: a parse error, not a checksum one.
        assert_eq!(out.len(), 1);
        let c = codec.counts();
        assert_eq!((c.crc, c.parse), (1, 1));
        assert_eq!(
            parse_line(bad.trim_end().as_bytes()),
            Err(TextError::ChecksumMismatch {
                calculated: x,
                found: x ^ 1
            })
        );
        assert_eq!(
            parse_line(b"1 2 3 4 5 6 7*G1"),
            Err(TextError::ChecksumField)
        );
        assert_eq!(
            parse_line(b"1 2 3 4 5 6 7*1"),
            Err(TextError::ChecksumField)
        );
    }

    #[test]
    fn bad_lines_are_counted_and_skipped() {
        let input = b"0 0 0 0 0 0 9.8\n1 2 3\nx 0 0 0 0 0 9.8\n0.5 0 0 0 0 0 nan\n\xff\xfe\n1 0 0 0 0 0 9.8\n";
        let mut codec = TextCodec::new(&TextSettings::default());
        let out = decode_all(&mut codec, input);
        assert_eq!(out.len(), 2);
        let c = codec.counts();
        assert_eq!(c.parse, 4);
        assert_eq!(c.garbage_bytes, (6 + 16 + 18 + 3) as u64);
    }

    #[test]
    fn non_increasing_time_is_a_parse_error() {
        let input = b"1 0 0 0 0 0 0\n1 0 0 0 0 0 0\n0.5 0 0 0 0 0 0\n1.01 0 0 0 0 0 0\n";
        let mut codec = TextCodec::new(&TextSettings::default());
        let out = decode_all(&mut codec, input);
        assert_eq!(out.len(), 2);
        assert_eq!(codec.counts().parse, 2);
        assert!((out[1].dt_s - 0.01).abs() < 1e-12);
    }

    #[test]
    fn absurd_times_do_not_overflow() {
        let input = b"-1e308 0 0 0 0 0 0
1e308 0 0 0 0 0 0
-1e308 0 0 0 0 0 0
1e-300 0 0 0 0 0 0
1e308 0 0 0 0 0 0
";
        let mut codec = TextCodec::new(&TextSettings::default());
        let out = decode_all(&mut codec, input);
        assert_eq!(out.len(), 3);
        assert!(out.iter().all(|s| s.dt_s.is_finite()));
    }

    #[test]
    fn gaps_count_dropped_and_use_the_period() {
        let mut input = String::new();
        for t in [0.0, 0.01, 0.02, 0.03, 0.07, 0.08] {
            input.push_str(&format!("{t} 0 0 0 0 0 9.8\n"));
        }
        let mut codec = TextCodec::new(&TextSettings::default());
        let out = decode_all(&mut codec, input.as_bytes());
        assert_eq!(out.len(), 6);
        assert_eq!(codec.counts().dropped, 3);
        assert!((out[4].dt_s - 0.01).abs() < 1e-9, "{}", out[4].dt_s);
        assert!((out[5].dt_s - 0.01).abs() < 1e-9);
        // A first step that spans a gap is corrected by the next normal one.
        let mut codec = TextCodec::new(&TextSettings::default());
        let out = decode_all(
            &mut codec,
            b"0 0 0 0 0 0 0\n0.03 0 0 0 0 0 0\n0.04 0 0 0 0 0 0\n0.05 0 0 0 0 0 0\n",
        );
        assert!((out[3].dt_s - 0.01).abs() < 1e-9);
        assert_eq!(codec.counts().dropped, 0);
    }

    #[test]
    fn long_lines_resync_on_the_next_newline() {
        let mut input = b"0 0 0 0 0 0 9.8\n".to_vec();
        input.extend(std::iter::repeat_n(b'7', 2000));
        input.extend_from_slice(b"\n1 0 0 0 0 0 9.8\n");
        let mut codec = TextCodec::new(&TextSettings::default());
        // Fed in small pieces, the long line must never be buffered whole.
        let mut buf = BytesMut::new();
        let mut out = Vec::new();
        for chunk in input.chunks(100) {
            buf.extend_from_slice(chunk);
            while let Some(r) = codec.decode(&mut buf).unwrap() {
                out.push(r);
            }
            assert!(buf.len() <= MAX_LINE_LEN + 100);
        }
        assert_eq!(out.len(), 2);
        let c = codec.counts();
        assert_eq!((c.length, c.garbage_bytes), (1, 2001));
    }

    #[test]
    fn split_at_every_boundary_decodes_the_same() {
        let s = TextSettings::default();
        let mut stream = Vec::new();
        for i in 0..3 {
            let sample = Sample::new(
                i as f64 * 0.01,
                0.01,
                Vector3::new(1e-5, 2e-5, 7e-5),
                Vector3::new(0.0, 0.1, 9.8),
            );
            encode(&sample, &s, i % 2 == 0, &mut stream);
        }
        let whole = decode_all(&mut TextCodec::new(&s), &stream);
        assert_eq!(whole.len(), 3);
        for cut in 0..=stream.len() {
            let mut codec = TextCodec::new(&s);
            let mut buf = BytesMut::new();
            let mut out = Vec::new();
            for part in [&stream[..cut], &stream[cut..]] {
                buf.extend_from_slice(part);
                while let Some(Record::Sample(r)) = codec.decode(&mut buf).unwrap() {
                    out.push(r);
                }
            }
            while let Some(Record::Sample(r)) = codec.decode_eof(&mut buf).unwrap() {
                out.push(r);
            }
            assert_eq!(out, whole, "cut at {cut}");
        }
    }

    #[test]
    fn settings_parse_with_the_config_spellings() {
        // What --check-config prints must read back the same.
        let d = TextSettings::default();
        assert_eq!(
            toml::from_str::<TextSettings>(&toml::to_string(&d).unwrap()).unwrap(),
            d
        );
        let s: TextSettings = toml::from_str("gyro_unit = \"rad/s\"\naccel_unit = \"g\"").unwrap();
        assert_eq!(s.gyro_unit, GyroUnit::RadS);
        assert_eq!(s.accel_unit, AccelUnit::G);
        assert_eq!(
            toml::from_str::<TextSettings>("").unwrap(),
            TextSettings::default()
        );
        assert_eq!(TextSettings::default().gyro_unit, GyroUnit::DegH);
        assert!(toml::from_str::<TextSettings>("gyro_unit = \"deg/min\"").is_err());
        assert!(toml::from_str::<TextSettings>("unit = \"g\"").is_err());
    }

    fn arb_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            -1e3f64..1e3,
            -1e-6f64..1e-6,
            Just(0.0),
            (-300i32..300).prop_map(|e| 10f64.powi(e) * 1.234_567_890_123),
        ]
    }

    proptest! {
        #[test]
        fn round_trip(
            t0 in -1e6f64..1e6,
            steps in proptest::collection::vec((1e-4f64..1e-2, [arb_value(), arb_value(), arb_value(), arb_value(), arb_value(), arb_value()]), 1..10),
            gyro_unit in prop_oneof![Just(GyroUnit::RadS), Just(GyroUnit::DegS), Just(GyroUnit::DegH)],
            accel_unit in prop_oneof![Just(AccelUnit::MS2), Just(AccelUnit::G)],
            checksum in any::<bool>(),
        ) {
            let settings = TextSettings { gyro_unit, accel_unit };
            let mut t = t0;
            let mut bytes = Vec::new();
            let mut sent = Vec::new();
            for (dt, v) in &steps {
                t += dt;
                let s = Sample::new(t, *dt, Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]));
                encode(&s, &settings, checksum, &mut bytes);
                sent.push(s);
            }
            let mut codec = TextCodec::new(&settings);
            let out = decode_all(&mut codec, &bytes);
            prop_assert_eq!(out.len(), sent.len());
            for (d, s) in out.iter().zip(&sent) {
                prop_assert_eq!(d.time_s, s.time_s);
                for i in 0..3 {
                    prop_assert!((d.gyro[i] - s.gyro[i]).abs() <= 4e-16 * s.gyro[i].abs());
                    prop_assert!((d.accel[i] - s.accel[i]).abs() <= 4e-16 * s.accel[i].abs());
                }
            }
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
            let mut codec = TextCodec::new(&TextSettings::default());
            let mut buf = BytesMut::from(&bytes[..]);
            while codec.decode_eof(&mut buf).unwrap().is_some() {}
            prop_assert!(buf.is_empty());
        }

        #[test]
        fn garbage_lines_between_lines_lose_nothing(
            n in 1usize..20,
            garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>().prop_filter("no newline", |b| *b != b'\n'), 1..100), 20),
        ) {
            let settings = TextSettings::default();
            let mut stream = Vec::new();
            let mut garbage_len = 0u64;
            let mut comments = 0u64;
            for (i, g) in garbage.iter().enumerate().take(n) {
                // A garbage line; one that is blank or a comment is skipped, not counted.
                let blank = parse_line(g) == Ok(None);
                if blank { comments += 1 } else { garbage_len += g.len() as u64 + 1 }
                stream.extend_from_slice(g);
                stream.push(b'\n');
                let s = Sample::new(i as f64, 1.0, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.8));
                encode(&s, &settings, i % 2 == 1, &mut stream);
            }
            let mut codec = TextCodec::new(&settings);
            let out = decode_all(&mut codec, &stream);
            prop_assert_eq!(out.len(), n);
            let c = codec.counts();
            prop_assert_eq!(c.garbage_bytes, garbage_len);
            prop_assert_eq!(c.bad(), n as u64 - comments);
        }
    }
}
