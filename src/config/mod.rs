//! The daemon's config (INTERFACE.md §2): TOML parsed into a raw struct (`raw.rs`: the file as
//! written, `deny_unknown_fields` everywhere), then converted into a validated [`Config`] whose
//! errors name the file, the dotted key and, where known, the line and column.
//!
//! `[source]` is one flat table in the file, read as one source per kind (`source.rs`): a key
//! of another kind is an error naming the key and the kinds. The effective config that
//! `gyrolatd --check-config` prints is rendered once, at validation, from the validated source
//! and the other tables as read.
//!
//! Relative paths in the file (`dbc`, `file`) are taken relative to the config file's folder.

mod check;
mod keys;
mod raw;
mod source;
#[cfg(test)]
mod tests;
mod words;

pub(crate) use keys::NUMBERS;
pub use source::{CanSpec, ReplayInput, SimulatorConfig, SourceConfig};
pub use words::{
    DEFAULT_BAUD, DEFAULT_LOG_LEVEL, DEFAULT_MAX_CLIENTS, DEFAULT_PROTOCOL, DEFAULT_SIM_GRADE,
    DEFAULT_SIM_SEED, DEFAULT_SOCKET, DEFAULT_SOCKET_MODE, Protocol, SourceKind,
};
use words::{MAX_CLIENTS, MAX_SOCKET_PATH, WORDS};

use crate::Calibration;
use crate::estimator::{self, EstimatorConfig};
use crate::physics::{self, Datasheet};
use check::{Invalid, invalid};
use raw::RawConfig;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Where `gyrolatd` looks without `--config`.
pub const DEFAULT_CONFIG_PATH: &str = "/etc/gyrolat/gyrolatd.toml";

/// A validated `[publish]`.
#[derive(Clone, Debug, PartialEq)]
pub struct PublishConfig {
    /// Socket path.
    pub socket: PathBuf,
    /// Socket file permissions.
    pub socket_mode: u32,
    /// Time between reports.
    pub interval: Duration,
    /// Most clients at once.
    pub max_clients: usize,
    /// The group whose members may send `reset` besides root and the daemon's user; empty for
    /// none.
    pub control_group: String,
}

/// A validated `[nmea]`: NMEA 0183 sentences out on a serial port.
#[derive(Clone, Debug, PartialEq)]
pub struct NmeaConfig {
    /// The serial port.
    pub device: PathBuf,
    /// Its baud rate.
    pub baud: u32,
    /// The two-character talker of `HDT` and `THS` (`"HE"`).
    pub talker: String,
    /// Time between the sentences.
    pub interval: Duration,
}

/// A validated `[metrics]`: node_exporter's textfile the daemon writes.
#[derive(Clone, Debug, PartialEq)]
pub struct MetricsConfig {
    /// The file, ending in `.prom` (the textfile collector reads no other).
    pub textfile: PathBuf,
    /// Time between writes.
    pub interval: Duration,
}

/// A validated `[gnss]`: where gpsd listens.
#[derive(Clone, Debug, PartialEq)]
pub struct GnssConfig {
    /// `host:port`.
    pub gpsd: String,
}

/// The validated config.
#[derive(Clone, Debug)]
pub struct Config {
    /// The file it came from.
    pub path: PathBuf,
    /// Where samples come from.
    pub source: SourceConfig,
    /// Applied after decoding.
    pub calibration: Calibration,
    /// The estimator's settings.
    pub estimator: EstimatorConfig,
    /// The socket.
    pub publish: PublishConfig,
    /// No valid frame for this long: `no_data`, `stale`.
    pub stale: Duration,
    /// The `tracing` filter (`[log] level`; `RUST_LOG` overrides it).
    pub log_level: String,
    /// Time between summary log lines; `None` for none.
    pub summary: Option<Duration>,
    /// Recording what the source reads (`[record]`); `None` when off.
    pub record: Option<RecordConfig>,
    /// Where the window and the last result are kept across restarts (`[state]`); `None` when
    /// off.
    pub state: Option<StateConfig>,
    /// NMEA 0183 out (`[nmea]`); `None` when off.
    pub nmea: Option<NmeaConfig>,
    /// The GNSS cross-check through gpsd (`[gnss]`); `None` when off.
    pub gnss: Option<GnssConfig>,
    /// node_exporter's textfile (`[metrics]`); `None` when off.
    pub metrics: Option<MetricsConfig>,
    /// The effective config as TOML, rendered at validation ([`Config::effective_toml`]).
    effective: String,
}

