//! What a sample of the stream carries beyond what its decoder gave: a sequence number that
//! counts the device's samples, and its time on the system clock. Pure: the system-clock time
//! of each batch comes in as an argument.
//!
//! **Sequence.** A sample's `seq` is the previous one's plus the device-clock step between them
//! in sample intervals, `max(1, round(Δt / dt))`, so a device's lost frames show as a gap of
//! their number wherever its clock sees them (a KVH's sequence counter, a STIM300's counter, a
//! timestamp, the text format's times), and a device with no clock gives `+1` each. It counts
//! from 0 at the daemon's first sample and goes on across the device's sessions (a session's
//! first sample is the last one's `+1`: how much an outage lost is unknown).
//!
//! **Time.** The device's clock is steady but has its own origin; the system clock is the one a
//! reader shares. The offset between them is taken from the batches: a batch read at system
//! time `W` whose last sample has device time `d` gives `W − d`, which is the true offset plus
//! the latency of that read (never less). The offset kept is the least seen (the freshest read),
//! allowed to creep up by [`CREEP_PPM`] so that it follows a device clock slower than the system's;
//! a sample's time is its device time plus that offset. So the times are as steady as the
//! device's clock: across a counter's or a timestamp's wrap (unwrapped by the decoders) they
//! keep their spacing. A new, lower offset is slewed in at most a tenth of a sample's interval
//! per sample, so times never go back and their spacing stays within 10 % of the device's; a
//! jump of the system clock (every read [`STEP`] late for [`STEP_AFTER`], or one [`STEP`] early)
//! is followed at once. Each session of the device starts afresh (its clock may have restarted,
//! the system's may have stepped meanwhile).

use crate::Sample;

/// How fast the kept offset may rise, parts per million of system time: above the drift of a
/// device's crystal (tens of ppm).
const CREEP_PPM: i64 = 200;
/// A read this much away from the kept offset, ns, is a step of the system clock (or a
/// stall)...
const STEP: i64 = 100_000_000;
/// ... once every read has been for this long, ns (a read that is late only because the daemon
/// was stopped must not move the offset; an earlier one makes it go at once).
const STEP_AFTER: i64 = 1_000_000_000;
/// The largest `seq` step one sample may take: a clock that jumps absurdly far ahead must not
/// exhaust the count.
const MAX_STEP: u64 = 1 << 32;

/// A sample as the stream keeps and sends it: 56 bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Stamped {
    /// The device's samples counted in this run, gaps included.
    pub(crate) seq: u64,
    /// System-clock time, ns since the Unix epoch.
    pub(crate) time_ns: i64,
    /// The device's time, s.
    pub(crate) device_s: f64,
    /// Angular rate after calibration, rad/s.
    pub(crate) gyro: [f32; 3],
    /// Specific force after calibration, m/s².
    pub(crate) accel: [f32; 3],
    /// The channels flagged invalid (`DeviceStatus::invalid_mask`).
    pub(crate) invalid: u8,
}

/// The sequence and clock of the stream across the daemon's run.
#[derive(Clone, Debug, Default)]
pub(crate) struct Stamper {
    /// The next session's first `seq`.
    next_seq: u64,
    /// The last sample of this session: its device time and `seq`.
    last: Option<(f64, u64)>,
    clock: Clock,
}

/// The offset from the device's clock to the system's, ns, as this session has seen it.
#[derive(Clone, Copy, Debug, Default)]
struct Clock {
    /// The least `W − d` seen (crept up since); `None` before the session's first batch.
    target: Option<i64>,
    /// The offset applied to the last sample, slewed towards `target`.
    applied: i64,
    /// The system time of the last batch, ns.
    wall: i64,
    /// Since when every read has been over [`STEP`] above the target, and the least of them.
    high: Option<(i64, i64)>,
    /// The last time given, ns: none is ever earlier (but after a step of the clock).
    last_time: Option<i64>,
}

/// A device time in integer ns (saturating: a time the decoders let through must not wrap).
fn ns(t_s: f64) -> i64 {
    (t_s * 1e9).round() as i64
}

/// The `seq` step from a sample at device time `from` to one at `to` of interval `dt_s`.
fn step(from: f64, to: f64, dt_s: f64) -> u64 {
    let steps = (to - from) / dt_s;
    if dt_s > 0.0 && steps.is_finite() {
        (steps.round() as u64).clamp(1, MAX_STEP)
    } else {
        1
    }
}

