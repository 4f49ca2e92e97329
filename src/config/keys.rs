//! The numbers of the config (all but `[calibration]`'s vectors and matrices, and the protocol
//! sections', which the core's settings check), each once: its dotted key, default, bounds,
//! unit and meaning, INTERFACE.md §2's row in code; every other key is `words.rs`'s, and the
//! two tables are every key of the file. Which source kinds read a `[source]` key is
//! `source.rs`'s; a `[source]` default here is the simulator's.
//! The raw tables' defaults (`raw.rs`), the bound checks (`mod.rs`) and the comments of the
//! printed effective config read it; `tests.rs` holds INTERFACE.md §2's rows and the raw
//! tables' keys to both tables, both ways.
//!
//! The estimator's defaults are the core's, `EstimatorConfig::default()`, brought back to the
//! file's units: they are written once, there.

use super::check::{Invalid, show, within};
use super::words::WORDS;
use crate::estimator::EstimatorConfig;
use crate::physics;
use std::sync::LazyLock;
use std::time::Duration;

/// A day, seconds.
const DAY_S: f64 = 86_400.0;
/// A week, seconds: the longest `window_s` or `min_duration_s`.
pub(super) const WEEK_S: f64 = 7.0 * DAY_S;
/// "Greater than 0", as a lower bound ([`within`]'s convention).
const ABOVE_0: f64 = f64::MIN_POSITIVE;
/// No bound ([`within`]: a range of infinite ends is any finite number).
const NONE: f64 = f64::INFINITY;
/// What a period the daemon waits for may be (`interval_s`, `stale_s`, `summary_s`): a
/// millisecond to a day.
const PERIOD_S: (f64, f64) = (0.001, DAY_S);

/// One number of the file.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Number {
    /// The dotted key, `averaging.window_s`.
    pub key: &'static str,
    /// Its value when the file does not write it.
    pub default: f64,
    /// The values it may take, both ends included ([`within`]'s conventions: a low end of
    /// `f64::MIN_POSITIVE` is "greater than 0").
    pub range: (f64, f64),
    /// What it counts.
    pub unit: &'static str,
    /// What it means, in a few words.
    pub help: &'static str,
}

impl Number {
    /// `v`, if it is within the range; the refusal names the key, the range and the unit.
    pub(super) fn check(&self, v: f64) -> Result<f64, Invalid> {
        within(self.key, v, self.range, self.unit)
    }

    /// The range as INTERFACE.md §2 writes it: `0.001 … 86400`, `> 0 … 90`, `≥ 0`, `finite`.
    fn range_text(&self) -> String {
        match self.range {
            (lo, NONE) if lo == -NONE => "finite".to_owned(),
            (lo, NONE) => format!("≥ {}", show(lo)),
            (ABOVE_0, hi) => format!("> 0 … {}", show(hi)),
            (lo, hi) => format!("{} … {}", show(lo), show(hi)),
        }
    }

    /// `v`, or the default where the file does not write it, checked.
    pub(super) fn or_default(&self, v: Option<f64>) -> Result<f64, Invalid> {
        self.check(v.unwrap_or(self.default))
    }

    /// `v` seconds, checked, as the [`Duration`] the daemon waits for: the one place a period
    /// becomes one, so that nothing later builds it from an unchecked number.
    pub(super) fn seconds(&self, v: f64) -> Result<Duration, Invalid> {
        self.check(v).map(Duration::from_secs_f64)
    }
}

/// The table: one field a key, a table of fields for each of the file's larger tables.
#[derive(Debug)]
pub(crate) struct Numbers {
    pub source: Source,
    pub averaging: Averaging,
    pub target_sigma_deg: Number,
    pub sensor: Sensor,
    pub checks: Checks,
    pub publish_interval_s: Number,
    pub summary_s: Number,
    pub max_mib: Number,
    pub resume_s: Number,
    pub nmea_interval_s: Number,
    pub metrics_interval_s: Number,
}