/// `[record]`: where the raw bytes (serial) or a candump log (CAN) of what the source read go,
/// and how much of them is kept.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordConfig {
    /// The folder (made if missing), absolute.
    pub dir: PathBuf,
    /// The recordings kept at most, bytes: the oldest go first.
    pub max_bytes: u64,
}

/// `[state]`: the file the estimator's checkpoint is kept in, and how young it must be to go on.
#[derive(Clone, Debug, PartialEq)]
pub struct StateConfig {
    /// The file, absolute (its folder must exist: the unit's `StateDirectory`).
    pub file: PathBuf,
    /// A checkpoint at most this old continues its window.
    pub resume: Duration,
}

/// An invalid config: the file, the dotted key, the position where known, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", self.render())]
pub struct ConfigError {
    /// The config file.
    pub file: PathBuf,
    /// The dotted key, e.g. `averaging.block_s`.
    pub key: Option<String>,
    /// Line and column, 1-based.
    pub position: Option<(usize, usize)>,
    /// What is wrong.
    pub message: String,
}

impl ConfigError {
    fn render(&self) -> String {
        let mut s = self.file.display().to_string();
        if let Some((line, col)) = self.position {
            s += &format!(":{line}:{col}");
        }
        s += ": ";
        if let Some(key) = &self.key {
            s += key;
            s += ": ";
        }
        s + &self.message
    }
}

impl Config {
    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            key: None,
            position: None,
            message: format!("cannot read the config: {e}"),
        })?;
        Config::parse(&text, path)
    }

    /// Validates config text; `path` names it in errors and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let error = |key: Option<String>, position, message: String| ConfigError {
            file: path.to_path_buf(),
            key,
            position,
            message,
        };
        let de = toml::Deserializer::parse(text).map_err(|e| {
            error(
                None,
                e.span().map(|s| line_col(text, s.start)),
                e.message().to_owned(),
            )
        })?;
        let raw: RawConfig = serde_path_to_error::deserialize(de).map_err(|e| {
            let mut key = e.path().to_string();
            let inner = e.inner();
            let message = inner.message().to_owned();
            // For an unknown key the path may stop at its table; name the key itself.
            if let Some(name) = message
                .strip_prefix("unknown field `")
                .and_then(|rest| rest.split('`').next())
                && key.rsplit('.').next() != Some(name)
            {
                key = if key == "." || key.is_empty() {
                    name.to_owned()
                } else {
                    format!("{key}.{name}")
                };
            }
            let position = inner
                .span()
                .map(|s| line_col(text, s.start))
                .or_else(|| locate(text, &key));
            error(Some(key).filter(|k| k != "."), position, message)
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        validate(raw, path, base).map_err(|i| {
            let position = locate(text, &i.key);
            error(Some(i.key), position, i.message)
        })
    }

    /// The effective config as TOML: every default filled in, paths resolved, and of
    /// `[source]` only what this source reads (its kind's keys and its protocol's section), so
    /// that it validates again to the same config.
    pub fn effective_toml(&self) -> &str {
        &self.effective
    }

    /// How a capture of this config is read (`gyrolat replay`, `gyrolat simulate --config`):
    /// its serial protocol, or candump with its DBC ([`SourceConfig::capture`]).
    pub fn capture(&self) -> ReplayInput {
        self.source.capture()
    }
}

/// The most blocks a sliding window may hold: some 22 MiB of blocks and Allan points (a day
/// of 1 s blocks is 86 400).
const MAX_WINDOW_BLOCKS: f64 = 100_000.0;

