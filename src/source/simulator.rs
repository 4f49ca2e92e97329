//! The simulator source: the IMU model ([`crate::sim`]) at `speed` × real time, or as fast as
//! the daemon takes it (speed 0).

use super::event::{BATCH, Sink, SourceEvent};
use crate::Record;
use crate::config::SimulatorConfig;
use crate::frame::{DeviceHealth, DeviceKind, FrameCounts};
use crate::sim::{Scenario, Simulator};
use std::time::Duration;
use tokio::time::Instant;

/// How often the paced simulator wakes up to produce the samples that are due.
const TICK: Duration = Duration::from_millis(20);

/// Runs the simulator until cancelled.
pub(crate) async fn run(cfg: &SimulatorConfig, sink: Sink) {
    let [roll, pitch, heading] = cfg.attitude_deg;
    let mut scenario = Scenario::still(cfg.latitude_deg, roll, pitch, heading);
    scenario.height_m = cfg.height_m;
    let mut sim = Simulator::new(cfg.imu(), scenario, cfg.rate_hz, cfg.seed);
    let what = format!(
        "simulated {} IMU at {}° ({} Hz, speed {})",
        cfg.grade.as_str(),
        cfg.latitude_deg,
        cfg.rate_hz,
        cfg.speed
    );
    if !sink.send(SourceEvent::Opened(what)).await {
        return;
    }
    let mut counts = FrameCounts::default();
    let mut health = DeviceHealth::new(DeviceKind::Simulator);
    let start = Instant::now();
    let mut sent: u64 = 0;
    loop {
        let due = if cfg.speed > 0.0 {
            (start.elapsed().as_secs_f64() * cfg.speed * cfg.rate_hz) as u64
        } else {
            sent + BATCH as u64
        };
        while sent < due {
            let n = (due - sent).min(BATCH as u64) as usize;
            let batch: Vec<Record> = (0..n)
                .map(|_| {
                    let s = sim.next_sample();
                    health.observe(&s.status, s.time_s);
                    Record::Sample(s)
                })
                .collect();
            sent += n as u64;
            counts.good += n as u64;
            if !sink.send(SourceEvent::Records(batch, counts, health)).await {
                return;
            }
        }
        if cfg.speed > 0.0 && !sink.sleep_until(Instant::now() + TICK).await {
            return;
        }
    }
}
