//! `gyrolat probe`: what a serial port's IMU speaks, and the `[source]` section that reads it.
//!
//! As gpsd does, it hunts the baud rate and sniffs the protocol: at each baud rate of
//! [`BAUDS`] (the one given first) it listens `--seconds`, runs every serial protocol's
//! decoder over what came ([`sniff`]), and stops at the first rate where one protocol explains
//! nearly all of it. The settings the frames do not carry are chosen from the magnitudes of a
//! still IMU, so the vehicle should be parked while it listens. `--udev` prints a udev rule
//! for the port's USB adapter instead ([`udev`]). With `--dbc`, DEVICE is a CAN interface: it
//! listens there and says which of the DBC's messages arrive and which `[source.can_signals]`
//! fit them ([`can`]).

pub(crate) mod can;
pub(crate) mod sniff;
pub(crate) mod udev;

use super::error::{CliError, Stdout, note};
use crate::config::SourceConfig;
use crate::frame::SerialProtocol;
use clap::Args;
use sniff::{Chunk, Guess};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio_serial::{ClearBuffer, SerialPort};

/// The baud rates tried, in this order after the one given with `--baud`: the KVH's and the
/// STIM300's default first, then the rates their manuals list, the common ones before the
/// rare (KVH 1750: 9600 … 4 147 200; STIM300: 374 400, 460 800, 921 600, 1 843 200).
pub(crate) const BAUDS: [u32; 11] = [
    921_600, 460_800, 115_200, 230_400, 1_843_200, 374_400, 57_600, 38_400, 19_200, 9_600,
    4_147_200,
];

/// `gyrolat probe`.
#[derive(Args, Debug)]
pub(crate) struct ProbeArgs {
    /// The serial device, e.g. /dev/ttyUSB0; with --dbc, the CAN interface, e.g. can0.
    pub device: PathBuf,
    /// The DBC describing the IMU's CAN messages: DEVICE is then a CAN interface.
    #[arg(long, conflicts_with_all = ["baud", "udev"])]
    pub dbc: Option<PathBuf>,
    /// Seconds to listen at each baud rate.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// A baud rate to try before the others (the one the device is thought to use).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub baud: Option<u32>,
    /// Print a `[source]` section that gyrolatd reads as it is.
    #[arg(long, conflicts_with_all = ["json", "udev"])]
    pub toml: bool,
    /// Print the finding as one JSON object.
    #[arg(long, conflicts_with = "udev")]
    pub json: bool,
    /// Print a udev rule naming the device's USB adapter /dev/imu (from sysfs), without listening.
    #[arg(long)]
    pub udev: bool,
}

/// What one baud rate gave.
struct Try {
    baud: u32,
    /// Bytes a second that came.
    bytes_per_s: f64,
    /// The protocols' readings, the best first.
    guesses: Vec<Guess>,
}

/// Runs the subcommand. Exit 1 when nothing is found or the port cannot be read, 2 for a bad
/// argument.
pub(crate) fn run(args: &ProbeArgs) -> Result<(), CliError> {
    if args.udev {
        let rule = udev::rule(&args.device, Path::new("/sys"))
            .map_err(|e| CliError::failed("probe", e, 1))?;
        let mut out = Stdout::new("probe");
        write!(out, "{rule}")?;
        return out.flush();
    }
    if !(args.seconds.is_finite() && (0.5..=60.0).contains(&args.seconds)) {
        return Err(CliError::failed(
            "probe",
            format!("--seconds {}: must be 0.5 to 60", args.seconds),
            2,
        ));
    }
    if let Some(dbc) = &args.dbc {
        return run_can(args, dbc);
    }
    let tries = hunt(args)?;
    let best = best(&tries);
    let mut out = Stdout::new("probe");
    let found = best
        .map(|t| section(&args.device, t).map(|s| (t, s)))
        .transpose()?;
    match &found {
        Some((t, section)) if args.toml => {
            write!(out, "{}", toml_section(&args.device, t, section))?
        }
        Some(found) if args.json => writeln!(out, "{}", json(&args.device, Some(found), &tries))?,
        Some((t, section)) => write!(out, "{}", human(&args.device, t, section))?,
        None => {
            if args.json {
                writeln!(out, "{}", json(&args.device, None, &tries))?;
                out.flush()?;
            }
            return Err(CliError::failed(
                "probe",
                nothing_found(&args.device, &tries),
                1,
            ));
        }
    }
    out.flush()
}

/// The baud rate whose found protocol explains the largest share of the bytes; of equal ones,
/// the one tried first (`max_by` keeps the last, so the tries are walked backwards).
fn best(tries: &[Try]) -> Option<&Try> {
    tries
        .iter()
        .filter(|t| t.guesses[0].found())
        .rev()
        .max_by(|a, b| a.guesses[0].good_share.total_cmp(&b.guesses[0].good_share))
}