fn validate(raw: RawConfig, path: &Path, base: &Path) -> Result<Config, Invalid> {
    let source = SourceConfig::validate(&raw.source, raw.checks.height_m, base)?;
    let calibration = calibration(&raw.calibration)?;
    let estimator = estimator(&raw)?;
    let stale = NUMBERS.checks.stale_s.seconds(raw.checks.stale_s)?;
    let publish = publish(&raw.publish)?;
    let (log_level, summary) = log(&raw.log)?;
    let record = record(&raw.record, base)?;
    let state = state(&raw.state, base)?;
    let nmea = nmea(&raw.nmea, base)?;
    let gnss = gnss(&raw.gnss)?;
    let metrics = metrics(&raw.metrics, base)?;
    // The file's own values (no unit conversions, so no float noise), with the source rebuilt
    // from its validated form.
    let effective = toml::to_string(&RawConfig {
        source: source.to_raw(),
        ..raw
    })
    .map(|t| NUMBERS.annotate(&t))
    .unwrap_or_else(|e| format!("# cannot print the config: {e}\n"));
    Ok(Config {
        path: path.to_path_buf(),
        source,
        calibration,
        estimator,
        publish,
        stale,
        log_level,
        summary,
        record,
        state,
        nmea,
        gnss,
        metrics,
        effective,
    })
}

/// `[metrics]`: off without a `textfile`; one that is named, a `.prom` file (node_exporter's
/// textfile collector reads no other), relative to the config's folder.
fn metrics(m: &raw::RawMetrics, base: &Path) -> Result<Option<MetricsConfig>, Invalid> {
    let interval = NUMBERS.metrics_interval_s.seconds(m.interval_s)?;
    if m.textfile.as_os_str().is_empty() {
        return Ok(None);
    }
    if m.textfile.extension().is_none_or(|e| e != "prom") {
        return Err(invalid(
            WORDS.metrics_textfile.key,
            format!(
                "{} does not end in .prom, the only files node_exporter's textfile collector \
                 reads, e.g. \"/run/gyrolat-metrics/gyrolat.prom\"",
                m.textfile.display()
            ),
        ));
    }
    Ok(Some(MetricsConfig {
        textfile: source::resolve(base, &m.textfile),
        interval,
    }))
}

/// `[gnss]`: off without `gpsd`; `host:port`, and unless `allow_remote`, a loopback host
/// (`localhost`, 127.0.0.0/8, `::1`): the unit lets the daemon reach nothing else.
fn gnss(g: &raw::RawGnss) -> Result<Option<GnssConfig>, Invalid> {
    if g.gpsd.is_empty() {
        return Ok(None);
    }
    let bad = |why: &str| {
        invalid(
            WORDS.gpsd.key,
            format!("{:?} {why}, e.g. \"127.0.0.1:2947\"", g.gpsd),
        )
    };
    let (host, port) = g
        .gpsd
        .rsplit_once(':')
        .ok_or_else(|| bad("is not host:port"))?;
    port.parse::<u16>()
        .ok()
        .filter(|p| *p > 0)
        .ok_or_else(|| bad("has no port (1 to 65535)"))?;
    // An IPv6 address in brackets, as a socket address writes it (`[::1]:2947`); unbracketed,
    // `::1:2947` would not connect.
    let host = match host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
        Some(v6) if v6.parse::<std::net::Ipv6Addr>().is_ok() => v6,
        Some(_) => return Err(bad("has no host")),
        None if host.contains(':') => return Err(bad("has an IPv6 address without brackets")),
        None => host,
    };
    let loopback = host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    if host.is_empty() || host.contains(char::is_whitespace) {
        return Err(bad("has no host"));
    }
    if !loopback && !g.allow_remote {
        return Err(bad(
            "is not a loopback address (localhost, 127.0.0.0/8, ::1); a remote gpsd needs \
             gnss.allow_remote = true and a unit that may reach it",
        ));
    }
    Ok(Some(GnssConfig {
        gpsd: g.gpsd.clone(),
    }))
}

