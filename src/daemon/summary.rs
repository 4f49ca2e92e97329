//! The daemon's one-line summary of a report, for the log and systemd's `STATUS=`.

use crate::estimator::{Fault, Status};
use crate::publish::nmea::NmeaCounts;
use crate::publish::protocol::Snapshot;
use std::sync::atomic::Ordering;

/// The summary, the clients served, and what `[nmea]` (if on) has written and lost.
pub(super) fn status_line(snap: &Snapshot, clients: usize, nmea: Option<&NmeaCounts>) -> String {
    let mut line = format!("{}; {clients} clients", describe(snap));
    if let Some(c) = nmea {
        line += &format!(
            "; nmea {} sentences written, {} lost",
            c.written.load(Ordering::Relaxed),
            c.lost.load(Ordering::Relaxed)
        );
    }
    line
}

/// A readable one-line summary of a snapshot.
pub(super) fn describe(s: &Snapshot) -> String {
    let e = &s.estimate;
    let mut out = e.status.to_string();
    if let (Some(lat), Some(sigma)) = (e.lat_deg, e.sigma_deg) {
        out += &format!(" {lat:.4}° ±{sigma:.4}°");
    }
    out += &format!(", window {:.0} s", e.window_s);
    if let Some(eta) = e.eta_s.filter(|_| e.status == Status::Converging) {
        out += &format!(", eta {eta:.0} s");
    }
    let faults: Vec<&str> = e.faults.iter().map(|f| f.as_str()).collect();
    if !faults.is_empty() {
        out += &format!(", faults {}", faults.join(","));
    }
    // What the device itself says is wrong, so that the journal names it.
    if e.faults.contains(Fault::SensorStatus)
        && let Some(h) = &s.device
    {
        let invalid: Vec<&str> = h.invalid().collect();
        if !invalid.is_empty() {
            out += &format!(" ({} invalid)", invalid.join(","));
        }
        if let Some(bit) = h.bit().filter(|b| !b.ok) {
            let failed: Vec<String> = bit.failed_tests().map(|t| t.to_string()).collect();
            out += &format!(" (BIT failed tests {})", failed.join(","));
        }
    }
    out += &format!(
        ", frames good {} bad {} dropped {}",
        s.frames.good,
        s.frames.bad(),
        s.frames.lost()
    );
    if s.frames.lost() > 0 {
        // Which: gaps the decoder saw, and what the kernel dropped before the daemon read it.
        out += &format!(
            " ({} in gaps, {} by the kernel)",
            s.frames.dropped, s.frames.overrun
        );
    }
    out
}
