//! The sample stream (INTERFACE.md §3, "Samples"): the calibrated samples of the daemon's
//! source, handed on to the clients that ask, each at its own pace.
//!
//! The core loop puts each batch in one [`SampleRing`] shared by every reader ([`SampleFeed`]);
//! a client's task takes what it has not sent yet from there ([`Reader`]) when its socket will
//! take more, and writes it as `SAMPLES` lines. The ring holds the last [`SAMPLE_QUEUE`]
//! samples: a reader that falls further behind loses the oldest, counts them and is told. The
//! core never waits for a reader, and formats nothing for one: a reader's lines are made in its
//! own task, from its own place in the ring.
//!
//! The ring is ours rather than `tokio::sync::broadcast`: a broadcast bounds and counts its
//! lag in messages, and a message a sample would wake each reader for every sample.

use super::stamp::{Stamped, Stamper};
use crate::config::Config;
use crate::{Calibration, Record, Sample};
use gyrolat_proto::{
    Decimation, MAX_DECIMATE, MAX_SAMPLE_LINE, MAX_SAMPLES_PER_LINE, SampleBatch, SampleNoise,
    SamplesInfo,
};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::Notify;
use tokio::time::Instant;

/// Samples kept for a reader that falls behind: 3.3 s at 5 kHz, 16 s at 1 kHz; 56 bytes each.
pub(crate) const SAMPLE_QUEUE: usize = 16_384;
/// A change of the device's rate by more than this fraction is told in a new `SAMPLES_INFO`.
const RATE_CHANGE: f64 = 0.05;
/// Weight of a sample's interval in the running mean the rate is told from.
const RATE_SMOOTHING: f64 = 1.0 / 64.0;
/// The least time between two writes of a reader's lines (INTERFACE.md §3): each write costs the
/// daemon a system call and the reader a wake-up, whatever it holds. At 5 kHz, a write for each
/// read of the source made the stream cost the daemon 1.6 times its CPU; lines 20 ms apart, 1.4
/// (docs/BENCHMARKS.md).
pub(crate) const GAP: Duration = Duration::from_millis(20);
/// Bytes of lines a reader writes at once, about: a reader catching up gets several lines a
/// write, without one write holding more than the socket's buffer takes.
const WRITE: usize = 32 * 1024;

/// What a `SAMPLES_INFO` says that is the same for every reader.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct StreamInfo {
    run: Arc<str>,
    session: u64,
    device: &'static str,
    device_rate_hz: f64,
    /// `[sensor]` in SI; the per-sample σ is each reader's.
    noise: SampleNoise,
}

impl StreamInfo {
    /// The `SAMPLES_INFO` for a reader of every `decimate`-th sample by `mode`.
    fn for_reader(&self, decimate: u32, mode: Decimation) -> SamplesInfo {
        let rate_hz = self.device_rate_hz / f64::from(decimate);
        // A sample is the mean over one device interval (pick) or `decimate` of them (mean).
        let mean_over_hz = match mode {
            Decimation::Pick => self.device_rate_hz,
            Decimation::Mean => rate_hz,
        };
        let n = &self.noise;
        SamplesInfo {
            class: "SAMPLES_INFO".into(),
            run: self.run.to_string(),
            session: self.session,
            device: self.device.into(),
            device_rate_hz: self.device_rate_hz,
            decimate,
            mode,
            rate_hz,
            axes: "imu".into(),
            gyro_unit: "rad/s".into(),
            accel_unit: "m/s^2".into(),
            noise: SampleNoise {
                gyro_sigma_rad_s: n.gyro_density_rad_s_rt_hz * mean_over_hz.sqrt(),
                accel_sigma_m_s2: n.accel_density_m_s2_rt_hz * mean_over_hz.sqrt(),
                ..*n
            },
            max_line: MAX_SAMPLE_LINE,
            queue: SAMPLE_QUEUE,
        }
    }
}