/// Listens at each baud rate in turn until one protocol explains nearly everything.
fn hunt(args: &ProbeArgs) -> Result<Vec<Try>, CliError> {
    let name = args.device.to_string_lossy().into_owned();
    let first = args.baud.unwrap_or(BAUDS[0]);
    let mut port = tokio_serial::new(name.clone(), first)
        .timeout(Duration::from_millis(50))
        .open_native()
        .map_err(|e| CliError::failed("probe", format!("{name}: {e}{}", open_hint(&e)), 1))?;
    let order = args
        .baud
        .into_iter()
        .chain(BAUDS.into_iter().filter(|b| Some(*b) != args.baud));
    let mut tries = Vec::new();
    for baud in order {
        if let Err(e) = port.set_baud_rate(baud) {
            note(format_args!(
                "gyrolat probe: {name}: {baud} baud: {e}; skipped\n"
            ));
            continue;
        }
        let chunks = listen(&mut port, args.seconds)
            .map_err(|e| CliError::failed("probe", format!("{name}: reading: {e}"), 1))?;
        let bytes: usize = chunks.iter().map(|c| c.bytes.len()).sum();
        let t = Try {
            baud,
            bytes_per_s: bytes as f64 / args.seconds,
            guesses: sniff::sniff(&chunks),
        };
        let best = &t.guesses[0];
        let sure = best.found() && best.good_share >= sniff::SURE_SHARE;
        if !args.json && !args.toml {
            note(format_args!(
                "gyrolat probe: {baud} baud: {:.0} bytes/s, best {} ({:.1} % good)\n",
                t.bytes_per_s,
                protocol_name(&best.protocol),
                best.good_share * 100.0
            ));
        }
        tries.push(t);
        if sure {
            break;
        }
    }
    Ok(tries)
}

/// What may be done about a port that does not open: the daemon holding it (it opens ports
/// exclusively), or a user without the port's group.
fn open_hint(e: &tokio_serial::Error) -> &'static str {
    let text = e.to_string();
    if text.contains("busy") {
        " (is gyrolatd reading it? systemctl stop gyrolatd, probe, and start it again)"
    } else if text.contains("ermission") {
        " (the port's group, often dialout, must be yours: sudo usermod -aG dialout $USER)"
    } else {
        ""
    }
}

/// What the port gives in `seconds`, read by read, after dropping what it held before (bytes
/// at the last baud rate, or from before the listening).
fn listen(port: &mut impl SerialPort, seconds: f64) -> std::io::Result<Vec<Chunk>> {
    port.clear(ClearBuffer::Input)?;
    let start = Instant::now();
    let mut chunks = Vec::new();
    let mut buf = vec![0u8; 1 << 16];
    while start.elapsed().as_secs_f64() < seconds {
        match port.read(&mut buf) {
            // A port whose other end went away (a pty's master closed) reads 0 for ever.
            Ok(0) => std::thread::sleep(Duration::from_millis(10)),
            Ok(n) => chunks.push(Chunk {
                at_s: start.elapsed().as_secs_f64(),
                bytes: buf[..n].to_vec(),
            }),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                ) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(chunks)
}

/// The config's name of the protocol.
fn protocol_name(p: &SerialProtocol) -> &'static str {
    match p {
        SerialProtocol::Kvh1750(_) => "kvh1750",
        SerialProtocol::Stim300(_) => "stim300",
        SerialProtocol::Text(_) => "text",
    }
}

/// The `[source]` section of the serial source that reads what was found, at the device's
/// stable name where udev gives it one.
fn section(device: &Path, t: &Try) -> Result<String, CliError> {
    SourceConfig::Serial {
        device: stable_name(device).unwrap_or_else(|| device.to_path_buf()),
        baud: t.baud,
        // With the rate measured, rounded to the device's setting (sniff::nominal_rate).
        protocol: t.guesses[0].protocol.clone(),
    }
    .to_toml()
    .map_err(|e| CliError::failed("probe", format!("the section cannot be written: {e}"), 1))
}

/// A `/dev/serial/by-id` link to `device`, a name that survives replugging and renumbering.
fn stable_name(device: &Path) -> Option<PathBuf> {
    let real = std::fs::canonicalize(device).ok()?;
    if device.starts_with("/dev/serial") {
        return None;
    }
    std::fs::read_dir("/dev/serial/by-id")
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|p| std::fs::canonicalize(p).ok().as_ref() == Some(&real))
}

