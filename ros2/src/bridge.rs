//! The node and its loop: the daemon's sample stream in, `imu/data_raw` for every sample of it
//! and `imu/data` and `gyrolat/latitude` for every report out.

use crate::config::Config;
use crate::diag::{self, Link};
use crate::msg::{
    DiagnosticArray, Header, Imu, Latitude, NO_ORIENTATION, NO_ROTATION, Time, Vector3, diagonal,
};
use crate::orient;
use gyrolat_client::{Cadence, Error, ImuSample, Report, Samples, SamplesInfo, Subscriber};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, Publisher, QosProfile,
};
use std::time::Duration;
use tokio_util::sync::CancellationToken;

/// The longest wait between two attempts to reach the daemon: the bridge publishes again
/// within this (and the daemon's first sample) of the daemon's return.
pub const RECONNECT_MOST: Duration = Duration::from_secs(1);

/// The DDS side: the node and its writers. Dropping it leaves the graph (the node's spinner,
/// on its own thread, ends with it).
pub struct Dds {
    raw: Publisher<Imu>,
    data: Publisher<Imu>,
    latitude: Publisher<Latitude>,
    diagnostics: Publisher<DiagnosticArray>,
    _node: ros2_client::Node,
}

/// `ROS_DOMAIN_ID`, as ROS 2 reads it: unset or empty is 0; ROS 2 allows 0 to 232 on Linux.
pub fn domain_id() -> Result<u16, String> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => v
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or_else(|| format!("ROS_DOMAIN_ID={v:?} is not a domain (0 to 232)")),
    }
}

/// A topic's name under `namespace` (absolute, `/` for the root): `imu/data_raw` under
/// `/robot1` is `/robot1/imu/data_raw`. Built absolute, so that the node's namespace is not
/// put before it a second time.
fn topic(namespace: &str, path: &str) -> Result<Name, String> {
    let (dir, base) = path.rsplit_once('/').unwrap_or(("", path));
    let mut ns = namespace.trim_end_matches('/').to_owned();
    if !dir.is_empty() {
        ns = format!("{ns}/{dir}");
    }
    if ns.is_empty() {
        ns.push('/');
    }
    Name::new(&ns, base).map_err(|e| format!("{ns}/{base}: {e:?}"))
}

/// A writer of `M` on the topic `name`, of type `kind`, with `qos`.
fn writer<M: serde::Serialize>(
    node: &mut ros2_client::Node,
    name: Name,
    kind: MessageTypeName,
    qos: &QosProfile,
) -> Result<Publisher<M>, String> {
    let path = name.to_string();
    let t = node
        .create_topic(&name, kind, qos)
        .map_err(|e| format!("{path}: {e:?}"))?;
    node.create_publisher(&t, None)
        .map_err(|e| format!("{path}: {e:?}"))
}