/// `[nmea]`: off without a `device`; one that is not there yet is the daemon's to wait for,
/// as an input port is.
fn nmea(n: &raw::RawNmea, base: &Path) -> Result<Option<NmeaConfig>, Invalid> {
    if n.baud == 0 {
        return Err(invalid(
            WORDS.nmea.baud.key,
            "must be a positive baud rate, e.g. 38400",
        ));
    }
    // NMEA 0183's talker identifiers are two characters, upper-case letters or digits.
    if n.talker.len() != 2
        || !n
            .talker
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit())
    {
        return Err(invalid(
            WORDS.nmea.talker.key,
            format!(
                "{:?} is not two upper-case letters or digits, e.g. \"HE\"",
                n.talker
            ),
        ));
    }
    let interval = NUMBERS.nmea_interval_s.seconds(n.interval_s)?;
    if n.device.as_os_str().is_empty() {
        return Ok(None);
    }
    Ok(Some(NmeaConfig {
        device: source::resolve(base, &n.device),
        baud: n.baud,
        talker: n.talker.clone(),
        interval,
    }))
}

/// `[state]`: off without a `file`. What is wrong with the file itself (missing folder,
/// someone else's file) is the daemon's to log: a state file never stops the estimate.
fn state(r: &raw::RawState, base: &Path) -> Result<Option<StateConfig>, Invalid> {
    let resume_s = NUMBERS.resume_s.check(r.resume_s)?;
    if r.file.as_os_str().is_empty() {
        return Ok(None);
    }
    Ok(Some(StateConfig {
        file: source::resolve(base, &r.file),
        resume: Duration::from_secs_f64(resume_s),
    }))
}

/// `[record]`: off without a `dir`; the folder need not exist yet (the daemon makes it, and a
/// folder it cannot write is logged, not fatal: recording never stops the estimate).
fn record(r: &raw::RawRecord, base: &Path) -> Result<Option<RecordConfig>, Invalid> {
    let mib = NUMBERS.max_mib.check(r.max_mib)?;
    if r.dir.as_os_str().is_empty() {
        return Ok(None);
    }
    Ok(Some(RecordConfig {
        dir: source::resolve(base, &r.dir),
        max_bytes: (mib * 1024.0 * 1024.0) as u64,
    }))
}

/// `[calibration]`: finite biases, invertible matrices.
fn calibration(c: &raw::RawCalibration) -> Result<Calibration, Invalid> {
    for (key, v) in [
        (WORDS.calibration.gyro_bias_deg_h.key, c.gyro_bias_deg_h),
        (WORDS.calibration.accel_bias_m_s2.key, c.accel_bias_m_s2),
    ] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(invalid(key, "must be three finite numbers"));
        }
    }
    for (key, m) in [
        (WORDS.calibration.gyro_matrix.key, c.gyro_matrix),
        (WORDS.calibration.accel_matrix.key, c.accel_matrix),
    ] {
        let mat = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
        if !mat.iter().all(|x| x.is_finite()) || mat.determinant().abs() < 1e-6 {
            return Err(invalid(
                key,
                "must be an invertible 3×3 matrix of finite numbers (rows)",
            ));
        }
    }
    Ok(Calibration::from_config(
        c.gyro_bias_deg_h,
        c.gyro_matrix,
        c.accel_bias_m_s2,
        c.accel_matrix,
    ))
}

/// `[averaging]`, `[convergence]`, `[sensor]` and `[checks]`: the estimator's settings. The
/// first wrong key is the one named: the window's keys first, then the others in the table's
/// order.
fn estimator(raw: &RawConfig) -> Result<EstimatorConfig, Invalid> {
    averaging(&raw.averaging)?;
    let (a, c, se, ch) = (&raw.averaging, &raw.convergence, &raw.sensor, &raw.checks);
    let (k, ks, kc) = (&*NUMBERS, &NUMBERS.sensor, &NUMBERS.checks);
    for (key, v) in [
        (&k.averaging.max_move_s, a.max_move_s),
        (&k.target_sigma_deg, c.target_sigma_deg),
        (&ks.gyro_arw_deg_rt_h, se.gyro_arw_deg_rt_h),
        (
            &ks.gyro_bias_instability_deg_h,
            se.gyro_bias_instability_deg_h,
        ),
        (&ks.accel_vrw_m_s_rt_h, se.accel_vrw_m_s_rt_h),
        (
            &ks.accel_bias_instability_m_s2,
            se.accel_bias_instability_m_s2,
        ),
        (&ks.gyro_turn_on_bias_deg_h, se.gyro_turn_on_bias_deg_h),
        (&ks.accel_turn_on_bias_m_s2, se.accel_turn_on_bias_m_s2),
        (
            &kc.earth_rate_tolerance_deg_h,
            ch.earth_rate_tolerance_deg_h,
        ),
        (&kc.gravity_tolerance_m_s2, ch.gravity_tolerance_m_s2),
        (&kc.height_m, ch.height_m),
        (&kc.settle_s, ch.settle_s),
        (&kc.motion_deg, ch.motion_deg),
        (&kc.motion_m_s2, ch.motion_m_s2),
    ] {
        key.check(v)?;
    }
    Ok(estimator_config(raw))
}