/// One line saying what the finding rests on.
fn summary(t: &Try) -> String {
    let g = &t.guesses[0];
    let mut rate = match g.stream_rate_hz {
        Some(r) => format!("{r:.1} samples/s from the stream"),
        None => "no rate from the stream".to_string(),
    };
    if let Some(d) = g.device_rate_hz {
        rate += &format!(", {d:.1} by its own clock");
    }
    format!(
        "{} at {} baud: {rate}; {:.1} % of {} bytes good ({} samples, {} crc, {} dropped)",
        protocol_name(&g.protocol),
        t.baud,
        g.good_share * 100.0,
        g.bytes,
        g.samples,
        g.counts.crc,
        g.counts.dropped
    )
}

/// The `--toml` output: a comment with the summary and the doubts, then the section.
fn toml_section(device: &Path, t: &Try, section: &str) -> String {
    let mut s = format!("# gyrolat probe {}: {}\n", device.display(), summary(t));
    for d in &t.guesses[0].doubts {
        s += &format!("# doubt: {d}\n");
    }
    s + section
}

/// The plain output.
fn human(device: &Path, t: &Try, section: &str) -> String {
    let g = &t.guesses[0];
    let mut s = format!("{}: {}\n", device.display(), summary(t));
    s += &format!(
        "  reads {:.2} °/h and {:.3} m/s² (a still IMU: Earth rate 15.04 °/h, gravity 9.81 m/s²)\n",
        deg_h(g.gyro_rad_s),
        g.accel_m_s2
    );
    for d in &g.doubts {
        s += &format!("  doubt: {d}\n");
    }
    s += "  the section for gyrolatd (--toml prints it alone):\n";
    for line in section.lines() {
        s += &format!("    {line}\n");
    }
    s
}

/// The `--json` output.
fn json(device: &Path, best: Option<&(&Try, String)>, tries: &[Try]) -> serde_json::Value {
    let tried: Vec<_> = tries
        .iter()
        .map(|t| {
            serde_json::json!({
                "baud": t.baud,
                "bytes_per_s": t.bytes_per_s,
                "best": protocol_name(&t.guesses[0].protocol),
                "good_share": t.guesses[0].good_share,
            })
        })
        .collect();
    let mut v = serde_json::json!({
        "device": device,
        "found": best.is_some(),
        "tried": tried,
    });
    if let Some((t, section)) = best {
        let g = &t.guesses[0];
        let section: toml::Table = toml::from_str(section).unwrap_or_default();
        v["baud"] = t.baud.into();
        v["protocol"] = protocol_name(&g.protocol).into();
        v["source"] = serde_json::to_value(section.get("source")).unwrap_or_default();
        v["stream_rate_hz"] = g.stream_rate_hz.into();
        v["device_rate_hz"] = g.device_rate_hz.into();
        v["good_share"] = g.good_share.into();
        v["bytes"] = g.bytes.into();
        v["samples"] = g.samples.into();
        v["crc"] = g.counts.crc.into();
        v["dropped"] = g.counts.dropped.into();
        v["gyro_deg_h"] = (deg_h(g.gyro_rad_s)).into();
        v["accel_m_s2"] = g.accel_m_s2.into();
        v["doubts"] = g.doubts.clone().into();
    }
    v
}

/// What was seen when nothing was found.
fn nothing_found(device: &Path, tries: &[Try]) -> String {
    let Some(most) = tries
        .iter()
        .rev()
        .max_by(|a, b| a.bytes_per_s.total_cmp(&b.bytes_per_s))
    else {
        return format!("{}: no baud rate could be set", device.display());
    };
    if most.bytes_per_s == 0.0 {
        return format!(
            "{}: no bytes at any of {} baud rates: is the IMU powered, and its TX wired to this port's RX?",
            device.display(),
            tries.len()
        );
    }
    let best = tries
        .iter()
        .rev()
        .max_by(|a, b| a.guesses[0].good_share.total_cmp(&b.guesses[0].good_share))
        .unwrap_or(most);
    format!(
        "{}: no protocol found; saw up to {:.0} bytes/s (at {} baud); the best guess, {} at {} baud, explains {:.1} % of the bytes ({} samples)",
        device.display(),
        most.bytes_per_s,
        most.baud,
        protocol_name(&best.guesses[0].protocol),
        best.baud,
        best.guesses[0].good_share * 100.0,
        best.guesses[0].samples
    )
}

/// rad/s to °/h.
fn deg_h(rad_s: f64) -> f64 {
    rad_s.to_degrees() * 3600.0
}