/// `[sensor]`'s figures in SI, from the estimator's config.
fn noise(config: &Config) -> SampleNoise {
    let e = &config.estimator;
    SampleNoise {
        gyro_density_rad_s_rt_hz: e.gyro_arw,
        accel_density_m_s2_rt_hz: e.accel_vrw,
        gyro_bias_instability_rad_s: e.gyro_bias_instability,
        accel_bias_instability_m_s2: e.accel_bias_instability,
        gyro_turn_on_bias_rad_s: e.gyro_turn_on_bias,
        accel_turn_on_bias_m_s2: e.accel_turn_on_bias,
        gyro_sigma_rad_s: 0.0,
        accel_sigma_m_s2: 0.0,
    }
}

#[derive(Default)]
struct Ring {
    samples: VecDeque<Stamped>,
    /// How many samples went in before `samples[0]`.
    first: u64,
    /// Each info with the index of its first sample, oldest first; the first is in force at
    /// `first` (or is the latest, with nothing after it).
    infos: VecDeque<(u64, Arc<StreamInfo>)>,
}

impl Ring {
    fn end(&self) -> u64 {
        self.first + self.samples.len() as u64
    }
}

/// The samples of the last [`SAMPLE_QUEUE`], shared by the core (which writes) and the readers.
#[derive(Default)]
pub(crate) struct SampleRing {
    ring: Mutex<Ring>,
    /// Woken after each batch.
    more: Notify,
    readers: AtomicUsize,
}

impl SampleRing {
    fn lock(&self) -> std::sync::MutexGuard<'_, Ring> {
        // Every change under the lock leaves the ring whole: a panic elsewhere spoils nothing.
        self.ring.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Readers subscribed now.
    pub(crate) fn readers(&self) -> usize {
        self.readers.load(Ordering::Relaxed)
    }

    /// Appends a batch under `info`, the oldest going beyond [`SAMPLE_QUEUE`].
    fn push(&self, batch: &[Stamped], info: &Arc<StreamInfo>) {
        let mut r = self.lock();
        if r.samples.capacity() == 0 {
            r.samples.reserve_exact(SAMPLE_QUEUE);
        }
        let end = r.end();
        if r.infos.back().is_none_or(|(_, i)| !Arc::ptr_eq(i, info)) {
            r.infos.push_back((end, info.clone()));
        }
        for s in batch {
            if r.samples.len() == SAMPLE_QUEUE {
                r.samples.pop_front();
                r.first += 1;
            }
            r.samples.push_back(*s);
        }
        let first = r.first;
        while r.infos.len() > 1 && r.infos[1].0 <= first {
            r.infos.pop_front();
        }
        drop(r);
        self.more.notify_waiters();
    }

    /// With no reader left, the memory goes back (a new reader starts from its subscription).
    fn release(&self) {
        let mut r = self.lock();
        if r.samples.capacity() > 0 {
            let end = r.end();
            r.samples = VecDeque::new();
            r.first = end;
        }
    }
}

/// The core's side of the stream: the sequence and clock ([`Stamper`]), the calibration, and
/// what the info says.
pub(crate) struct SampleFeed {
    ring: Arc<SampleRing>,
    stamper: Stamper,
    calibration: Calibration,
    run: Arc<str>,
    session: u64,
    noise: SampleNoise,
    /// The running mean of the samples' intervals, s.
    interval_s: Option<f64>,
    info: Option<Arc<StreamInfo>>,
    scratch: Vec<Sample>,
    stamped: Vec<Stamped>,
}

impl SampleFeed {
    /// The feed of `ring` for a daemon on `config`, in the run named `run`.
    pub(crate) fn new(ring: Arc<SampleRing>, config: &Config, run: &str) -> SampleFeed {
        SampleFeed {
            ring,
            stamper: Stamper::default(),
            calibration: config.calibration,
            run: Arc::from(run),
            session: 0,
            noise: noise(config),
            interval_s: None,
            info: None,
            scratch: Vec::new(),
            stamped: Vec::new(),
        }
    }

    /// The source opened (again): a new session of the device.
    pub(crate) fn opened(&mut self) {
        self.stamper.new_session();
        self.session += 1;
        self.interval_s = None;
        self.info = None;
        self.stamped.clear();
    }