/// `[averaging]`'s window: its bounds, and how it holds its blocks.
fn averaging(a: &raw::RawAveraging) -> Result<(), Invalid> {
    NUMBERS.averaging.block_s.check(a.block_s)?;
    NUMBERS.averaging.window_s.check(a.window_s)?;
    NUMBERS.averaging.min_duration_s.check(a.min_duration_s)?;
    let min_window = estimator::MIN_BLOCKS as f64 * a.block_s;
    if a.window_s > 0.0 && a.window_s < min_window {
        return Err(invalid(
            NUMBERS.averaging.window_s.key,
            format!(
                "must be 0 (since the last reset) or at least {} × {} = {min_window} s",
                estimator::MIN_BLOCKS,
                NUMBERS.averaging.block_s.key
            ),
        ));
    }
    // A sliding window holds its blocks (and their Allan points), a few hundred bytes each.
    if a.window_s / a.block_s > MAX_WINDOW_BLOCKS {
        return Err(invalid(
            NUMBERS.averaging.window_s.key,
            format!(
                "holds {:.0} blocks of {} = {} s: at most {MAX_WINDOW_BLOCKS} (or 0, since the last reset, which holds none)",
                a.window_s / a.block_s,
                NUMBERS.averaging.block_s.key,
                a.block_s
            ),
        ));
    }
    if a.window_s > 0.0 && a.min_duration_s > a.window_s {
        return Err(invalid(
            NUMBERS.averaging.min_duration_s.key,
            format!(
                "{} s is longer than the window ({}, {} s): it could never be met",
                a.min_duration_s, NUMBERS.averaging.window_s.key, a.window_s
            ),
        ));
    }
    Ok(())
}

/// The estimator's settings in SI, from a checked file.
fn estimator_config(raw: &RawConfig) -> EstimatorConfig {
    let (a, se, ch) = (&raw.averaging, &raw.sensor, &raw.checks);
    // The datasheet's units become SI in one place, the core's.
    let floors = EstimatorConfig::default().with_datasheet(Datasheet {
        gyro_arw_deg_rt_h: se.gyro_arw_deg_rt_h,
        gyro_bias_instability_deg_h: se.gyro_bias_instability_deg_h,
        accel_vrw_m_s_rt_h: se.accel_vrw_m_s_rt_h,
        accel_bias_instability_m_s2: se.accel_bias_instability_m_s2,
    });
    // Every field named: a new one must be given its key here.
    EstimatorConfig {
        window_s: a.window_s,
        block_s: a.block_s,
        min_duration_s: a.min_duration_s,
        target_sigma: raw.convergence.target_sigma_deg.to_radians(),
        gyro_arw: floors.gyro_arw,
        gyro_bias_instability: floors.gyro_bias_instability,
        accel_vrw: floors.accel_vrw,
        accel_bias_instability: floors.accel_bias_instability,
        gyro_turn_on_bias: physics::deg_h_to_rad_s(se.gyro_turn_on_bias_deg_h),
        accel_turn_on_bias: se.accel_turn_on_bias_m_s2,
        multi_position: a.positions == words::PositionsMode::Auto,
        max_move_s: a.max_move_s,
        earth_rate_tolerance: physics::deg_h_to_rad_s(ch.earth_rate_tolerance_deg_h),
        gravity_tolerance: ch.gravity_tolerance_m_s2,
        height_m: ch.height_m,
        settle_s: ch.settle_s,
        motion_angle: ch.motion_deg.to_radians(),
        motion_accel: ch.motion_m_s2,
    }
}