impl Clock {
    /// Takes in a batch read at system time `wall` whose last sample has device time `device`
    /// (ns).
    fn observe(&mut self, wall: i64, device: i64) {
        let read = wall.saturating_sub(device);
        let Some(target) = self.target else {
            *self = Clock {
                target: Some(read),
                applied: read,
                wall,
                high: None,
                last_time: None,
            };
            return;
        };
        // Up to an hour between batches creeps (a clock set years ahead must not overflow it).
        let elapsed = wall.saturating_sub(self.wall).clamp(0, 3_600_000_000_000);
        let crept = target.saturating_add(elapsed * CREEP_PPM / 1_000_000);
        self.wall = wall;
        if read < target.saturating_sub(STEP) {
            // No read is early: the system clock went back.
            self.jump(read);
        } else if read > target.saturating_add(STEP) {
            let (since, least) = self.high.get_or_insert((wall, read));
            *least = (*least).min(read);
            if wall.saturating_sub(*since) >= STEP_AFTER {
                let least = *least;
                self.jump(least);
            } else {
                self.target = Some(crept);
            }
        } else {
            self.target = Some(crept.min(read));
            self.high = None;
        }
    }

    /// The system clock stepped: the offset goes with it at once, and time may go back.
    fn jump(&mut self, offset: i64) {
        self.target = Some(offset);
        self.applied = offset;
        self.high = None;
        self.last_time = None;
    }

    /// The system-clock time of a sample at device time `device` of interval `dt` (ns).
    fn time(&mut self, device: i64, dt: i64) -> i64 {
        let target = self.target.unwrap_or(self.applied);
        let slew = (dt / 10).max(1);
        self.applied =
            (self.applied).saturating_add(target.saturating_sub(self.applied).clamp(-slew, slew));
        let t = device.saturating_add(self.applied);
        let t = match self.last_time {
            Some(last) if t <= last => last.saturating_add(1),
            _ => t,
        };
        self.last_time = Some(t);
        t
    }
}

impl Stamper {
    /// The device opened again: its clock may have started afresh (and the system's may have
    /// stepped meanwhile), and `seq` goes on.
    pub(crate) fn new_session(&mut self) {
        self.last = None;
        self.clock = Clock::default();
    }

    /// The `seq` a sample at device time `t` of interval `dt_s` takes.
    fn seq(&mut self, t: f64, dt_s: f64) -> u64 {
        let seq = match self.last {
            None => self.next_seq,
            Some((last_t, last_seq)) => last_seq.saturating_add(step(last_t, t, dt_s)),
        };
        self.last = Some((t, seq));
        self.next_seq = seq.saturating_add(1);
        seq
    }