impl Dds {
    /// Joins the graph as the config's node, with both writers (README, "QoS").
    pub fn open(config: &Config) -> Result<Dds, String> {
        let domain = domain_id()?;
        let context = Context::with_options(ContextOptions::new().domain_id(domain))
            .map_err(|e| format!("DDS: {e:?}"))?;
        let ns = config.namespace();
        let name = NodeName::new(&ns, &config.ros2.node).map_err(|e| format!("{e:?}"))?;
        let options = NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false);
        let mut node = context
            .new_node(name, options)
            .map_err(|e| format!("DDS node: {e:?}"))?;
        let spinner = node.spinner().map_err(|e| format!("DDS spinner: {e:?}"))?;
        std::thread::Builder::new()
            .name("dds-spinner".into())
            .spawn(move || {
                if let Err(e) = futures::executor::block_on(spinner.spin()) {
                    tracing::error!("the DDS spinner ended: {e:?}");
                }
            })
            .map_err(|e| format!("the DDS spinner's thread: {e}"))?;
        // Reliable, so that a reliable reader is served (a best-effort one is too); a full
        // window refuses the sample at once rather than waiting, so that a reader that stops
        // taking costs it samples and never stalls the bridge; keep-last so that memory is
        // bounded whatever the readers do.
        let raw_qos = QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Fail)
            .durability(Durability::Volatile)
            .history(History::KeepLast {
                depth: config.ros2.raw_depth as usize,
            });
        let data_qos = raw_qos.clone().history(History::KeepLast { depth: 10 });
        let imu = || MessageTypeName::new("sensor_msgs", "Imu");
        let raw = writer(&mut node, topic(&ns, "imu/data_raw")?, imu(), &raw_qos)?;
        let data = writer(&mut node, topic(&ns, "imu/data")?, imu(), &data_qos)?;
        // Transient local, the last one kept: a node that starts later gets the latest report
        // at once.
        let latitude_qos = raw_qos
            .clone()
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 });
        let latitude = writer(
            &mut node,
            topic(&ns, "gyrolat/latitude")?,
            MessageTypeName::new("gyrolat_msgs", "Latitude"),
            &latitude_qos,
        )?;
        // Absolute, where diagnostic aggregators look, whatever the namespace; QoS as
        // diagnostic_updater's (reliable, volatile, keep last 10).
        let diagnostics = writer(
            &mut node,
            topic("/", "diagnostics")?,
            MessageTypeName::new("diagnostic_msgs", "DiagnosticArray"),
            &data_qos,
        )?;
        tracing::info!(
            "node {}/{} on DDS domain {domain}",
            ns.trim_end_matches('/'),
            config.ros2.node
        );
        Ok(Dds {
            raw,
            data,
            latitude,
            diagnostics,
            _node: node,
        })
    }

    /// Publishes the daemon's state on `/diagnostics`, stamped now.
    fn diagnose(&self, name: &str, link: &Link, report: Option<&Report>, lost: u64) {
        let m = DiagnosticArray {
            header: Header {
                stamp: Time::from_unix_ns(now_ns()),
                frame_id: String::new(),
            },
            status: vec![diag::status(name, link, report, lost)],
        };
        if let Err(e) = self.diagnostics.publish(m) {
            tracing::warn!("/diagnostics: {e}");
        }
    }
}

/// The sums of the samples since the last `imu/data`, for its mean rate and force.
#[derive(Default)]
struct Mean {
    n: u32,
    gyro: [f64; 3],
    accel: [f64; 3],
}

impl Mean {
    fn add(&mut self, s: &ImuSample) {
        self.n += 1;
        for k in 0..3 {
            self.gyro[k] += s.gyro[k];
            self.accel[k] += s.accel[k];
        }
    }

    /// The means, and how many samples they are of; the sums start again.
    fn take(&mut self) -> ([f64; 3], [f64; 3], u32) {
        let n = f64::from(self.n.max(1));
        let out = (self.gyro.map(|v| v / n), self.accel.map(|v| v / n), self.n);
        *self = Mean::default();
        out
    }
}

/// `imu/data_raw`'s message for sample `s` of a stream that `info` describes.
pub fn raw_message(s: &ImuSample, info: &SamplesInfo, frame_id: &str) -> Imu {
    let (g, a) = (info.noise.gyro_sigma_rad_s, info.noise.accel_sigma_m_s2);
    Imu {
        header: Header {
            stamp: Time::from_unix_ns(s.time_ns),
            frame_id: frame_id.to_owned(),
        },
        orientation: NO_ROTATION,
        orientation_covariance: NO_ORIENTATION,
        angular_velocity: s.gyro.into(),
        angular_velocity_covariance: diagonal([g * g; 3]),
        linear_acceleration: s.accel.into(),
        linear_acceleration_covariance: diagonal([a * a; 3]),
    }
}

/// The report's `time` (RFC 3339), ns since the Unix epoch: `imu/data`'s stamp, the time of
/// the window its attitude is of.
pub fn report_ns(r: &Report) -> Option<i64> {
    let t = time::OffsetDateTime::parse(&r.time, &time::format_description::well_known::Rfc3339);
    i64::try_from(t.ok()?.unix_timestamp_nanos()).ok()
}