/// `[publish]`.
fn publish(p: &raw::RawPublish) -> Result<PublishConfig, Invalid> {
    if p.socket.as_os_str().is_empty() {
        return Err(invalid(WORDS.publish.socket.key, "must be a path"));
    }
    if p.socket.as_os_str().len() > MAX_SOCKET_PATH {
        return Err(invalid(
            WORDS.publish.socket.key,
            format!("longer than the {MAX_SOCKET_PATH} bytes a Unix socket path may have"),
        ));
    }
    let socket_mode = u32::from_str_radix(&p.socket_mode, 8)
        .ok()
        .filter(|m| *m <= 0o777 && !p.socket_mode.is_empty())
        .ok_or_else(|| {
            invalid(
                WORDS.publish.socket_mode.key,
                format!("{:?} is not an octal mode like \"0660\"", p.socket_mode),
            )
        })?;
    if socket_mode & 0o600 != 0o600 {
        return Err(invalid(
            WORDS.publish.socket_mode.key,
            "the owner needs read and write (0600) to serve it",
        ));
    }
    let interval = NUMBERS.publish_interval_s.seconds(p.interval_s)?;
    if !(1..=MAX_CLIENTS).contains(&p.max_clients) {
        return Err(invalid(
            WORDS.publish.max_clients.key,
            format!(
                "must be at least 1, at most {MAX_CLIENTS}, not {}",
                p.max_clients
            ),
        ));
    }
    // What a group database can hold: no NUL (the C lookup), no ':' or newline (/etc/group's
    // separators), and no longer than any system allows.
    if p.control_group.len() > 256 || p.control_group.contains(['\0', ':', '\n']) {
        return Err(invalid(
            WORDS.publish.control_group.key,
            format!("{:?} is not a group name", p.control_group),
        ));
    }
    Ok(PublishConfig {
        socket: p.socket.clone(),
        socket_mode,
        interval,
        max_clients: p.max_clients,
        control_group: p.control_group.clone(),
    })
}

/// `[log]`: the level or filter, and the summary period (none for 0).
fn log(l: &raw::RawLog) -> Result<(String, Option<Duration>), Invalid> {
    if !is_log_filter(&l.level) {
        return Err(invalid(
            WORDS.log_level.key,
            format!(
                "{:?} is not a level (error, warn, info, debug, trace) or filter",
                l.level
            ),
        ));
    }
    let summary = if l.summary_s == 0.0 {
        None
    } else {
        Some(NUMBERS.summary_s.seconds(l.summary_s).map_err(|mut e| {
            e.message += " (or 0: no summary)";
            e
        })?)
    };
    Ok((l.level.clone(), summary))
}

/// A level (`info`) or a list of `target=level` directives (`info,gyrolat=debug`). Stricter
/// than `EnvFilter`, which takes any word as a target name and so accepts typos.
fn is_log_filter(s: &str) -> bool {
    const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];
    let level = |l: &str| LEVELS.contains(&l.to_ascii_lowercase().as_str());
    !s.is_empty()
        && s.split(',').all(|d| match d.trim().split_once('=') {
            None => level(d.trim()),
            Some((target, l)) => {
                !target.is_empty()
                    && target
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
                    && level(l)
            }
        })
        && tracing_subscriber::EnvFilter::try_new(s).is_ok()
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// Where a dotted key is written in the file: the key itself, or the nearest table above it
/// that is written (for a missing key).
fn locate(text: &str, dotted: &str) -> Option<(usize, usize)> {
    let root = toml::de::DeTable::parse(text).ok()?;
    let mut table = root.get_ref();
    let mut found = None;
    for part in dotted.split('.') {
        let Some((k, v)) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part) else {
            break;
        };
        found = Some(k.span().start);
        match v.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    found.map(|o| line_col(text, o))
}