/// `gyrolat probe IFACE --dbc FILE`: listens `--seconds` on the interface.
fn run_can(args: &ProbeArgs, dbc: &Path) -> Result<(), CliError> {
    let interface = args.device.to_string_lossy().into_owned();
    let failed = |m: String| CliError::failed("probe", m, 1);
    let dbc_path = std::path::absolute(dbc).unwrap_or_else(|_| dbc.to_path_buf());
    let text = std::fs::read_to_string(&dbc_path)
        .map_err(|e| CliError::failed("probe", format!("{}: {e}", dbc.display()), 2))?;
    let frames = crate::port::can::listen(&interface, args.seconds)
        .map_err(|e| failed(format!("{interface}: {e}")))?;
    let (seen, fit) = can::sniff(&text, &frames).map_err(|e| CliError::failed("probe", e, 2))?;
    let source = fit
        .as_ref()
        .map(|f| {
            crate::config::CanSpec::new(
                dbc_path.clone(),
                text.clone(),
                f.signals.clone(),
                f.rate_hz,
            )
            .map_err(|e| format!("the mapping found does not make a decoder: {e}"))
            .and_then(|spec| {
                SourceConfig::Can {
                    interface: interface.clone(),
                    can: Box::new(spec),
                }
                .to_toml()
                .map_err(|e| format!("the section cannot be written: {e}"))
            })
        })
        .transpose()
        .map_err(failed)?;
    let mut out = Stdout::new("probe");
    let listed: Vec<String> = seen
        .iter()
        .map(|s| {
            format!(
                "{} (0x{:X}{}): {} frames, {}",
                s.name.as_deref().unwrap_or("not in the DBC"),
                s.id,
                if s.extended { ", extended" } else { "" },
                s.frames,
                s.rate_hz
                    .map_or("once".to_string(), |r| format!("{r:.1}/s"))
            )
        })
        .collect();
    if args.json {
        let messages: Vec<_> = seen
            .iter()
            .map(|s| {
                serde_json::json!({
                    "name": s.name, "id": s.id, "extended": s.extended,
                    "frames": s.frames, "rate_hz": s.rate_hz,
                })
            })
            .collect();
        let mut v = serde_json::json!({
            "device": interface, "found": fit.is_some(), "messages": messages,
        });
        if let (Some(f), Some(src)) = (&fit, &source) {
            let section: toml::Table = toml::from_str(src).unwrap_or_default();
            v["source"] = serde_json::to_value(section.get("source")).unwrap_or_default();
            v["samples"] = f.samples.into();
            v["gyro_deg_h"] = deg_h(f.gyro_rad_s).into();
            v["accel_m_s2"] = f.accel_m_s2.into();
            v["doubts"] = f.doubts.clone().into();
        }
        writeln!(out, "{v}")?;
        out.flush()?;
    }
    let (Some(f), Some(src)) = (&fit, &source) else {
        let heard = if seen.is_empty() {
            format!("no frame (is it up? ip link show {interface})")
        } else {
            listed.join("; ")
        };
        return Err(failed(format!(
            "{interface}: no gyro and accelerometer triads of {} fit what was heard in {} s: {heard}",
            dbc.display(),
            args.seconds
        )));
    };
    let summary = format!(
        "{interface}: {} samples through {}; reads {:.2} °/h and {:.3} m/s²",
        f.samples,
        dbc.display(),
        deg_h(f.gyro_rad_s),
        f.accel_m_s2
    );
    if args.toml {
        writeln!(out, "# gyrolat probe {summary}")?;
        for l in &listed {
            writeln!(out, "# heard {l}")?;
        }
        for d in &f.doubts {
            writeln!(out, "# doubt: {d}")?;
        }
        write!(out, "{src}")?;
    } else if !args.json {
        writeln!(out, "{summary}")?;
        for l in &listed {
            writeln!(out, "  heard {l}")?;
        }
        for d in &f.doubts {
            writeln!(out, "  doubt: {d}")?;
        }
        writeln!(out, "  the section for gyrolatd (--toml prints it alone):")?;
        for line in src.lines() {
            writeln!(out, "    {line}")?;
        }
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A try at `baud` whose best reading explains `share` of 1000 bytes with 100 samples.
    fn try_at(baud: u32, share: f64) -> Try {
        let mut guess = sniff::sniff(&[]).remove(0);
        guess.good_share = share;
        guess.samples = 100;
        Try {
            baud,
            bytes_per_s: 1000.0,
            guesses: vec![guess],
        }
    }

    #[test]
    fn the_largest_share_is_kept_and_of_equal_ones_the_first_tried() {
        let tries = [
            try_at(921_600, 0.8),
            try_at(460_800, 0.85),
            try_at(115_200, 0.85),
        ];
        assert_eq!(best(&tries).map(|t| t.baud), Some(460_800));
        let none = [try_at(921_600, 0.2)];
        assert!(best(&none).is_none());
        assert!(nothing_found(Path::new("/dev/x"), &none).contains("at 921600 baud"));
    }
}
