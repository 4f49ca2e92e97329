//! The sample stream (INTERFACE.md §3, "Samples") from the real daemon: KVH frames over a real
//! pty and the built-in simulator in, a subscriber's `SAMPLES` lines out, checked against what
//! the estimator was fed (the same bytes decoded and calibrated here).

use crate::common;

use common::{Client, Daemon, Pty};
use gyrolat::frame::kvh::{self, KvhFormat, KvhSettings};
use gyrolat::frame::{SerialCodec, SerialProtocol};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use gyrolat::{Record, Sample};
use gyrolat_proto::{ImuSample, SampleBatch, SamplesInfo};
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// A calibration that changes every value, so that a stream of uncalibrated samples fails.
const CALIBRATION: &str = "[calibration]
gyro_bias_deg_h = [1.5, -2.0, 0.5]
gyro_matrix = [[1.001, 0.0002, 0.0], [0.0, 0.999, -0.0003], [0.0001, 0.0, 1.0005]]
accel_bias_m_s2 = [0.002, -0.001, 0.003]
accel_matrix = [[0.9995, 0.0, 0.0004], [0.0, 1.0003, 0.0], [-0.0002, 0.0, 1.0]]";

/// A serial KVH daemon's config at `rate_hz`, `extra` appended.
fn kvh_config(rate_hz: f64, extra: &str) -> String {
    format!(
        r#"
[source]
kind = "serial"
device = "{{dir}}/imu"
protocol = "kvh1750"
[source.kvh1750]
rate_hz = {rate_hz}
{sensor}
[checks]
stale_s = 10.0
{extra}
"#,
        sensor = common::SIM_SENSOR
    )
}

/// `seconds` of a still navigation-grade IMU at `rate_hz`, its times from `t0_s`.
fn still(rate_hz: f64, seconds: f64, t0_s: f64) -> Vec<Sample> {
    let scenario = Scenario::still(50.45, 3.0, -2.0, 40.0);
    Simulator::new(ImuSpec::grade(Grade::Navigation), scenario, rate_hz, 7)
        .take((seconds * rate_hz) as usize)
        .map(|mut s| {
            s.time_s += t0_s;
            s
        })
        .collect()
}

/// Those samples as KVH frames of `format`.
fn frames(samples: &[Sample], rate_hz: f64, format: KvhFormat) -> Vec<Vec<u8>> {
    let settings = KvhSettings {
        rate_hz,
        ..KvhSettings::default()
    };
    (samples.iter().enumerate())
        .map(|(i, s)| {
            let mut out = Vec::new();
            kvh::encode(s, &settings, format, (i % 128) as u8, &mut out);
            out
        })
        .collect()
}

/// What the estimator is fed from those frames: decoded as the daemon decodes them, calibrated
/// by the daemon's config.
fn fed(frames: &[Vec<u8>], rate_hz: f64, config: &str, dir: &Path) -> Vec<Sample> {
    let config = gyrolat::config::Config::parse(&config.replace("{dir}", "/x"), dir).unwrap();
    let settings = KvhSettings {
        rate_hz,
        ..KvhSettings::default()
    };
    let mut codec = SerialCodec::new(&SerialProtocol::Kvh1750(settings));
    let mut buf = bytes::BytesMut::from(&frames.concat()[..]);
    codec
        .records(&mut buf)
        .filter_map(|r| match r {
            Record::Sample(mut s) => {
                config.calibration.apply(&mut s);
                Some(s)
            }
            Record::SelfTest { .. } => None,
        })
        .collect()
}

/// What a sample reader has read: the infos and the samples, in order, and the last `lost`.
#[derive(Default)]
struct Stream {
    infos: Vec<SamplesInfo>,
    samples: Vec<ImuSample>,
    lost: u64,
    reports: Vec<(Instant, Value)>,
}

impl Stream {
    /// Takes in one line; false at the end of the connection.
    fn read(&mut self, c: &mut Client) -> bool {
        let Some(v) = c.next() else { return false };
        match v["class"].as_str() {
            Some("SAMPLES_INFO") => self.infos.push(serde_json::from_value(v).unwrap()),
            Some("SAMPLES") => {
                let b: SampleBatch = serde_json::from_value(v).unwrap();
                assert!(
                    b.n <= gyrolat_proto::MAX_SAMPLES_PER_LINE,
                    "{} samples",
                    b.n
                );
                self.lost = b.lost;
                self.samples.extend(b.samples().expect("a whole line"));
            }
            Some("LATITUDE") => self.reports.push((Instant::now(), v)),
            _ => {}
        }
        true
    }