/// `imu/data`'s message for report `r`, stamped `time_ns`, with the mean rate and force of `n`
/// samples of a stream that `info` describes.
pub fn data_message(
    r: &Report,
    (gyro, accel, n): ([f64; 3], [f64; 3], u32),
    time_ns: i64,
    info: &SamplesInfo,
    frame_id: &str,
) -> Imu {
    let e = &r.estimate;
    let (orientation, orientation_covariance) = match (e.roll_deg, e.pitch_deg, e.heading_deg) {
        (Some(roll), Some(pitch), Some(heading)) => {
            let q = orient::quaternion(&orient::imu_to_enu(roll, pitch, heading));
            let cov = match (e.valid_heading_deg(), e.tilt_sigma_deg, e.heading_sigma_deg) {
                (Some(_), Some(t), Some(h)) => orient::covariance(t, h),
                _ => NO_ORIENTATION,
            };
            (q, cov)
        }
        _ => (NO_ROTATION, NO_ORIENTATION),
    };
    let n = f64::from(n.max(1));
    let (g, a) = (info.noise.gyro_sigma_rad_s, info.noise.accel_sigma_m_s2);
    Imu {
        header: Header {
            stamp: Time::from_unix_ns(time_ns),
            frame_id: frame_id.to_owned(),
        },
        orientation,
        orientation_covariance,
        angular_velocity: Vector3::from(gyro),
        angular_velocity_covariance: diagonal([g * g / n; 3]),
        linear_acceleration: Vector3::from(accel),
        linear_acceleration_covariance: diagonal([a * a / n; 3]),
    }
}

/// `gyrolat/latitude`'s message for report `r`, stamped `time_ns`.
pub fn latitude_message(r: &Report, time_ns: i64, frame_id: &str) -> Latitude {
    let e = &r.estimate;
    let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
    Latitude {
        header: Header {
            stamp: Time::from_unix_ns(time_ns),
            frame_id: frame_id.to_owned(),
        },
        status: e.status.as_str().to_owned(),
        latitude_deg: nan(e.lat_deg),
        sigma_deg: nan(e.sigma_deg),
        sigma_floor_deg: nan(e.sigma_floor_deg),
        converged_by: e.converged_by.map_or("", |c| c.as_str()).to_owned(),
        heading_deg: nan(e.heading_deg),
        heading_sigma_deg: nan(e.heading_sigma_deg),
        positions: e.positions,
        advice: r.advice.clone().unwrap_or_default(),
    }
}

/// How often `/diagnostics` is published (REP 107's 1 Hz, as `diagnostic_updater` does).
pub const DIAGNOSTICS_EVERY: Duration = Duration::from_secs(1);