    /// A reload: the calibration and `[sensor]` as they are now.
    pub(crate) fn configure(&mut self, config: &Config) {
        let noise = noise(config);
        if noise != self.noise || config.calibration != self.calibration {
            // The same samples mean something else from here on: said in a new info.
            (self.noise, self.calibration) = (noise, config.calibration);
            self.info = None;
        }
    }

    /// A batch from a device of `kind`, read at system time `wall_ns`.
    pub(crate) fn feed(&mut self, records: &[Record], kind: &'static str, wall_ns: i64) {
        let samples = records.iter().filter_map(|r| match r {
            Record::Sample(s) => Some(s),
            Record::SelfTest { .. } => None,
        });
        if self.ring.readers() == 0 {
            // Nobody reads: only the count and the clock go on.
            self.stamper.skip(samples, wall_ns);
            self.stamped.clear();
            self.ring.release();
            return;
        }
        self.scratch.clear();
        self.scratch.extend(samples.copied());
        if self.scratch.is_empty() {
            return;
        }
        for s in &mut self.scratch {
            self.calibration.apply(s);
        }
        // What came before the session's first interval (a text source's first line has none)
        // waits for it: an info's rate is never 0.
        if self.interval_s.is_none() && self.stamped.len() >= SAMPLE_QUEUE {
            self.stamped.clear();
        }
        self.stamper
            .stamp(self.scratch.iter(), wall_ns, &mut self.stamped);
        let Some(info) = self.info_for(kind) else {
            return;
        };
        self.ring.push(&self.stamped, &info);
        self.stamped.clear();
    }

    /// The info in force for this batch: a new one when the device, its rate (by over
    /// [`RATE_CHANGE`]) or the figures changed; `None` before any sample of the session has
    /// had an interval.
    fn info_for(&mut self, kind: &'static str) -> Option<Arc<StreamInfo>> {
        for s in self.scratch.iter().filter(|s| s.dt_s > 0.0) {
            let mean = self.interval_s.get_or_insert(s.dt_s);
            *mean += (s.dt_s - *mean) * RATE_SMOOTHING;
        }
        let rate = 1.0 / self.interval_s?;
        if let Some(info) = &self.info
            && info.device == kind
            && (rate - info.device_rate_hz).abs() <= RATE_CHANGE * info.device_rate_hz
        {
            return Some(info.clone());
        }
        let info = Arc::new(StreamInfo {
            run: self.run.clone(),
            session: self.session,
            device: kind,
            device_rate_hz: rate,
            noise: self.noise,
        });
        self.info = Some(info.clone());
        Some(info)
    }
}

/// A reader's decimation, and the mean it is making.
#[derive(Clone, Copy, Debug)]
struct Thinning {
    decimate: u32,
    mode: Decimation,
    /// The mean's group (`seq / decimate`), members, and sums.
    group: u64,
    members: u32,
    gyro: [f64; 3],
    accel: [f64; 3],
    invalid: u8,
}

impl Thinning {
    fn new(decimate: u32, mode: Decimation) -> Thinning {
        Thinning {
            decimate,
            mode,
            group: u64::MAX,
            members: 0,
            gyro: [0.0; 3],
            accel: [0.0; 3],
            invalid: 0,
        }
    }

    /// The sample this one makes, if any (INTERFACE.md §3: the group's last sample's `seq` and
    /// times).
    fn take(&mut self, s: &Stamped) -> Option<Stamped> {
        let n = u64::from(self.decimate);
        let last_of_group = s.seq % n == n - 1;
        match self.mode {
            Decimation::Pick => last_of_group.then_some(*s),
            Decimation::Mean => {
                if s.seq / n != self.group {
                    *self = Thinning {
                        group: s.seq / n,
                        ..Thinning::new(self.decimate, self.mode)
                    };
                }
                self.members += 1;
                for k in 0..3 {
                    self.gyro[k] += f64::from(s.gyro[k]);
                    self.accel[k] += f64::from(s.accel[k]);
                }
                self.invalid |= s.invalid;
                if !last_of_group {
                    return None;
                }
                let whole = self.members == self.decimate;
                let d = f64::from(self.decimate);
                let mean = Stamped {
                    gyro: self.gyro.map(|v| (v / d) as f32),
                    accel: self.accel.map(|v| (v / d) as f32),
                    invalid: self.invalid,
                    ..*s
                };
                self.group = u64::MAX;
                whole.then_some(mean)
            }
        }
    }
}

