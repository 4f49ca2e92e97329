//! The GNSS cross-check (`[gnss]`): gpsd's fixes beside the inertial latitude. A spoofer can
//! move a GNSS position but not the Earth's rotation, so a GNSS latitude far outside the
//! inertial one's σ says the GNSS is wrong, never the other way round: the cross-check is
//! reported (`gnss` in every report) and logged, and is no fault of the inertial estimate.
//!
//! [`run`] is gpsd's client, an async edge: TCP to gpsd, `?WATCH` for JSON, each `TPV` with a
//! latitude (mode 2 or 3) as the latest [`Fix`]; reconnecting every second when gpsd goes away,
//! restarts or sends what it should not. [`report`] is pure.

use crate::estimator::{Estimate, Status};
use gyrolat_proto::Gnss;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::sync::watch;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// A fix is shown while it is at most this old, seconds.
pub(crate) const MAX_AGE_S: f64 = 10.0;
/// Consistent when the difference is at most this many combined σ.
pub(crate) const CONSISTENT_Z: f64 = 4.0;
/// Metres per degree of latitude (the meridian's mean; within 0.6 % anywhere), to take gpsd's
/// `epy` into degrees.
const M_PER_DEG: f64 = 111_132.0;
/// The longest line taken from gpsd (its `SKY` reports with many satellites run to a few KiB).
const MAX_LINE: u64 = 64 * 1024;
/// How often gpsd is tried again after it went away.
const RETRY: Duration = Duration::from_secs(1);
/// How long a connection may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// gpsd's latest fix with a latitude.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Fix {
    /// Latitude, degrees.
    pub(crate) lat_deg: f64,
    /// gpsd's latitude error estimate, metres, where it gives one.
    pub(crate) epy_m: Option<f64>,
    /// When it came, on the monotonic clock: a step of the wall clock (NTP, an operator) must
    /// make a fix neither stale nor fresh.
    pub(crate) received: Instant,
}

/// The report's `gnss` for `fix` beside the estimate `e` at `now`; `None` for a fix over
/// [`MAX_AGE_S`] old.
pub(crate) fn report(fix: &Fix, e: &Estimate, now: Instant) -> Option<Gnss> {
    let age_s = now.saturating_duration_since(fix.received).as_secs_f64();
    if age_s > MAX_AGE_S {
        return None;
    }
    let diff_deg = e.lat_deg.map(|lat| fix.lat_deg - lat);
    let gnss_sigma_deg = fix.epy_m.unwrap_or(0.0) / M_PER_DEG;
    let z = match (diff_deg, e.sigma_deg) {
        (Some(d), Some(s)) if s > 0.0 || gnss_sigma_deg > 0.0 => {
            Some(d / (s.powi(2) + gnss_sigma_deg.powi(2)).sqrt())
        }
        _ => None,
    };
    let consistent = match (e.status, z) {
        (Status::Converged, Some(z)) => Some(z.abs() <= CONSISTENT_Z),
        _ => None,
    };
    Some(Gnss {
        lat_deg: fix.lat_deg,
        diff_deg,
        z,
        consistent,
        age_s,
    })
}

/// A fix from one line of gpsd's JSON, if it is a `TPV` with a latitude.
fn fix_of(line: &[u8], now: Instant) -> Option<Fix> {
    #[derive(serde::Deserialize)]
    struct Tpv {
        class: String,
        #[serde(default)]
        mode: u8,
        lat: Option<f64>,
        epy: Option<f64>,
    }
    let t: Tpv = serde_json::from_slice(line).ok()?;
    let lat_deg = t.lat.filter(|l| l.is_finite() && l.abs() <= 90.0)?;
    (t.class == "TPV" && t.mode >= 2).then_some(Fix {
        lat_deg,
        epy_m: t.epy.filter(|e| e.is_finite() && *e >= 0.0),
        received: now,
    })
}

/// An episode of the GNSS disagreeing with the inertial latitude: its start and its end are
/// logged once each, a warning and not a fault of the estimate.
#[derive(Debug, Default)]
pub(crate) struct Episode {
    inconsistent: bool,
}

impl Episode {
    /// Looks at the latest fix beside the estimate, and logs an episode's start or end.
    pub(crate) fn look(&mut self, fix: Option<Fix>, e: &Estimate) {
        // No fix (gpsd gone, a stale fix): the episode, if any, is over; the next disagreement
        // is news again.
        let Some(g) = fix.and_then(|f| report(&f, e, Instant::now())) else {
            self.inconsistent = false;
            return;
        };
        match g.consistent {
            Some(false) if !self.inconsistent => {
                self.inconsistent = true;
                tracing::warn!(
                    "gnss: the GNSS latitude {:.4}° is {:+.4}° from the inertial {:.4}° ± {:.4}° \
                     ({:.1} σ): the GNSS is not to be trusted (jammed, spoofed or a bad fix); \
                     the inertial estimate goes on",
                    g.lat_deg,
                    g.diff_deg.unwrap_or(f64::NAN),
                    e.lat_deg.unwrap_or(f64::NAN),
                    e.sigma_deg.unwrap_or(f64::NAN),
                    g.z.unwrap_or(f64::NAN),
                );
            }
            Some(true) if self.inconsistent => {
                self.inconsistent = false;
                tracing::info!(
                    "gnss: the GNSS latitude {:.4}° agrees with the inertial one again",
                    g.lat_deg
                );
            }
            _ => {}
        }
    }
}

