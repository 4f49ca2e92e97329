//! A DDS reader of ours, for where no other DDS is at hand (the systemd VM has no PyPI): joins
//! the graph on `ROS_DOMAIN_ID` with the bridge's own DDS (ros2-client on RustDDS), reads
//! `imu/data_raw` and `/diagnostics` for SECONDS, and prints one JSON line: how many of each came,
//! `imu/data_raw`'s rate by its stamps, and the last diagnostic status.
//!
//!     cargo run --release -p gyrolat-ros2 --example dds_listen -- 10

use gyrolat_ros2::bridge::domain_id;
use gyrolat_ros2::msg::{DiagnosticArray, Imu};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
};
use std::time::{Duration, Instant};

fn main() -> Result<(), String> {
    let seconds: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .ok_or("usage: dds_listen SECONDS")?;
    let context = Context::with_options(ContextOptions::new().domain_id(domain_id()?))
        .map_err(|e| format!("DDS: {e:?}"))?;
    let options = NodeOptions::new()
        .enable_rosout(false)
        .start_parameter_services(false);
    let mut node = context
        .new_node(NodeName::new("/", "dds_listen").unwrap(), options)
        .map_err(|e| format!("{e:?}"))?;
    let spinner = node.spinner().map_err(|e| format!("{e:?}"))?;
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
    let qos = |depth| {
        QosProfile::subscription_default()
            // (WhenFull is the writer's side: nothing to a reader.)
            .reliability_reliable(WhenFull::Fail)
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth })
    };
    let raw_topic = node
        .create_topic(
            &Name::new("/imu", "data_raw").unwrap(),
            MessageTypeName::new("sensor_msgs", "Imu"),
            &qos(1000),
        )
        .map_err(|e| format!("{e:?}"))?;
    let raw = node
        .create_subscription::<Imu>(&raw_topic, None)
        .map_err(|e| format!("{e:?}"))?;
    let diag_topic = node
        .create_topic(
            &Name::new("/", "diagnostics").unwrap(),
            MessageTypeName::new("diagnostic_msgs", "DiagnosticArray"),
            &qos(10),
        )
        .map_err(|e| format!("{e:?}"))?;
    let diagnostics = node
        .create_subscription::<DiagnosticArray>(&diag_topic, None)
        .map_err(|e| format!("{e:?}"))?;
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let (mut n_raw, mut n_diag) = (0u64, 0u64);
    let (mut first, mut last) = (None, None);
    let mut status = None;
    while Instant::now() < end {
        let mut idle = true;
        while let Ok(Some((m, _))) = raw.take() {
            let t =
                i64::from(m.header.stamp.sec) * 1_000_000_000 + i64::from(m.header.stamp.nanosec);
            first.get_or_insert(t);
            last = Some(t);
            n_raw += 1;
            idle = false;
        }
        while let Ok(Some((m, _))) = diagnostics.take() {
            n_diag += 1;
            status = m.status.into_iter().next();
            idle = false;
        }
        if idle {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let rate = match (first, last) {
        (Some(a), Some(b)) if b > a => (n_raw - 1) as f64 / ((b - a) as f64 / 1e9),
        _ => 0.0,
    };
    let line = serde_json::json!({
        "imu_data_raw": n_raw,
        "rate_hz": rate,
        "diagnostics": n_diag,
        "level": status.as_ref().map(|s| s.level),
        "message": status.as_ref().map(|s| s.message.clone()),
        "hardware_id": status.as_ref().map(|s| s.hardware_id.clone()),
    });
    println!("{line}");
    Ok(())
}