/// What a client asked of the stream: every `decimate`-th sample by `mode`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Subscription {
    /// 1 to [`MAX_DECIMATE`].
    pub decimate: u32,
    /// Pick or mean.
    pub mode: Decimation,
}

impl Subscription {
    /// Checks `decimate`.
    pub fn new(decimate: u64, mode: Decimation) -> Result<Subscription, String> {
        match u32::try_from(decimate) {
            Ok(d) if (1..=MAX_DECIMATE).contains(&d) => Ok(Subscription { decimate: d, mode }),
            _ => Err(format!(
                "\"decimate\" is an integer from 1 to {MAX_DECIMATE}, not {decimate}"
            )),
        }
    }
}

/// One client's place in the stream.
pub(crate) struct Reader {
    ring: Arc<SampleRing>,
    /// The ring's index of the next sample to read.
    cursor: u64,
    /// Samples lost to a full queue since the subscription.
    lost: u64,
    thinning: Thinning,
    /// The info last sent.
    sent: Option<Arc<StreamInfo>>,
    /// A sample that could not join the line before it (a gap), the next line's first.
    carry: Option<Stamped>,
    /// The line being made, and its wire form.
    line: Vec<Stamped>,
    batch: SampleBatch,
}

impl Drop for Reader {
    fn drop(&mut self) {
        self.ring.readers.fetch_sub(1, Ordering::Relaxed);
    }
}

impl Reader {
    /// A reader of the samples that come after now.
    pub(crate) fn new(ring: &Arc<SampleRing>, sub: Subscription) -> Reader {
        ring.readers.fetch_add(1, Ordering::Relaxed);
        Reader {
            ring: ring.clone(),
            cursor: ring.lock().end(),
            lost: 0,
            thinning: Thinning::new(sub.decimate, sub.mode),
            sent: None,
            carry: None,
            line: Vec::with_capacity(MAX_SAMPLES_PER_LINE),
            batch: SampleBatch {
                class: "SAMPLES".into(),
                ..SampleBatch::default()
            },
        }
    }

    /// Samples lost to a full queue so far.
    pub(crate) fn lost(&self) -> u64 {
        self.lost
    }

    /// Waits until there is something to send. Cancel-safe.
    pub(crate) async fn ready(&self) {
        loop {
            let more = self.ring.more.notified();
            let mut more = std::pin::pin!(more);
            more.as_mut().enable();
            if self.carry.is_some() || self.cursor < self.ring.lock().end() {
                return;
            }
            more.await;
        }
    }

    /// Waits until there is something to send and `not_before` has come. Cancel-safe. Until
    /// then the lines wait for a later batch, not for a timer of their own, which would wake
    /// the daemon for them alone: a timer only when no batch comes for [`GAP`] after
    /// `not_before` (the source went quiet).
    pub(crate) async fn due(&self, not_before: Instant) {
        self.ready().await;
        while Instant::now() < not_before {
            tokio::select! {
                () = self.ring.more.notified() => {}
                () = tokio::time::sleep_until(not_before + GAP) => return,
            }
        }
    }

    /// Appends the lines to send now to `out`, each with its newline (an info where it
    /// changed, `SAMPLES` lines of up to [`MAX_SAMPLES_PER_LINE`]): what is waiting, up to
    /// about [`WRITE`] bytes; nothing when nothing is.
    pub(crate) fn next_lines(&mut self, out: &mut Vec<u8>) {
        loop {
            let len = out.len();
            self.next_line(out);
            if out.len() == len || out.len() >= WRITE {
                return;
            }
        }
    }