/// Follows gpsd at `address` (`host:port`) until cancelled: each fix goes into `fixes`, and
/// `None` whenever the connection is lost. Logged once per outage. The task owns `fixes`, and
/// the daemon gives each task a channel of its own, so a task being stopped cannot publish
/// into its successor's: what it sends after the stop goes to no one.
pub(crate) async fn run(
    address: String,
    fixes: watch::Sender<Option<Fix>>,
    cancel: CancellationToken,
) {
    let mut in_outage = false;
    loop {
        let why = tokio::select! {
            _ = cancel.cancelled() => return,
            why = session(&address, &fixes, &mut in_outage) => why,
        };
        fixes.send_replace(None);
        if !in_outage {
            tracing::warn!("gnss: gpsd at {address}: {why}; trying again every {RETRY:?}");
            in_outage = true;
        }
        tokio::select! {
            _ = cancel.cancelled() => return,
            _ = tokio::time::sleep(RETRY) => {}
        }
    }
}

/// One connection to gpsd, until it fails; what failed.
async fn session(
    address: &str,
    fixes: &watch::Sender<Option<Fix>>,
    in_outage: &mut bool,
) -> std::io::Error {
    use std::io::{Error, ErrorKind};
    let stream = match tokio::time::timeout(
        CONNECT_TIMEOUT,
        tokio::net::TcpStream::connect(address),
    )
    .await
    {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => return e,
        Err(_) => return Error::new(ErrorKind::TimedOut, "no connection within 5 s"),
    };
    let (r, mut w) = stream.into_split();
    if let Err(e) = w
        .write_all(b"?WATCH={\"enable\":true,\"json\":true};\n")
        .await
    {
        return e;
    }
    if *in_outage {
        tracing::info!("gnss: gpsd at {address}: connected again");
        *in_outage = false;
    } else {
        tracing::info!("gnss: following gpsd at {address}");
    }
    let mut reader = BufReader::new(r);
    let mut line = Vec::new();
    loop {
        line.clear();
        let n = match (&mut reader)
            .take(MAX_LINE)
            .read_until(b'\n', &mut line)
            .await
        {
            Ok(n) => n,
            Err(e) => return e,
        };
        if n == 0 {
            return Error::new(ErrorKind::UnexpectedEof, "gpsd closed the connection");
        }
        if line.last() != Some(&b'\n') {
            // Over the limit (no JSON of gpsd's is that long, so this is not gpsd), or the end
            // of the stream in the middle of a line.
            return if n as u64 == MAX_LINE {
                Error::new(ErrorKind::InvalidData, "a line over 64 KiB")
            } else {
                Error::new(
                    ErrorKind::UnexpectedEof,
                    "gpsd closed the connection mid-line",
                )
            };
        }
        // Anything but a TPV with a latitude (VERSION, DEVICES, SKY, garbage) is passed over.
        if let Some(fix) = fix_of(&line, Instant::now()) {
            fixes.send_replace(Some(fix));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn converged(lat: f64, sigma: f64) -> Estimate {
        Estimate {
            status: Status::Converged,
            lat_deg: Some(lat),
            sigma_deg: Some(sigma),
            ..Estimate::EMPTY
        }
    }

    #[test]
    fn gpsd_s_tpv_lines_give_fixes_and_the_rest_none() {
        let t = Instant::now();
        let tpv = br#"{"class":"TPV","device":"udp://127.0.0.1:1","mode":3,"lat":50.45,"lon":30.5,"epy":12.5}"#;
        assert_eq!(
            fix_of(tpv, t),
            Some(Fix {
                lat_deg: 50.45,
                epy_m: Some(12.5),
                received: t
            })
        );
        for other in [
            &br#"{"class":"TPV","mode":1}"#[..],
            br#"{"class":"TPV","mode":3,"lat":95.0}"#,
            br#"{"class":"SKY","lat":50.0,"mode":3}"#,
            br#"{"class":"VERSION","release":"3.22"}"#,
            b"\xff garbage",
            b"",
        ] {
            assert_eq!(fix_of(other, t), None, "{}", String::from_utf8_lossy(other));
        }
    }

    #[test]
    fn the_cross_check_is_the_difference_over_the_combined_sigma() {
        let at = Instant::now() + Duration::from_secs(100);
        let fix = |lat: f64, epy_m: Option<f64>| Fix {
            lat_deg: lat,
            epy_m,
            received: at - Duration::from_secs(2),
        };
        let g = report(&fix(50.46, None), &converged(50.45, 0.02), at).unwrap();
        assert!((g.diff_deg.unwrap() - 0.01).abs() < 1e-12);
        assert!((g.z.unwrap() - 0.5).abs() < 1e-9);
        assert_eq!((g.consistent, g.age_s), (Some(true), 2.0));
        // A spoofed fix 2.45° south: far outside.
        let g = report(&fix(48.0, Some(5.0)), &converged(50.45, 0.02), at).unwrap();
        assert_eq!(g.consistent, Some(false));
        assert!((g.diff_deg.unwrap() + 2.45).abs() < 1e-12);
        // gpsd's own σ counts: 4 km of epy makes 0.05° agree with a σ of 0.001°.
        let g = report(&fix(50.5, Some(4000.0)), &converged(50.45, 0.001), at).unwrap();
        assert_eq!(g.consistent, Some(true));
        // Not converged yet: no verdict; no estimate: no difference.
        let converging = Estimate {
            status: Status::Converging,
            ..converged(50.45, 0.3)
        };
        assert_eq!(
            report(&fix(48.0, None), &converging, at)
                .unwrap()
                .consistent,
            None
        );
        let g = report(&fix(48.0, None), &Estimate::EMPTY, at).unwrap();
        assert_eq!((g.diff_deg, g.z, g.consistent), (None, None, None));
        // Too old a fix is not shown.
        let old = Fix {
            received: at - Duration::from_secs(11),
            ..fix(50.45, None)
        };
        assert_eq!(report(&old, &converged(50.45, 0.02), at), None);
    }
}
