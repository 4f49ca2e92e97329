//! `gyrolat watch`: a live view of the daemon's reports; reconnects when the daemon restarts.

use super::error::{CliError, Stdout, note};
use crate::publish::protocol::Latitude;
use clap::Args;
use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Exit code when `--timeout` passes before a `converged` report.
pub(crate) const EXIT_TIMEOUT: u8 = 3;
/// Exit code when the socket refuses this user (not in the socket's group).
pub(crate) const EXIT_REFUSED: u8 = 1;
/// How often a lost daemon is tried again.
const RECONNECT: Duration = Duration::from_millis(500);

/// `gyrolat watch`.
#[derive(Args, Debug)]
pub(crate) struct WatchArgs {
    /// The daemon's socket.
    #[arg(long, default_value = crate::config::DEFAULT_SOCKET)]
    pub socket: PathBuf,
    /// Print the raw JSON lines.
    #[arg(long)]
    pub json: bool,
    /// Exit 0 at the first `converged` report.
    #[arg(long)]
    pub until_converged: bool,
    /// Give up after this many seconds (exit 3 with --until-converged).
    #[arg(long)]
    pub timeout: Option<f64>,
}

/// One report, readably.
pub(crate) fn render(r: &Latitude) -> String {
    let e = &r.estimate;
    let num = |v: Option<f64>, prec: usize| v.map_or("-".to_string(), |x| format!("{x:.prec$}"));
    let mut s = format!("{}  {:<10}", r.time, e.status.as_str());
    match (&e.lat_deg, &r.lat_dms) {
        (Some(lat), Some(dms)) => s += &format!(" {lat:>9.4}° {dms:<15}"),
        _ => s += &format!(" {:>9}  {:<15}", "-", ""),
    }
    s += &format!(" ±{:<7}°", num(e.sigma_deg, 4));
    s += &format!("  window {:>5.0} s", e.window_s);
    s += &format!("  eta {:>5} s", num(e.eta_s, 0));
    s += &format!(
        "  |ω| {} °/h  |f| {} m/s²",
        num(e.earth_rate_deg_h, 3),
        num(e.gravity_m_s2, 4)
    );
    s += &format!(
        "  frames {}/{}/{}",
        r.frames.good, r.frames.bad, r.frames.dropped
    );
    if e.positions > 1 {
        s += &format!(
            "  positions {} over {}°",
            e.positions,
            num(e.heading_spread_deg, 0)
        );
    }
    if e.gyro_bias_deg_h.iter().any(Option::is_some) {
        let axes = e.gyro_bias_deg_h.iter().zip(&e.gyro_bias_sigma_deg_h);
        let b: Vec<String> = axes
            .map(|(b, s)| match (b, s) {
                (Some(b), Some(s)) => format!("{b:+.3}±{s:.3}"),
                _ => "-".into(),
            })
            .collect();
        s += &format!("  bias {} °/h", b.join(" "));
    }
    if let Some(a) = &r.advice {
        s += &format!("  ({a})");
    }
    if !e.faults.is_empty() {
        let names: Vec<&str> = e.faults.iter().map(|f| f.as_str()).collect();
        s += &format!("  faults {}", names.join(","));
    }
    // What the device says of itself, where it says something is wrong.
    if let Some(d) = &r.device {
        if !d.invalid.is_empty() {
            s += &format!("  invalid {}", d.invalid.join(","));
        }
        if !d.conditions.is_empty() {
            s += &format!("  ({})", d.conditions.join("; "));
        }
        if let Some(b) = d.bit.as_ref().filter(|b| !b.passed) {
            let t: Vec<String> = b.failed_tests.iter().map(u32::to_string).collect();
            s += &format!("  BIT failed tests {}", t.join(","));
        }
        if let Some(t) = d.temperature_c {
            s += &format!("  {t:.1} °C");
        }
    }
    s
}

/// Runs the subcommand: `Ok` at the first `converged` report with `--until-converged`, or when
/// `--timeout` passes without it. `Err` exits [`EXIT_TIMEOUT`] when the timeout passes first
/// with `--until-converged`, [`EXIT_REFUSED`] when the socket refuses this user; a stdout
/// whose reader went away is a broken pipe (exit 0).
pub(crate) fn run(args: &WatchArgs) -> Result<(), CliError> {
    let deadline = args
        .timeout
        // A timeout no clock can hold (inf, 1e300) is none.
        .and_then(|t| Duration::try_from_secs_f64(t.max(0.0)).ok())
        .and_then(|d| Instant::now().checked_add(d));
    let left = || deadline.map(|d| d.saturating_duration_since(Instant::now()));
    let timed_out = || {
        if args.until_converged {
            Err(CliError::failed(
                "watch",
                "no converged report within the timeout",
                EXIT_TIMEOUT,
            ))
        } else {
            Ok(())
        }
    };
    let mut said_waiting = false;
    let mut out = Stdout::new("watch");
    loop {
        if left() == Some(Duration::ZERO) {
            return timed_out();
        }
        let stream = match UnixStream::connect(&args.socket) {
            Ok(s) => s,
            // Waiting cannot help here: a group joined now counts only at the next login.
            Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
                return Err(CliError::failed(
                    "watch",
                    format!(
                        "{}: {e}; only root and group gyrolat may read it \
                         (sudo usermod -aG gyrolat $USER, then log in again)",
                        args.socket.display()
                    ),
                    EXIT_REFUSED,
                ));
            }
            Err(e) => {
                if !said_waiting {
                    note(format_args!(
                        "gyrolat watch: {}: {e}; waiting for the daemon\n",
                        args.socket.display()
                    ));
                    said_waiting = true;
                }
                std::thread::sleep(left().map_or(RECONNECT, |l| l.min(RECONNECT)));
                continue;
            }
        };
        said_waiting = false;
        let mut reader = BufReader::new(stream);
        let mut line = String::new();
        loop {
            if let Some(l) = left() {
                if l.is_zero() {
                    return timed_out();
                }
                let _ = reader.get_ref().set_read_timeout(Some(l));
            }
            line.clear();
            match reader.read_line(&mut line) {
                Ok(0) => break,
                Ok(_) => {}
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return timed_out();
                }
                Err(_) => break,
            }
            let report: Option<Latitude> = serde_json::from_str(line.trim_end()).ok();
            if args.json {
                write!(out, "{line}")?;
            } else if let Some(r) = &report {
                writeln!(out, "{}", render(r))?;
            }
            // Each report as it comes, also down a pipe.
            out.flush()?;
            if args.until_converged
                && report.is_some_and(|r| r.estimate.status == crate::estimator::Status::Converged)
            {
                return Ok(());
            }
        }
        note("gyrolat watch: the daemon closed the connection; reconnecting\n");
        std::thread::sleep(RECONNECT);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_names_what_the_device_says_is_wrong() {
        let line = r#"{"class":"LATITUDE","time":"t","status":"fault","faults":["sensor_status"],
            "device":{"kind":"kvh1750","invalid":["gyro_z"],"status_word":115,"temperature_c":71.0,
            "bit":{"passed":false,"message":"bit","failed_tests":[11]}}}"#;
        let r: Latitude = serde_json::from_str(line).unwrap();
        let text = render(&r);
        assert!(
            text.contains("faults sensor_status  invalid gyro_z"),
            "{text}"
        );
        assert!(text.contains("BIT failed tests 11  71.0 °C"), "{text}");
    }
}
