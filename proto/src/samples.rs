//! The sample stream (INTERFACE.md §3, "Samples"; `proto_minor` 4): the daemon hands on the
//! calibrated IMU samples it reads to any client that asks with `{"cmd":"samples"}`, so that the
//! port it owns can still feed a navigation filter, a logger or a ROS graph.
//!
//! The stream opens with a [`SamplesInfo`] (the rate, axes, device and noise figures a reader
//! needs to use the samples) and sends it again whenever what it says changes; the samples come
//! in [`SampleBatch`] lines of compact numbers, at most [`MAX_SAMPLES_PER_LINE`] a line and
//! [`MAX_SAMPLE_LINE`] bytes.

use serde::{Deserialize, Serialize};

/// Longest `SAMPLES` or `SAMPLES_INFO` line, bytes, without the newline: a reader of the
/// sample stream must take lines this long (every other line stays within [`crate::MAX_LINE`]).
pub const MAX_SAMPLE_LINE: usize = 32 * 1024;
/// Samples in one `SAMPLES` line, at most (about 140 bytes each, at most, as written).
pub const MAX_SAMPLES_PER_LINE: usize = 128;
/// The largest `decimate` a request may ask for.
pub const MAX_DECIMATE: u32 = 10_000;

/// The bits of [`ImuSample::invalid`], in order: bit 0 is `gyro_x`, bit 5 `accel_z`.
pub const CHANNELS: [&str; 6] = [
    "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z",
];

/// How a stream of every `decimate`-th sample is made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Decimation {
    /// Every `decimate`-th sample as it is, the one whose `seq % decimate == decimate - 1`: its
    /// noise per sample is the device's, so the white-noise density of the thinned stream is
    /// `√decimate` times the device's (the noise above the new Nyquist frequency folds in).
    #[default]
    Pick,
    /// The mean of `decimate` consecutive samples (`seq` from `k·decimate` to
    /// `k·decimate + decimate - 1`), with the last one's `seq` and times: its noise per sample is
    /// the device's over `√decimate`, the same density at the lower rate (a box filter, which
    /// keeps most of what folds in out). A group with a sample missing is not sent.
    Mean,
}

impl Decimation {
    /// Its name on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Decimation::Pick => "pick",
            Decimation::Mean => "mean",
        }
    }
}

/// The noise figures of `[sensor]` in SI, and what they make of one sample of this stream, so
/// that a reader can give a sample its covariance without reading the daemon's config.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SampleNoise {
    /// Gyro white-noise density (angle random walk), rad/s/√Hz.
    pub gyro_density_rad_s_rt_hz: f64,
    /// Accelerometer white-noise density (velocity random walk), m/s²/√Hz.
    pub accel_density_m_s2_rt_hz: f64,
    /// Gyro bias instability, rad/s.
    pub gyro_bias_instability_rad_s: f64,
    /// Accelerometer bias instability, m/s².
    pub accel_bias_instability_m_s2: f64,
    /// Gyro turn-on bias, 1σ per axis, rad/s (0: calibrated out).
    pub gyro_turn_on_bias_rad_s: f64,
    /// Accelerometer turn-on bias, 1σ per axis, m/s².
    pub accel_turn_on_bias_m_s2: f64,
    /// The white noise of one sample of this stream, 1σ per axis, rad/s: the density times
    /// `√(rate over which the sample is a mean)`; its square is a sample's covariance diagonal.
    pub gyro_sigma_rad_s: f64,
    /// The same for the accelerometer, m/s².
    pub accel_sigma_m_s2: f64,
}

/// `{"class":"SAMPLES_INFO",...}`: what a reader needs to use the samples that follow it; sent
/// before the first `SAMPLES` line of a stream and again whenever any of it changes (a device
/// opened again, another rate, a reload's `[sensor]` or `[calibration]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplesInfo {
    /// `"SAMPLES_INFO"`.
    pub class: String,
    /// This run of the daemon: `seq` counts from 0 again in a new one.
    pub run: String,
    /// The device's session in this run, from 1: it grows when the device is opened again
    /// (unplugged, a reload), when its clock may have started afresh; `seq` goes on.
    pub session: u64,
    /// The decoder, as a report's `device.kind`: `"kvh1750"`, `"stim300"`, `"text"`, `"dbc"`,
    /// `"simulator"`.
    pub device: String,
    /// The device's sample rate, /s (from the samples' own interval).
    pub device_rate_hz: f64,
    /// Every how many device samples this stream sends one.
    pub decimate: u32,
    /// How they are thinned.
    pub mode: Decimation,
    /// This stream's rate, /s: `device_rate_hz / decimate`.
    pub rate_hz: f64,
    /// The axes of `gyro` and `accel`: `"imu"`, the IMU's own x, y, z after `[calibration]`
    /// (the estimator's; no mounting rotation is applied).
    pub axes: String,
    /// `"rad/s"`.
    pub gyro_unit: String,
    /// `"m/s^2"`; the accelerometer reads specific force, +g up at rest.
    pub accel_unit: String,
    /// The noise figures.
    pub noise: SampleNoise,
    /// [`MAX_SAMPLE_LINE`].
    pub max_line: usize,
    /// How many samples the daemon keeps for a reader that falls behind before the oldest go.
    pub queue: usize,
}

