//! NMEA 0183 out (`[nmea]`, PROTOCOLS.md "NMEA 0183 out"): each interval, `HDT` and `THS` as a
//! gyrocompass sends them, and `$PGYL` with what they cannot say (the latitude, its σ, the
//! status, the heading's σ), on a serial port, for equipment that speaks NMEA and not our
//! socket. The sentences are made by [`sentences`], pure; [`run`] is the port's edge, opened and
//! retried as the input port is.

use super::protocol::Snapshot;
use crate::config::NmeaConfig;
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::watch;
use tokio::time::{Instant, MissedTickBehavior};
use tokio_util::sync::CancellationToken;

/// How often a port that is missing or went away is tried again.
const RETRY: Duration = Duration::from_secs(1);

/// `$` + `body` + `*` + the XOR of the body's bytes in two hex digits + CR LF.
pub(crate) fn sentence(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{sum:02X}\r\n")
}

/// The sentences for `s`: `HDT` (only while the heading is valid), `THS` (mode `A` when valid,
/// `S` when valid and the source is the simulator or a replay, `V` otherwise) and `$PGYL`.
pub(crate) fn sentences(s: &Snapshot, talker: &str, simulated: bool) -> Vec<String> {
    let e = &s.estimate;
    let valid = e.valid_heading_deg();
    let fixed =
        |v: Option<f64>, places: usize| v.map_or(String::new(), |x| format!("{x:.places$}"));
    let mut out = Vec::with_capacity(3);
    if let Some(h) = valid {
        out.push(sentence(&format!("{talker}HDT,{h:.2},T")));
    }
    let mode = match (valid, simulated) {
        (Some(_), true) => 'S',
        (Some(_), false) => 'A',
        (None, _) => 'V',
    };
    out.push(sentence(&format!(
        "{talker}THS,{},{mode}",
        fixed(e.heading_deg, 2)
    )));
    out.push(sentence(&format!(
        "PGYL,{},{},{},{}",
        fixed(e.lat_deg, 6),
        fixed(e.sigma_deg, 5),
        e.status.as_str(),
        fixed(e.heading_sigma_deg, 3),
    )));
    out
}

/// What the port has taken and what it could not, sentences, since the start.
#[derive(Debug, Default)]
pub(crate) struct NmeaCounts {
    /// Sentences written whole.
    pub(crate) written: AtomicU64,
    /// Sentences not written (or not whole): the port missing, gone, or not draining.
    pub(crate) lost: AtomicU64,
}

/// Writes the sentences of the latest snapshot every `config.interval` until cancelled. A port
/// that cannot be opened or fails is tried again every second, logged once per outage; what
/// could not be written meanwhile is counted in `counts`. It never waits on the port: the
/// descriptor is non-blocking, and a port that does not drain loses the sentences it has no
/// room for.
pub(crate) async fn run(
    config: NmeaConfig,
    simulated: bool,
    snapshot: watch::Receiver<Snapshot>,
    counts: Arc<NmeaCounts>,
    cancel: CancellationToken,
) {
    let name = config.device.display().to_string();
    let mut tick = tokio::time::interval(config.interval);
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut port: Option<Box<dyn Write + Send>> = None;
    let mut tried: Option<Instant> = None;
    let mut in_outage = false;
    loop {
        tokio::select! {
            _ = cancel.cancelled() => return,
            _ = tick.tick() => {}
        }
        if port.is_none() && tried.is_none_or(|t| t.elapsed() >= RETRY) {
            tried = Some(Instant::now());
            match open(&config) {
                Ok(p) => {
                    if in_outage {
                        tracing::info!("nmea: {name}: open again");
                    } else {
                        tracing::info!("nmea: writing to {name} at {} baud", config.baud);
                    }
                    (port, in_outage) = (Some(p), false);
                }
                Err(e) if !in_outage => {
                    tracing::warn!("nmea: {name}: cannot open ({e}); trying again every {RETRY:?}");
                    in_outage = true;
                }
                Err(_) => {}
            }
        }
        let lines = sentences(&snapshot.borrow(), &config.talker, simulated);
        let Some(p) = &mut port else {
            counts.lost.fetch_add(lines.len() as u64, Ordering::Relaxed);
            continue;
        };
        for (i, line) in lines.iter().enumerate() {
            match p.write(line.as_bytes()) {
                Ok(n) if n == line.len() => {
                    counts.written.fetch_add(1, Ordering::Relaxed);
                }
                // No room (a reader that does not drain, or a baud rate too slow for the
                // interval): this one is lost, or cut, and the next interval tries again.
                Ok(_) => {
                    counts.lost.fetch_add(1, Ordering::Relaxed);
                }
                // serialport's write polls with the port's timeout (0) first and says TimedOut
                // when there is no room; a plain non-blocking write says WouldBlock.
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    counts.lost.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) => {
                    tracing::warn!("nmea: {name}: closed ({e}); trying again every {RETRY:?}");
                    counts
                        .lost
                        .fetch_add((lines.len() - i) as u64, Ordering::Relaxed);
                    (port, in_outage) = (None, true);
                    break;
                }
            }
        }
    }
}

/// Opens the port raw at the configured rate (tokio-serial, as the input port), non-blocking.
fn open(config: &NmeaConfig) -> std::io::Result<Box<dyn Write + Send>> {
    let port = tokio_serial::new(config.device.to_string_lossy(), config.baud)
        .open_native()
        .map_err(std::io::Error::from)?;
    crate::port::serial::set_nonblocking(&port)?;
    Ok(Box::new(port))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::{Estimate, Status};

    fn converged(heading_sigma_deg: f64) -> Snapshot {
        Snapshot {
            estimate: Estimate {
                status: Status::Converged,
                lat_deg: Some(50.45),
                sigma_deg: Some(0.0213),
                heading_deg: Some(137.0),
                heading_sigma_deg: Some(heading_sigma_deg),
                ..Estimate::EMPTY
            },
            ..Snapshot::EMPTY
        }
    }

    #[test]
    fn the_checksum_is_the_xor_of_the_body() {
        // NMEA 0183's own example of a checksum: $GPGLL,5057.970,N,00146.110,E,142451,A*27.
        assert_eq!(
            sentence("GPGLL,5057.970,N,00146.110,E,142451,A"),
            "$GPGLL,5057.970,N,00146.110,E,142451,A*27\r\n"
        );
    }

    #[test]
    fn heading_sentences_follow_the_heading_s_validity() {
        let s = sentences(&converged(0.05), "HE", false);
        assert_eq!(s[0], sentence("HEHDT,137.00,T"));
        assert_eq!(s[1], sentence("HETHS,137.00,A"));
        assert_eq!(s[2], sentence("PGYL,50.450000,0.02130,converged,0.050"));
        assert_eq!(
            sentences(&converged(0.05), "HE", true)[1],
            sentence("HETHS,137.00,S")
        );
        // Too uncertain a heading: no HDT, THS not valid.
        let s = sentences(&converged(2.0), "HE", true);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0], sentence("HETHS,137.00,V"));
        // No estimate: THS without a heading, PGYL with empty fields.
        let s = sentences(&Snapshot::EMPTY, "GP", false);
        assert_eq!(s, [sentence("GPTHS,,V"), sentence("PGYL,,,no_data,")]);
        assert!(s.iter().all(|l| l.len() <= 82));
    }
}