    /// Reads until `enough`, within `timeout`.
    fn until(&mut self, c: &mut Client, timeout: Duration, enough: impl Fn(&Stream) -> bool) {
        let deadline = Instant::now() + timeout;
        while !enough(self) {
            assert!(
                Instant::now() < deadline && self.read(c),
                "not enough within {timeout:?}: {} samples, {} infos",
                self.samples.len(),
                self.infos.len()
            );
        }
    }
}

/// A client that has asked for `request` and had its `ACK`.
fn sample_reader(d: &Daemon, request: &str) -> Client {
    let mut c = d.client();
    c.until(Duration::from_secs(5), |v| v["class"] == "VERSION");
    c.send(request);
    c.until(Duration::from_secs(5), |v| v["class"] == "ACK");
    c
}

/// Writes `frames` to the pty `per_tick` at a time, paced at `rate_hz` frames per second.
fn feed_paced(mut pty: Pty, frames: Vec<Vec<u8>>, rate_hz: f64, per_tick: usize) -> Pty {
    let start = Instant::now();
    for (k, chunk) in frames.chunks(per_tick).enumerate() {
        let due = start + Duration::from_secs_f64((k * per_tick) as f64 / rate_hz);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        pty.write(&chunk.concat());
    }
    pty
}

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64
}