/// Publishes until `shutdown`; `Err` only when the daemon speaks a protocol this bridge cannot
/// read. The daemon may be away at first, and may go and come back: `/diagnostics` says so
/// meanwhile, and the rest is published again once it is back.
pub async fn run(config: &Config, dds: &Dds, shutdown: &CancellationToken) -> Result<(), String> {
    let socket = &config.daemon.socket;
    let mut sub = Subscriber::waiting(socket);
    sub.set_backoff_max(RECONNECT_MOST);
    let r = &config.ros2;
    let name = format!("{}: latitude", r.node);
    let mut samples = sub.samples_with(r.decimate, r.mode);
    let (mut mean, mut reports) = (Mean::default(), Cadence::default());
    // Whether the daemon has been reached yet, and whether it is away now.
    let (mut reached, mut away, mut refused) = (false, false, 0u64);
    let mut tick = tokio::time::interval(DIAGNOSTICS_EVERY);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let next = tokio::select! {
            _ = shutdown.cancelled() => return Ok(()),
            _ = tick.tick() => None,
            n = samples.next() => Some(n),
        };
        let Some(next) = next else {
            // The tick: the daemon's state on /diagnostics, and a report that came without a
            // sample (a device gone silent) on gyrolat/latitude.
            let new = samples
                .report()
                .is_some_and(|r| reports.note(r, tokio::time::Instant::now()));
            let sub = samples.subscriber();
            let link = if !sub.is_connected() {
                let why = match sub.unreachable() {
                    Some(e) => e.to_string(),
                    None if reached => "the connection was lost".to_owned(),
                    None => "not connected yet".to_owned(),
                };
                if !reached && !away && sub.unreachable().is_some() {
                    tracing::warn!("waiting for gyrolatd: {why}");
                    away = true;
                }
                Link::Unreachable(why)
            } else if let Some(s) = reports.silent(tokio::time::Instant::now()) {
                Link::Silent(s.as_secs_f64())
            } else {
                Link::Up
            };
            dds.diagnose(&name, &link, samples.report(), samples.lost());
            if new {
                publish_report(dds, &samples, &mut mean, &r.frame_id);
            }
            continue;
        };
        let s = match next {
            None => return Err("the daemon speaks another major version of the protocol".into()),
            Some(Ok(s)) => s,
            Some(Err(e @ Error::Incompatible { .. })) => {
                return Err(format!("{}: {e}", socket.display()));
            }
            Some(Err(Error::Disconnected(e))) => {
                if !away {
                    tracing::warn!("gyrolatd went away ({e}); publishing again once it is back");
                    away = true;
                }
                continue;
            }
            Some(Err(e)) => {
                tracing::warn!("gyrolatd: {e}");
                continue;
            }
        };
        if !reached {
            tracing::info!("connected to gyrolatd at {}", socket.display());
            (reached, away) = (true, false);
        } else if away {
            tracing::info!("gyrolatd is back: publishing again");
            away = false;
        }
        let Some(info) = samples.info() else { continue };
        if let Err(e) = dds.raw.publish(raw_message(&s, info, &r.frame_id)) {
            refused += 1;
            if refused.is_power_of_two() {
                tracing::warn!("imu/data_raw: {refused} samples not sent so far ({e})");
            }
        }
        mean.add(&s);
        if samples
            .report()
            .is_some_and(|r| reports.note(r, tokio::time::Instant::now()))
        {
            publish_report(dds, &samples, &mut mean, &r.frame_id);
        }
    }
}

/// `imu/data` (once there are samples to average) and `gyrolat/latitude` for the stream's
/// latest report (a new one: [`Cadence::note`] says so).
fn publish_report(dds: &Dds, samples: &Samples<'_>, mean: &mut Mean, frame_id: &str) {
    let Some(report) = samples.report() else {
        return;
    };
    let at = report_ns(report).unwrap_or_else(now_ns);
    if let Some(info) = samples.info()
        && mean.n > 0
    {
        let m = data_message(report, mean.take(), at, info, frame_id);
        if let Err(e) = dds.data.publish(m) {
            tracing::warn!("imu/data: {e}");
        }
    }
    if let Err(e) = dds.latitude.publish(latitude_message(report, at, frame_id)) {
        tracing::warn!("gyrolat/latitude: {e}");
    }
}

/// The system clock, ns since the Unix epoch: `/diagnostics`' stamp.
fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A topic under the root namespace or another, absolute either way, as DDS names it.
    #[test]
    fn a_topic_is_put_under_the_namespace_once() {
        let node = NodeName::new("/robot1", "gyrolat").unwrap();
        for (ns, path, want) in [
            ("/", "imu/data_raw", "rt/imu/data_raw"),
            ("/robot1", "imu/data_raw", "rt/robot1/imu/data_raw"),
            ("/a/b", "gyrolat/latitude", "rt/a/b/gyrolat/latitude"),
        ] {
            let name = topic(ns, path).unwrap();
            assert_eq!(name.to_dds_name("rt", &node, ""), want);
        }
    }
}