/// `[source]`'s numbers.
#[derive(Debug)]
pub(crate) struct Source {
    pub speed: Number,
    pub latitude_deg: Number,
    pub roll_deg: Number,
    pub pitch_deg: Number,
    pub heading_deg: Number,
    pub rate_hz: Number,
    pub gyro_turn_on_bias_deg_h: Number,
    pub accel_turn_on_bias_m_s2: Number,
}

/// `[averaging]`'s numbers.
#[derive(Debug)]
pub(crate) struct Averaging {
    pub window_s: Number,
    pub block_s: Number,
    pub min_duration_s: Number,
    pub max_move_s: Number,
}

/// `[sensor]`'s numbers.
#[derive(Debug)]
pub(crate) struct Sensor {
    pub gyro_arw_deg_rt_h: Number,
    pub gyro_bias_instability_deg_h: Number,
    pub accel_vrw_m_s_rt_h: Number,
    pub accel_bias_instability_m_s2: Number,
    pub gyro_turn_on_bias_deg_h: Number,
    pub accel_turn_on_bias_m_s2: Number,
}

/// `[checks]`' numbers.
#[derive(Debug)]
pub(crate) struct Checks {
    pub earth_rate_tolerance_deg_h: Number,
    pub gravity_tolerance_m_s2: Number,
    pub height_m: Number,
    pub settle_s: Number,
    pub motion_deg: Number,
    pub motion_m_s2: Number,
    pub stale_s: Number,
}

/// The table, built once (the estimator's defaults are computed from the core's).
pub(crate) static NUMBERS: LazyLock<Numbers> = LazyLock::new(Numbers::new);

/// An SI default back in the file's unit, rounded to 12 significant digits: below any figure a
/// datasheet or a default writes, so that the conversion's last bit (0.05 °/h coming back as
/// 0.05000000000000001) does not show in the effective config.
fn file_unit(x: f64) -> f64 {
    format!("{x:.11e}").parse().unwrap_or(x)
}

/// A number of the table.
fn n(
    key: &'static str,
    default: f64,
    range: (f64, f64),
    unit: &'static str,
    help: &'static str,
) -> Number {
    Number {
        key,
        default,
        range,
        unit,
        help,
    }
}

/// Degrees, from the core's radians.
fn deg(rad: f64) -> f64 {
    file_unit(rad.to_degrees())
}

/// °/h, from the core's rad/s.
fn deg_h(rad_s: f64) -> f64 {
    file_unit(physics::rad_s_to_deg_h(rad_s))
}

impl Source {
    fn new() -> Source {
        let attitude = |key| n(key, 0.0, (-NONE, NONE), "°", "the simulated IMU's attitude");
        Source {
            speed: n(
                "source.speed",
                1.0,
                // A thousandth of the recorded pace to a million times it, so that pacing a
                // capture of any length stays a representable wait (and 0: as fast as possible).
                (0.001, 1e6),
                "×",
                "times the recorded pace, or simulated seconds per second; 0 = as fast as possible",
            ),
            latitude_deg: n(
                "source.latitude_deg",
                // Kyiv, the paper's site.
                50.45,
                (-90.0, 90.0),
                "°",
                "the simulated site's latitude",
            ),
            roll_deg: attitude("source.roll_deg"),
            pitch_deg: attitude("source.pitch_deg"),
            heading_deg: attitude("source.heading_deg"),
            rate_hz: n(
                "source.rate_hz",
                1000.0,
                (ABOVE_0, crate::frame::MAX_RATE_HZ),
                "Hz",
                "the simulator's samples per second; through a DBC, the IMU message rate",
            ),
            gyro_turn_on_bias_deg_h: n(
                "source.gyro_turn_on_bias_deg_h",
                0.0,
                (0.0, NONE),
                "°/h",
                "the simulated IMU's power-up gyro bias, 1-sigma per axis",
            ),
            accel_turn_on_bias_m_s2: n(
                "source.accel_turn_on_bias_m_s2",
                0.0,
                (0.0, NONE),
                "m/s²",
                "the simulated IMU's power-up accelerometer bias, 1-sigma per axis",
            ),
        }
    }
}