    fn next_line(&mut self, out: &mut Vec<u8>) {
        self.line.clear();
        let ring = self.ring.clone();
        let r = ring.lock();
        if self.cursor < r.first {
            self.lost += r.first - self.cursor;
            self.cursor = r.first;
            self.thinning = Thinning::new(self.thinning.decimate, self.thinning.mode);
        }
        let mut info_line = None;
        if let Some(s) = self.carry.take() {
            self.line.push(s);
        }
        while self.cursor < r.end() && self.line.len() < MAX_SAMPLES_PER_LINE {
            let i = self.cursor;
            let info = (r.infos.iter().rev().find(|(from, _)| *from <= i))
                .or(r.infos.front())
                .map(|(_, info)| info.clone());
            if let Some(info) = info
                && self.sent.as_ref().is_none_or(|s| !Arc::ptr_eq(s, &info))
            {
                if !self.line.is_empty() {
                    break;
                }
                // A mean goes on across a new rate or reload; a new session starts afresh.
                if self.sent.as_ref().is_none_or(|s| s.session != info.session) {
                    self.thinning = Thinning::new(self.thinning.decimate, self.thinning.mode);
                }
                info_line = Some(info.for_reader(self.thinning.decimate, self.thinning.mode));
                self.sent = Some(info);
            }
            let s = r.samples[(i - r.first) as usize];
            self.cursor += 1;
            let Some(s) = self.thinning.take(&s) else {
                continue;
            };
            // A line holds samples one step apart: a gap starts the next.
            let step = u64::from(self.thinning.decimate);
            if self.line.last().is_some_and(|l| s.seq != l.seq + step) {
                self.carry = Some(s);
                break;
            }
            self.line.push(s);
        }
        drop(r);
        if let Some(info) = info_line {
            // Serialising cannot fail: numbers and strings only.
            let _ = serde_json::to_writer(&mut *out, &info);
            out.push(b'\n');
        }
        if !self.line.is_empty() {
            self.fill_batch();
            let _ = serde_json::to_writer(&mut *out, &self.batch);
            out.push(b'\n');
        }
    }