    /// Stamps a batch of calibrated samples read at system time `wall_ns` into `out`.
    pub(crate) fn stamp<'a>(
        &mut self,
        samples: impl Iterator<Item = &'a Sample> + Clone,
        wall_ns: i64,
        out: &mut Vec<Stamped>,
    ) {
        let Some(last) = samples.clone().last() else {
            return;
        };
        self.clock.observe(wall_ns, ns(last.time_s));
        out.extend(samples.map(|s| Stamped {
            seq: self.seq(s.time_s, s.dt_s),
            time_ns: self.clock.time(ns(s.time_s), ns(s.dt_s)),
            device_s: s.time_s,
            gyro: s.gyro.map(|v| v as f32).into(),
            accel: s.accel.map(|v| v as f32).into(),
            invalid: s.status.invalid_mask(),
        }));
    }

    /// Counts a batch nobody reads: its `seq` as [`Self::stamp`] would give them (one division
    /// a sample), and the clock at its last sample.
    pub(crate) fn skip<'a>(&mut self, samples: impl Iterator<Item = &'a Sample>, wall_ns: i64) {
        let mut last = None;
        for s in samples {
            self.seq(s.time_s, s.dt_s);
            last = Some(s);
        }
        if let Some(last) = last {
            self.clock.observe(wall_ns, ns(last.time_s));
            self.clock.time(ns(last.time_s), ns(last.dt_s));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn samples(t0: f64, n: usize, dt: f64) -> Vec<Sample> {
        (0..n)
            .map(|i| Sample::new(t0 + i as f64 * dt, dt, Vector3::zeros(), Vector3::zeros()))
            .collect()
    }

    /// Stamps `batches` of `per` samples at `dt`, each read `latency(k)` ns after its last
    /// sample, on a system clock `offset` ns ahead of the device's.
    fn run(
        batches: usize,
        per: usize,
        dt: f64,
        offset: i64,
        latency: impl Fn(usize) -> i64,
    ) -> Vec<Stamped> {
        let mut st = Stamper::default();
        let mut out = Vec::new();
        for k in 0..batches {
            let b = samples((k * per) as f64 * dt, per, dt);
            let wall = ns(b[per - 1].time_s) + offset + latency(k);
            st.stamp(b.iter(), wall, &mut out);
        }
        out
    }

    #[test]
    fn times_follow_the_freshest_read_and_keep_the_device_spacing() {
        let offset = 1_766_600_000_000_000_000;
        // Reads late by 0.2 to 9 ms, one of them by 0.1 ms.
        let out = run(200, 10, 1e-3, offset, |k| {
            if k == 50 {
                100_000
            } else {
                200_000 + (k as i64 * 7_919 % 9) * 1_000_000
            }
        });
        for w in out.windows(2) {
            assert_eq!(w[1].seq, w[0].seq + 1);
            let step = w[1].time_ns - w[0].time_ns;
            assert!((900_000..=1_100_000).contains(&step), "{step}");
        }
        // Once the fresh reads are in, the times are late by about the least latency (0.1 ms,
        // then crept up to the 0.2 ms reads that follow), never early.
        for s in &out[600..] {
            let err = s.time_ns - (ns(s.device_s) + offset);
            assert!((0..=250_000).contains(&err), "{err}");
        }
    }

    #[test]
    fn a_gap_in_the_device_clock_is_a_gap_in_seq() {
        let mut st = Stamper::default();
        let mut out = Vec::new();
        let mut b = samples(0.0, 5, 0.01);
        b.extend(samples(0.08, 3, 0.01)); // 0.05, 0.06, 0.07 lost
        st.stamp(b.iter(), 1_000_000_000, &mut out);
        let seqs: Vec<u64> = out.iter().map(|s| s.seq).collect();
        assert_eq!(seqs, [0, 1, 2, 3, 4, 8, 9, 10]);
        // Nobody reading: the count goes on the same.
        st.skip(samples(0.11, 4, 0.01).iter(), 1_200_000_000);
        st.stamp(samples(0.15, 1, 0.01).iter(), 1_300_000_000, &mut out);
        assert_eq!(out.last().unwrap().seq, 15);
        // A new session goes on from the last.
        st.new_session();
        st.stamp(samples(7.0, 2, 0.01).iter(), 1_400_000_000, &mut out);
        assert_eq!(out[out.len() - 2].seq, 16);
        assert!(out.windows(2).all(|w| w[1].time_ns > w[0].time_ns));
    }

    /// Whether anyone reads or not, `seq` is the same: a text source's jittery intervals and a
    /// gap inside a session's first batch included.
    #[test]
    fn skip_counts_as_stamp_does() {
        let jittery: Vec<Sample> = (0..40)
            .map(|i| {
                let t = i as f64 * 0.01 + if i == 20 { 0.05 } else { 0.0 } + (i % 3) as f64 * 0.002;
                Sample::new(
                    t,
                    0.01 + (i % 3) as f64 * 0.004,
                    Vector3::zeros(),
                    Vector3::zeros(),
                )
            })
            .collect();
        let (mut a, mut b) = (Stamper::default(), Stamper::default());
        let mut out = Vec::new();
        for (k, chunk) in jittery.chunks(7).enumerate() {
            let wall = 1_000_000_000 * (k as i64 + 1);
            a.stamp(chunk.iter(), wall, &mut out);
            b.skip(chunk.iter(), wall);
        }
        assert_eq!(a.next_seq, b.next_seq);
        assert_eq!(a.last, b.last);
    }

    /// Times and clocks no sane device has: counted, never a panic.
    #[test]
    fn absurd_times_do_not_panic() {
        let mut st = Stamper::default();
        let mut out = Vec::new();
        for (t, wall) in [
            (-1e10, 0),
            (1e300, i64::MAX),
            (f64::NAN, i64::MIN),
            (0.0, 1_000),
            (1e-9, i64::MAX),
            (f64::INFINITY, 0),
        ] {
            st.stamp(samples(t, 3, 1e-3).iter(), wall, &mut out);
            st.skip(samples(t, 3, 0.0).iter(), wall);
        }
        assert!(out.windows(2).all(|w| w[1].seq > w[0].seq));
    }

    #[test]
    fn a_step_of_the_system_clock_is_followed() {
        let offset = 5_000_000_000;
        // Forward by 30 s after batch 100: every read is late from then on.
        let out = run(300, 10, 1e-3, offset, |k| {
            if k >= 100 { 30_000_000_000 } else { 0 }
        });
        let last = out.last().unwrap();
        assert!((last.time_ns - (ns(last.device_s) + offset + 30_000_000_000)).abs() < 1_000_000);
        // A stall of 0.5 s (late reads, then fresh ones) moves nothing.
        let out = run(300, 10, 1e-3, offset, |k| {
            if (100..150).contains(&k) {
                500_000_000
            } else {
                0
            }
        });
        assert!(
            out.iter()
                .all(|s| (s.time_ns - (ns(s.device_s) + offset)).abs() < 1_000_000)
        );
        // Back by 30 s: at once.
        let out = run(300, 10, 1e-3, offset, |k| {
            if k >= 100 { -30_000_000_000 } else { 0 }
        });
        let last = out.last().unwrap();
        assert_eq!(last.time_ns, ns(last.device_s) + offset - 30_000_000_000);
    }
}