/// `{"class":"SAMPLES",...}`: consecutive samples of the stream, as flat arrays. Sample `i`
/// (from 0 to `n - 1`) has `seq + i·step`; its times are the first one's plus the sum of the
/// steps before it; its gyro is `gyro[3i..3i+3]`, its accelerometer `accel[3i..3i+3]`. A gap
/// in `seq` (a device's lost frames, or samples this reader lost) starts a new line.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SampleBatch {
    /// `"SAMPLES"`.
    pub class: String,
    /// The first sample's sequence number: the device's samples counted from 0 in this run of
    /// the daemon, gaps included.
    pub seq: u64,
    /// Samples in the line.
    pub n: usize,
    /// The step of `seq` from one sample to the next: the stream's `decimate`.
    pub step: u64,
    /// The first sample's time on the system clock, ns since the Unix epoch: when it was
    /// measured (INTERFACE.md §3 says how).
    pub time_ns: i64,
    /// The `n - 1` steps of the system-clock time, ns.
    pub time_step_ns: Vec<i64>,
    /// The first sample's time on the device's clock, s (any origin; the device's own).
    pub device_s: f64,
    /// The `n - 1` steps of the device's time, ns.
    pub device_step_ns: Vec<i64>,
    /// Angular rate after calibration, rad/s: x, y, z of each sample in turn (a value out of
    /// `f32`'s range is sent as `null`, read as NaN).
    #[serde(deserialize_with = "nullable")]
    pub gyro: Vec<f32>,
    /// Specific force after calibration, m/s²: x, y, z of each sample in turn.
    #[serde(deserialize_with = "nullable")]
    pub accel: Vec<f32>,
    /// Each sample's channels the device flagged invalid: bit `k` for [`CHANNELS`]`[k]`; 0 when
    /// all are valid.
    pub invalid: Vec<u8>,
    /// The device's samples (before decimation) this reader has lost since its request to its
    /// full queue (it did not read fast enough).
    pub lost: u64,
}

/// Numbers of which some may be `null` (as `serde_json` writes a NaN or an infinity): NaN.
fn nullable<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
    let v: Vec<Option<f32>> = Vec::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f32::NAN)).collect())
}

/// One sample of the stream, as [`SampleBatch::samples`] gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// The device's samples counted from 0 in this run of the daemon.
    pub seq: u64,
    /// System-clock time, ns since the Unix epoch.
    pub time_ns: i64,
    /// The device's time, s.
    pub device_s: f64,
    /// Angular rate, rad/s, x, y, z.
    pub gyro: [f64; 3],
    /// Specific force, m/s², x, y, z.
    pub accel: [f64; 3],
    /// The channels flagged invalid, as [`SampleBatch::invalid`].
    pub invalid: u8,
}

impl ImuSample {
    /// The names of the channels flagged invalid, from [`CHANNELS`].
    pub fn invalid_channels(&self) -> impl Iterator<Item = &'static str> + '_ {
        CHANNELS
            .iter()
            .enumerate()
            .filter(|(k, _)| self.invalid & (1 << k) != 0)
            .map(|(_, name)| *name)
    }
}

impl SampleBatch {
    /// The line's samples; `None` if its arrays do not fit `n` (a line not written by a
    /// gyrolatd).
    pub fn samples(&self) -> Option<impl Iterator<Item = ImuSample> + '_> {
        let n = self.n;
        let fits = n > 0
            && self.time_step_ns.len() == n - 1
            && self.device_step_ns.len() == n - 1
            && self.gyro.len() == 3 * n
            && self.accel.len() == 3 * n
            && self.invalid.len() == n;
        if !fits {
            return None;
        }
        let triple = |v: &[f32], i: usize| [0, 1, 2].map(|k| f64::from(v[3 * i + k]));
        let (mut time_ns, mut device_ns) = (self.time_ns, 0i64);
        Some((0..n).map(move |i| {
            if i > 0 {
                time_ns = time_ns.saturating_add(self.time_step_ns[i - 1]);
                device_ns = device_ns.saturating_add(self.device_step_ns[i - 1]);
            }
            ImuSample {
                seq: self.seq.saturating_add(i as u64 * self.step),
                time_ns,
                device_s: self.device_s + device_ns as f64 * 1e-9,
                gyro: triple(&self.gyro, i),
                accel: triple(&self.accel, i),
                invalid: self.invalid[i],
            }
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_batch_reads_back_sample_by_sample() {
        let line = r#"{"class":"SAMPLES","seq":10,"n":2,"step":5,"time_ns":1000,
            "time_step_ns":[7],"device_s":2.5,"device_step_ns":[5000000],
            "gyro":[1,2,3,4,5,6],"accel":[0,null,9.5,0,0,9.75],"invalid":[0,33],"lost":4}"#;
        let b: SampleBatch = serde_json::from_str(line).unwrap();
        let s: Vec<ImuSample> = b.samples().unwrap().collect();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].seq, s[1].seq), (10, 15));
        assert_eq!((s[0].time_ns, s[1].time_ns), (1000, 1007));
        assert_eq!(s[1].device_s, 2.505);
        assert_eq!(s[1].gyro, [4.0, 5.0, 6.0]);
        assert_eq!(s[1].accel[2], 9.75);
        assert!(s[0].accel[1].is_nan());
        assert_eq!(
            s[1].invalid_channels().collect::<Vec<_>>(),
            ["gyro_x", "accel_z"]
        );
        let short = SampleBatch { n: 3, ..b.clone() };
        assert!(short.samples().is_none());
    }
}