    /// The line's samples as the wire's arrays, in the batch kept for it (its vectors reused).
    fn fill_batch(&mut self) {
        let (line, b) = (&self.line, &mut self.batch);
        let first = line[0];
        // The device's time as ns from the line's first, each step the difference of two
        // rounded offsets: a reader's sum is within 0.5 ns of every sample's time.
        let offset = |s: &Stamped| ((s.device_s - first.device_s) * 1e9).round() as i64;
        (b.seq, b.n, b.time_ns, b.device_s) =
            (first.seq, line.len(), first.time_ns, first.device_s);
        (b.step, b.lost) = (u64::from(self.thinning.decimate), self.lost);
        b.time_step_ns.clear();
        b.time_step_ns.extend(
            line.windows(2)
                .map(|w| w[1].time_ns.saturating_sub(w[0].time_ns)),
        );
        b.device_step_ns.clear();
        b.device_step_ns.extend(
            line.windows(2)
                .map(|w| offset(&w[1]).saturating_sub(offset(&w[0]))),
        );
        b.gyro.clear();
        b.gyro.extend(line.iter().flat_map(|s| s.gyro));
        b.accel.clear();
        b.accel.extend(line.iter().flat_map(|s| s.accel));
        b.invalid.clear();
        b.invalid.extend(line.iter().map(|s| s.invalid));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    fn info(session: u64) -> Arc<StreamInfo> {
        Arc::new(StreamInfo {
            run: Arc::from("1@2"),
            session,
            device: "kvh1750",
            device_rate_hz: 1000.0,
            noise: SampleNoise::default(),
        })
    }

    fn stamped(seq: u64) -> Stamped {
        Stamped {
            seq,
            time_ns: 1_000_000 * seq as i64,
            device_s: seq as f64 * 1e-3,
            gyro: [seq as f32, 0.0, 0.0],
            accel: [0.0, 0.0, 9.8],
            invalid: 0,
        }
    }

    /// Every line the reader has now, parsed.
    fn lines(r: &mut Reader) -> Vec<Value> {
        let mut out = Vec::new();
        r.next_lines(&mut out);
        let mut all = Vec::new();
        while !out.is_empty() {
            all.extend(
                out.split(|&b| b == b'\n')
                    .filter(|l| !l.is_empty())
                    .map(|l| serde_json::from_slice(l).unwrap()),
            );
            out.clear();
            r.next_lines(&mut out);
        }
        all
    }

    fn seqs(lines: &[Value]) -> Vec<u64> {
        let mut v = Vec::new();
        for l in lines.iter().filter(|l| l["class"] == "SAMPLES") {
            let b: SampleBatch = serde_json::from_value(l.clone()).unwrap();
            v.extend(b.samples().unwrap().map(|s| s.seq));
        }
        v
    }

    #[test]
    fn a_reader_behind_the_ring_loses_the_oldest_and_is_told() {
        let ring = Arc::new(SampleRing::default());
        let mut r = Reader::new(&ring, Subscription::new(1, Decimation::Pick).unwrap());
        let i = info(1);
        let batch: Vec<Stamped> = (0..20_000).map(stamped).collect();
        ring.push(&batch, &i);
        let got = lines(&mut r);
        assert_eq!(got[0]["class"], "SAMPLES_INFO");
        let lost = 20_000 - SAMPLE_QUEUE as u64;
        assert_eq!(got[1]["lost"], lost);
        assert_eq!(seqs(&got), (lost..20_000).collect::<Vec<_>>());
        assert_eq!(r.lost(), lost);
        // Caught up: nothing more, and nothing more lost.
        assert!(lines(&mut r).is_empty());
        // With no reader left, the ring's memory goes back.
        drop(r);
        assert_eq!(ring.readers(), 0);
        ring.release();
        assert_eq!(ring.lock().samples.capacity(), 0);
    }

    #[test]
    fn a_gap_starts_a_line_and_a_new_info_comes_before_its_samples() {
        let ring = Arc::new(SampleRing::default());
        let mut r = Reader::new(&ring, Subscription::new(1, Decimation::Pick).unwrap());
        ring.push(&[stamped(0), stamped(1), stamped(5), stamped(6)], &info(1));
        ring.push(&[stamped(7), stamped(8)], &info(2));
        let got = lines(&mut r);
        let classes: Vec<&str> = got.iter().map(|l| l["class"].as_str().unwrap()).collect();
        assert_eq!(
            classes,
            [
                "SAMPLES_INFO",
                "SAMPLES",
                "SAMPLES",
                "SAMPLES_INFO",
                "SAMPLES"
            ]
        );
        assert_eq!(
            (got[1]["n"].as_u64(), got[2]["seq"].as_u64()),
            (Some(2), Some(5))
        );
        assert_eq!(got[3]["session"], 2);
        assert_eq!(seqs(&got), [0, 1, 5, 6, 7, 8]);
    }

    #[test]
    fn decimation_picks_or_averages_whole_groups() {
        let ring = Arc::new(SampleRing::default());
        let mut pick = Reader::new(&ring, Subscription::new(4, Decimation::Pick).unwrap());
        let mut mean = Reader::new(&ring, Subscription::new(4, Decimation::Mean).unwrap());
        // 0..=11 but 6: the group 4..=7 has a sample missing.
        let batch: Vec<Stamped> = (0..12).filter(|&q| q != 6).map(stamped).collect();
        ring.push(&batch, &info(1));
        let (p, m) = (lines(&mut pick), lines(&mut mean));
        assert_eq!(seqs(&p), [3, 7, 11]);
        assert_eq!(seqs(&m), [3, 11]);
        let b: SampleBatch = serde_json::from_value(m[1].clone()).unwrap();
        assert_eq!(b.gyro[0], 1.5); // the mean of 0, 1, 2, 3
        assert_eq!(b.time_ns, stamped(3).time_ns);
        assert_eq!(
            (p[0]["rate_hz"].as_f64(), m[0]["mode"].as_str()),
            (Some(250.0), Some("mean"))
        );
        assert!(Subscription::new(0, Decimation::Pick).is_err());
        assert!(Subscription::new(u64::from(MAX_DECIMATE) + 1, Decimation::Pick).is_err());
    }
}