impl Averaging {
    fn new(e: &EstimatorConfig) -> Averaging {
        Averaging {
            window_s: n(
                "averaging.window_s",
                e.window_s,
                (0.0, WEEK_S),
                "s",
                "the sliding window; 0 = everything since the last reset",
            ),
            block_s: n(
                "averaging.block_s",
                e.block_s,
                (0.001, 3600.0),
                "s",
                "the block length of the noise estimate",
            ),
            min_duration_s: n(
                "averaging.min_duration_s",
                e.min_duration_s,
                (0.0, WEEK_S),
                "s",
                "never converged before this much still data",
            ),
            max_move_s: n(
                "averaging.max_move_s",
                e.max_move_s,
                (ABOVE_0, DAY_S),
                "s",
                "a longer move starts afresh",
            ),
        }
    }
}

impl Sensor {
    fn new(e: &EstimatorConfig) -> Sensor {
        Sensor {
            gyro_arw_deg_rt_h: n(
                "sensor.gyro_arw_deg_rt_h",
                file_unit((e.gyro_arw * 60.0).to_degrees()),
                (0.0, 100.0),
                "°/√h",
                "gyro angle random walk",
            ),
            gyro_bias_instability_deg_h: n(
                "sensor.gyro_bias_instability_deg_h",
                deg_h(e.gyro_bias_instability),
                (0.0, 3600.0),
                "°/h",
                "gyro bias instability",
            ),
            accel_vrw_m_s_rt_h: n(
                "sensor.accel_vrw_m_s_rt_h",
                file_unit(e.accel_vrw * 60.0),
                (0.0, 100.0),
                "m/s/√h",
                "accelerometer velocity random walk",
            ),
            accel_bias_instability_m_s2: n(
                "sensor.accel_bias_instability_m_s2",
                e.accel_bias_instability,
                (0.0, 10.0),
                "m/s²",
                "accelerometer bias instability",
            ),
            gyro_turn_on_bias_deg_h: n(
                "sensor.gyro_turn_on_bias_deg_h",
                deg_h(e.gyro_turn_on_bias),
                (0.0, 3600.0),
                "°/h",
                "gyro bias repeatability between power-ups, 1-sigma per axis",
            ),
            accel_turn_on_bias_m_s2: n(
                "sensor.accel_turn_on_bias_m_s2",
                e.accel_turn_on_bias,
                (0.0, 10.0),
                "m/s²",
                "accelerometer bias repeatability between power-ups, 1-sigma per axis",
            ),
        }
    }
}

impl Checks {
    fn new(e: &EstimatorConfig) -> Checks {
        Checks {
            earth_rate_tolerance_deg_h: n(
                "checks.earth_rate_tolerance_deg_h",
                deg_h(e.earth_rate_tolerance),
                (ABOVE_0, 3600.0),
                "°/h",
                "the mean rate's norm against the Earth rate",
            ),
            gravity_tolerance_m_s2: n(
                "checks.gravity_tolerance_m_s2",
                e.gravity_tolerance,
                (ABOVE_0, 10.0),
                "m/s²",
                "the mean specific force's norm against normal gravity",
            ),
            height_m: n(
                "checks.height_m",
                e.height_m,
                // From below the Dead Sea shore to well above any mountain.
                (-1_000.0, 20_000.0),
                "m",
                "the height for normal gravity",
            ),
            settle_s: n(
                "checks.settle_s",
                e.settle_s,
                (0.0, DAY_S),
                "s",
                "still time after motion before averaging restarts",
            ),
            motion_deg: n(
                "checks.motion_deg",
                deg(e.motion_angle),
                (ABOVE_0, 180.0),
                "°",
                "an attitude change this large within 10 s is motion",
            ),
            motion_m_s2: n(
                "checks.motion_m_s2",
                e.motion_accel,
                (ABOVE_0, 100.0),
                "m/s²",
                "a change of mean specific force this large is motion",
            ),
            stale_s: n(
                "checks.stale_s",
                1.0,
                PERIOD_S,
                "s",
                "no valid frame for this long is no_data, stale",
            ),
        }
    }
}