/// Every sample in order, as the estimator took it, with times that are the device's spacing
/// on the system clock, across the wrap of Format B's 32-bit µs timestamp.
#[test]
fn kvh_samples_at_1_khz_come_every_one_as_the_estimator_takes_them_across_a_clock_wrap() {
    const RATE: f64 = 1000.0;
    // The timestamp wraps at 2^32 µs = 4294.967296 s: 2 s into the 5 s.
    let wrap_s = f64::from(u32::MAX) * 1e-6;
    let samples = still(RATE, 5.0, wrap_s - 2.0);
    let frames = frames(&samples, RATE, KvhFormat::B);
    let config = kvh_config(RATE, CALIBRATION);
    let dir = tempfile::tempdir().unwrap();
    let expected = fed(&frames, RATE, &config, dir.path());
    assert_eq!(expected.len(), samples.len());
    let pty = Pty::open(&dir.path().join("imu"));
    let d = Daemon::start_in(dir, &config, &[]);
    let mut c = sample_reader(&d, r#"{"cmd":"samples"}"#);
    let t_start = now_ns();
    let writer = std::thread::spawn(move || feed_paced(pty, frames, RATE, 10));
    let mut got = Stream::default();
    got.until(&mut c, Duration::from_secs(20), |s| {
        s.samples.len() >= expected.len()
    });
    let _pty = writer.join().unwrap();
    let t_end = now_ns();

    // What the stream says of itself, before its first line.
    assert_eq!(got.infos.len(), 1, "{:?}", got.infos);
    let info = &got.infos[0];
    assert_eq!(
        (info.device.as_str(), info.decimate, info.session),
        ("kvh1750", 1, 1)
    );
    assert!(
        (info.device_rate_hz - RATE).abs() < 1e-6,
        "{}",
        info.device_rate_hz
    );
    let arw = 0.002_f64.to_radians() / 60.0; // 0.002 °/√h in rad/√s
    assert!((info.noise.gyro_density_rad_s_rt_hz - arw).abs() < 1e-15);
    assert!((info.noise.gyro_sigma_rad_s - arw * RATE.sqrt()).abs() < 1e-12);
    assert!((info.noise.accel_density_m_s2_rt_hz - 0.01 / 60.0).abs() < 1e-15);
    assert_eq!(got.lost, 0);

    // Every sample, in order, from the daemon's first: the values the estimator took.
    assert_eq!(got.samples.len(), expected.len());
    for (k, (s, e)) in got.samples.iter().zip(&expected).enumerate() {
        assert_eq!(s.seq, k as u64);
        assert_eq!(s.invalid, 0);
        for i in 0..3 {
            assert_eq!(s.gyro[i], e.gyro[i] as f32 as f64, "sample {k} gyro {i}");
            assert_eq!(s.accel[i], e.accel[i] as f32 as f64, "sample {k} accel {i}");
        }
        assert!(
            (s.device_s - e.time_s).abs() < 1e-9,
            "{} vs {}",
            s.device_s,
            e.time_s
        );
    }
    assert!(got.samples.last().unwrap().device_s > wrap_s + 2.9);
    // The device's 1 ms across the wrap, and the system-clock times with it: increasing, within
    // 5 ms of the device clock's spacing, and within the run.
    for w in got.samples.windows(2) {
        let device_ns = ((w[1].device_s - w[0].device_s) * 1e9).round() as i64;
        assert!(
            (device_ns - 1_000_000).abs() <= 1_000,
            "device step {device_ns} ns"
        );
        let step = w[1].time_ns - w[0].time_ns;
        assert!(
            step > 0 && (step - device_ns).abs() <= 5_000_000,
            "time step {step} ns"
        );
    }
    let (first, last) = (got.samples[0].time_ns, got.samples.last().unwrap().time_ns);
    assert!(
        first >= t_start - 100_000_000 && last <= t_end,
        "{first} {last} in {t_start} {t_end}"
    );
}

/// The simulator's samples at 200 Hz, and the same stream thinned: every tenth sample as it is,
/// and the mean of each ten.
#[test]
fn simulator_samples_and_their_decimations() {
    let config = common::sim_config(50.45, "")
        .replace("speed = 10.0", "speed = 1.0")
        .replace("rate_hz = 100.0", "rate_hz = 200.0");
    let d = Daemon::start(&config);
    let mut all = sample_reader(&d, r#"{"cmd":"samples"}"#);
    let mut pick = sample_reader(&d, r#"{"cmd":"samples","decimate":10}"#);
    let mut mean = sample_reader(&d, r#"{"cmd":"samples","decimate":10,"mode":"mean"}"#);
    let (mut a, mut p, mut m) = (Stream::default(), Stream::default(), Stream::default());
    a.until(&mut all, Duration::from_secs(10), |s| {
        s.samples.len() >= 600
    });
    let end = a.samples.last().unwrap().seq;
    p.until(&mut pick, Duration::from_secs(5), |s| {
        s.samples.last().is_some_and(|x| x.seq >= end - 10)
    });
    m.until(&mut mean, Duration::from_secs(5), |s| {
        s.samples.last().is_some_and(|x| x.seq >= end - 10)
    });

    // Every sample in order, the simulator's as the daemon runs it (no calibration).
    let cfg =
        gyrolat::config::Config::parse(&config.replace("{dir}", "/x"), Path::new("/x")).unwrap();
    let gyrolat::config::SourceConfig::Simulator(sim) = &cfg.source else {
        panic!("a simulator")
    };
    let [roll, pitch, heading] = sim.attitude_deg;
    let mut scenario = Scenario::still(sim.latitude_deg, roll, pitch, heading);
    scenario.height_m = sim.height_m;
    let expected: Vec<Sample> = Simulator::new(sim.imu(), scenario, sim.rate_hz, sim.seed)
        .take(end as usize + 1)
        .collect();
    for s in &a.samples {
        let e = &expected[s.seq as usize];
        let wire = |v: &nalgebra::Vector3<f64>| [0, 1, 2].map(|i| v[i] as f32 as f64);
        assert_eq!(
            (s.gyro, s.accel),
            (wire(&e.gyro), wire(&e.accel)),
            "seq {}",
            s.seq
        );
        assert!((s.device_s - e.time_s).abs() < 1e-9);
    }
    for w in a.samples.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1);
        let device_ns = ((w[1].device_s - w[0].device_s) * 1e9).round() as i64;
        assert_eq!(device_ns, 5_000_000);
        let step = w[1].time_ns - w[0].time_ns;
        assert!(
            step > 0 && (step - device_ns).abs() <= 5_000_000,
            "time step {step} ns"
        );
    }
    let by_seq: std::collections::HashMap<u64, &ImuSample> =
        a.samples.iter().map(|s| (s.seq, s)).collect();
    // Pick: the samples whose seq % 10 == 9, as they are.
    let (pi, mi) = (&p.infos[0], &m.infos[0]);
    assert_eq!((pi.decimate, pi.rate_hz, mi.rate_hz), (10, 20.0, 20.0));
    let ratio = pi.noise.gyro_sigma_rad_s / mi.noise.gyro_sigma_rad_s;
    assert!((ratio - 10f64.sqrt()).abs() < 1e-12, "{ratio}");
    let mut compared = 0;
    for s in &p.samples {
        assert_eq!(s.seq % 10, 9);
        if let Some(x) = by_seq.get(&s.seq) {
            // The device time is the line's first plus steps: the same within its rounding.
            assert!((s.device_s - x.device_s).abs() < 1e-9);
            assert_eq!(
                ImuSample {
                    device_s: x.device_s,
                    ..*s
                },
                **x
            );
            compared += 1;
        }
    }
    assert!(compared >= 50, "{compared}");
    for w in p.samples.windows(2).chain(m.samples.windows(2)) {
        assert_eq!(w[1].seq, w[0].seq + 10);
    }
    // Mean: each the mean of its ten, with the last one's seq and times.
    let mut compared = 0;
    for s in &m.samples {
        assert_eq!(s.seq % 10, 9);
        let group: Option<Vec<&ImuSample>> = (s.seq - 9..=s.seq)
            .map(|q| by_seq.get(&q).copied())
            .collect();
        let Some(group) = group else { continue };
        assert_eq!(s.time_ns, group[9].time_ns);
        assert!((s.device_s - group[9].device_s).abs() < 1e-9);
        for i in 0..3 {
            let g = group.iter().map(|x| x.gyro[i]).sum::<f64>() / 10.0;
            let f = group.iter().map(|x| x.accel[i]).sum::<f64>() / 10.0;
            assert!(
                (s.gyro[i] - g).abs() <= 1e-6 * g.abs(),
                "{} vs {g}",
                s.gyro[i]
            );
            assert!(
                (s.accel[i] - f).abs() <= 1e-6 * f.abs().max(1e-3),
                "{} vs {f}",
                s.accel[i]
            );
        }
        compared += 1;
    }
    assert!(compared >= 50, "{compared}");
}

/// A sample reader that stops reading for 10 s at 5 kHz loses the oldest samples, is told how
/// many when it reads again, and slows nobody: another client's reports keep their interval,
/// and the daemon's memory stays where it was.
#[test]
fn a_stalled_sample_reader_at_5_khz_loses_samples_and_slows_nobody() {
    const RATE: f64 = 5000.0;
    const INTERVAL_S: f64 = 0.5;
    let samples = still(RATE, 16.0, 0.0);
    let frames = frames(&samples, RATE, KvhFormat::A);
    let publish =
        format!("[publish]\ninterval_s = {INTERVAL_S}\nsocket = \"{{dir}}/gyrolat.sock\"");
    let config = kvh_config(RATE, &publish);
    let dir = tempfile::tempdir().unwrap();
    let pty = Pty::open(&dir.path().join("imu"));
    let d = Daemon::start_in(dir, &config, &[]);
    let mut stalled = sample_reader(&d, r#"{"cmd":"samples"}"#);
    let mut watcher = d.client();
    let writer = std::thread::spawn(move || feed_paced(pty, frames, RATE, 50));
    let reports = std::thread::spawn(move || {
        let mut s = Stream::default();
        let end = Instant::now() + Duration::from_secs(14);
        while Instant::now() < end && s.read(&mut watcher) {}
        s.reports
    });
    let mut got = Stream::default();
    got.until(&mut stalled, Duration::from_secs(5), |s| {
        s.samples.len() >= 10_000
    });
    let rss_before = d.rss_kb();
    // Ten seconds without a read; the daemon's memory looked at each second.
    let mut rss_most = 0;
    for _ in 0..10 {
        std::thread::sleep(Duration::from_secs(1));
        rss_most = rss_most.max(d.rss_kb());
    }
    let stalled_at = got.samples.len();
    got.until(&mut stalled, Duration::from_secs(10), |s| {
        s.lost > 0 && s.samples.len() > stalled_at + 5_000
    });
    let reports = reports.join().unwrap();
    let _pty = writer.join().unwrap();

    // Lost, counted, and told: every gap in seq is the reader's loss (the device lost nothing).
    let gaps: u64 = got
        .samples
        .windows(2)
        .map(|w| w[1].seq - w[0].seq - 1)
        .sum();
    assert!(got.lost >= 20_000, "lost {}", got.lost);
    assert_eq!(gaps, got.lost, "gaps in seq against what the daemon said");
    assert!(got.samples.windows(2).all(|w| w[1].seq > w[0].seq));
    let log = d.log_text();
    assert_eq!(log.matches("a sample reader is behind").count(), 1, "{log}");
    // Nobody else waited: the reports came every interval, and the stalled reader's too.
    assert!(reports.len() >= 20, "{} reports", reports.len());
    let most = (reports.windows(2)).map(|w| w[1].0 - w[0].0).max().unwrap();
    assert!(
        most.as_secs_f64() <= 1.5 * INTERVAL_S,
        "a gap of {most:?} between reports"
    );
    assert!(
        got.reports.len() >= 20,
        "the stalled reader's reports: {}",
        got.reports.len()
    );
    eprintln!(
        "stalled 10 s at 5 kHz: lost {}, RSS {rss_before} → {rss_most} kB, largest report gap {most:?}",
        got.lost
    );
    assert!(
        rss_most <= rss_before + 2048,
        "RSS {rss_before} kB before the stall, {rss_most} kB during it"
    );
}