impl Numbers {
    fn new() -> Numbers {
        let e = EstimatorConfig::default();
        Numbers {
            source: Source::new(),
            averaging: Averaging::new(&e),
            sensor: Sensor::new(&e),
            checks: Checks::new(&e),
            target_sigma_deg: n(
                "convergence.target_sigma_deg",
                deg(e.target_sigma),
                (ABOVE_0, 90.0),
                "°",
                "converged at this 1-sigma",
            ),
            publish_interval_s: n(
                "publish.interval_s",
                1.0,
                PERIOD_S,
                "s",
                "time between LATITUDE reports",
            ),
            summary_s: n(
                "log.summary_s",
                60.0,
                PERIOD_S,
                "s",
                "a one-line summary in the log this often; 0 = none",
            ),
            max_mib: n(
                "record.max_mib",
                // At 5 kHz of KVH, 180 kB/s: about 25 minutes.
                256.0,
                (1.0, 1_048_576.0),
                "MiB",
                "the recordings kept at most",
            ),
            resume_s: n(
                "state.resume_s",
                // A restart, an upgrade, a watchdog's kill goes on; an older state is only shown.
                120.0,
                (0.0, DAY_S),
                "s",
                "a state at most this old goes on",
            ),
            nmea_interval_s: n(
                "nmea.interval_s",
                1.0,
                PERIOD_S,
                "s",
                "time between the sentences",
            ),
            metrics_interval_s: n(
                "metrics.interval_s",
                // node_exporter's own scrapes are commonly 15 s apart.
                10.0,
                PERIOD_S,
                "s",
                "time between writes of the textfile",
            ),
        }
    }

    /// Every number, in INTERFACE.md §2's order.
    pub(crate) fn all(&self) -> [&Number; 32] {
        let (so, a, se, ch) = (&self.source, &self.averaging, &self.sensor, &self.checks);
        [
            &so.speed,
            &so.latitude_deg,
            &so.roll_deg,
            &so.pitch_deg,
            &so.heading_deg,
            &so.rate_hz,
            &so.gyro_turn_on_bias_deg_h,
            &so.accel_turn_on_bias_m_s2,
            &a.window_s,
            &a.block_s,
            &a.min_duration_s,
            &a.max_move_s,
            &self.target_sigma_deg,
            &se.gyro_arw_deg_rt_h,
            &se.gyro_bias_instability_deg_h,
            &se.accel_vrw_m_s_rt_h,
            &se.accel_bias_instability_m_s2,
            &se.gyro_turn_on_bias_deg_h,
            &se.accel_turn_on_bias_m_s2,
            &ch.earth_rate_tolerance_deg_h,
            &ch.gravity_tolerance_m_s2,
            &ch.height_m,
            &ch.settle_s,
            &ch.motion_deg,
            &ch.motion_m_s2,
            &ch.stale_s,
            &self.publish_interval_s,
            &self.summary_s,
            &self.max_mib,
            &self.resume_s,
            &self.nmea_interval_s,
            &self.metrics_interval_s,
        ]
    }

    /// The number at `dotted`, if it is one of the table's.
    pub(crate) fn get(&self, dotted: &str) -> Option<&Number> {
        self.all().into_iter().find(|n| n.key == dotted)
    }

    /// `toml`, a config as `toml` writes one, with each key followed by a comment saying what it
    /// is: a number's unit and range, another key's type and what it may be ([`WORDS`]); what
    /// `gyrolatd --check-config` shows.
    pub(super) fn annotate(&self, toml: &str) -> String {
        let mut table = String::new();
        let mut out = String::with_capacity(toml.len() * 2);
        for line in toml.lines() {
            out += line;
            if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                table = name.to_owned();
            } else if let Some((key, _)) = line.split_once(" = ") {
                let dotted = format!("{table}.{key}");
                if let Some(n) = self.get(&dotted) {
                    out += &format!("  # {}; {}, {}", n.help, n.unit, n.range_text());
                } else if let Some(w) = WORDS.get(&dotted) {
                    out += &format!("  # {}; {}, {}", w.help, w.ty.doc(), w.values);
                }
            }
            out.push('\n');
        }
        out
    }
}
