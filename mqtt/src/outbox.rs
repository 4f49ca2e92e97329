//! What the bridge has to publish, and when: pure (the caller gives the time), so that "only
//! the newest is kept" and the throttle are tested without a broker.
//!
//! The outbox holds the newest report, the newest converged one (`fix`) and the status, each
//! with a flag saying the broker has not had it yet. However long the broker is away, that is
//! all it holds: an outage costs no memory, and on the broker's return the newest goes out.

use gyrolat_client::{Cadence, Report, Status};
use std::time::Duration;
use tokio::time::Instant;

/// The least MQTT 5 message expiry of a `latitude`: a subscriber never gets one older than its
/// expiry, which is three times the spacing of the reports (the larger of `interval_s` and the
/// daemon's own), and at least this.
pub const MIN_EXPIRY: Duration = Duration::from_secs(5);

/// `<prefix>/<id>/status`'s text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Online {
    /// The bridge and the daemon both report.
    Online,
    /// The bridge runs but the daemon is away (not there yet, gone, or silent).
    DaemonUnreachable,
    /// The bridge is gone: its last will, and what it publishes at a clean stop.
    Offline,
}

impl Online {
    /// The payload.
    pub fn text(self) -> &'static str {
        match self {
            Online::Online => "online",
            Online::DaemonUnreachable => "daemon_unreachable",
            Online::Offline => "offline",
        }
    }
}

/// One message to publish: retained, QoS 1.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// The topic's last level: `latitude`, `fix` or `status`.
    pub leaf: &'static str,
    /// The payload: a report's JSON, or the status' text.
    pub payload: String,
    /// The MQTT 5 message expiry, seconds; `None`: none.
    pub expiry_s: Option<u32>,
}

/// The newest of each topic, and what the broker has not had yet.
#[derive(Debug)]
pub struct Outbox {
    interval: Duration,
    /// The newest report, when it came, and whether it is still to be published.
    latest: Option<(Report, Instant)>,
    latest_due: bool,
    /// The newest converged report, and whether it is still to be published.
    fix: Option<Report>,
    fix_due: bool,
    status: Online,
    status_due: bool,
    /// When the report of the last `latitude` that went out came, and its status: a change of
    /// status goes at once.
    sent: Option<(Instant, Status)>,
    /// The daemon's pace: the time between its last two reports, and its silence.
    cadence: Cadence,
}

impl Outbox {
    /// An empty outbox for `interval_s` (0: every report), the daemon not yet there.
    pub fn new(interval: Duration) -> Outbox {
        Outbox {
            interval,
            latest: None,
            latest_due: false,
            fix: None,
            fix_due: false,
            status: Online::DaemonUnreachable,
            status_due: true,
            sent: None,
            cadence: Cadence::default(),
        }
    }

    /// The status as it is now.
    pub fn status(&self) -> Online {
        self.status
    }

    fn set_status(&mut self, s: Online) {
        if self.status != s {
            (self.status, self.status_due) = (s, true);
        }
    }

    /// A report from the daemon, at `now`: it replaces the one before, published or not.
    pub fn report(&mut self, r: Report, now: Instant) {
        self.cadence.note(&r, now);
        if r.estimate.status == Status::Converged {
            (self.fix, self.fix_due) = (Some(r.clone()), true);
        }
        (self.latest, self.latest_due) = (Some((r, now)), true);
        self.set_status(Online::Online);
    }

    /// The daemon went away (or was not reached).
    pub fn daemon_away(&mut self) {
        self.set_status(Online::DaemonUnreachable);
    }

    /// Marks the daemon away if connected but silent (gyrolat-client's [`Cadence::silent`]: 5 s,
    /// or three report spacings if longer); true when that changed the status.
    pub fn check_silent(&mut self, now: Instant) -> bool {
        if self.status == Online::Online && self.cadence.silent(now).is_some() {
            self.daemon_away();
            return true;
        }
        false
    }

    /// A new session with the broker (it may have lost everything): all of it is due again.
    pub fn connected(&mut self) {
        self.status_due = true;
        self.latest_due = self.latest.is_some();
        self.fix_due = self.fix.is_some();
        self.sent = None;
    }

    /// The expiry of a `latitude` published `age` after its report came.
    fn expiry(&self, age: Duration) -> Option<u32> {
        let whole = MIN_EXPIRY.max(self.cadence.spacing().max(self.interval) * 3);
        let left = whole.checked_sub(age)?.as_secs_f64().ceil();
        (left >= 1.0).then_some(left as u32)
    }

    /// What is to be published at `now`, oldest concern first (status, then fix, then
    /// latitude); [`Self::sent`] once each has gone.
    pub fn due(&self, now: Instant) -> Vec<Message> {
        let mut out = Vec::new();
        if self.status_due {
            out.push(Message {
                leaf: "status",
                payload: self.status.text().into(),
                expiry_s: None,
            });
        }
        let mut latitude = None;
        if let (true, Some((r, at))) = (self.latest_due, &self.latest) {
            let throttled = self.sent.is_some_and(|(t, s)| {
                s == r.estimate.status && now.saturating_duration_since(t) < self.interval
            });
            if let (false, Some(e)) = (throttled, self.expiry(now.saturating_duration_since(*at))) {
                latitude = Some(Message {
                    leaf: "latitude",
                    payload: json(r),
                    expiry_s: Some(e),
                });
            }
        }
        // The fix keeps to the latitude's pace: held while a latitude waits out the interval.
        if let (true, Some(f)) = (self.fix_due, &self.fix)
            && (latitude.is_some() || !self.latest_due)
        {
            out.push(Message {
                leaf: "fix",
                payload: json(f),
                expiry_s: None,
            });
        }
        out.extend(latitude);
        out
    }

    /// When a `latitude` held by the interval is due: the end of the interval, if one waits.
    pub fn held_until(&self) -> Option<Instant> {
        let (Some((r, _)), Some((t, s))) = (&self.latest, self.sent) else {
            return None;
        };
        (self.latest_due && s == r.estimate.status).then_some(t + self.interval)
    }

    /// `m` has gone to the broker.
    pub fn sent(&mut self, m: &Message) {
        match m.leaf {
            "status" => self.status_due = false,
            "fix" => self.fix_due = false,
            _ => {
                self.latest_due = false;
                // The interval runs from when that report came, not from when it went: a held
                // one going late does not push the next one later still.
                if let Some((r, at)) = &self.latest {
                    self.sent = Some((*at, r.estimate.status));
                }
            }
        }
    }

    /// Whether a `latitude` that is still expected would be too old to publish now: it is
    /// dropped (a subscriber must not see a stale value as current).
    pub fn drop_stale(&mut self, now: Instant) {
        if let Some((_, at)) = &self.latest
            && self.expiry(now.saturating_duration_since(*at)).is_none()
        {
            self.latest_due = false;
        }
    }
}

/// A report as the socket's line has it: the same keys and values (fields this version does
/// not know included, as they came).
pub fn json(r: &Report) -> String {
    serde_json::to_string(r).expect("a report serialises")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(status: &str, time: &str) -> Report {
        let line = format!(
            r#"{{"class":"LATITUDE","time":"{time}","status":"{status}","lat_deg":50.45,"sigma_deg":0.02,"window_s":60.0,"extra_key":[1,2]}}"#
        );
        serde_json::from_str(&line).unwrap()
    }

    fn leaves(m: &[Message]) -> Vec<&str> {
        m.iter().map(|m| m.leaf).collect()
    }

    fn send_all(o: &mut Outbox, now: Instant) -> Vec<Message> {
        let due = o.due(now);
        for m in &due {
            o.sent(m);
        }
        due
    }

    #[test]
    fn only_the_newest_waits_for_the_broker() {
        let t0 = Instant::now();
        let mut o = Outbox::new(Duration::ZERO);
        for i in 0..10_000 {
            o.report(
                report("converging", &format!("t{i}")),
                t0 + Duration::from_millis(i),
            );
        }
        o.report(report("converged", "fix1"), t0 + Duration::from_secs(10));
        o.report(report("converging", "last"), t0 + Duration::from_secs(10));
        let now = t0 + Duration::from_secs(10);
        let due = send_all(&mut o, now);
        assert_eq!(leaves(&due), ["status", "fix", "latitude"]);
        assert_eq!(due[0].payload, "online");
        assert!(
            due[1].payload.contains("\"time\":\"fix1\""),
            "{}",
            due[1].payload
        );
        assert!(due[2].payload.contains("\"time\":\"last\""));
        assert!(o.due(now).is_empty());
    }

    #[test]
    fn the_json_is_the_socket_line_s() {
        let r = report("converged", "2026-12-25T09:00:00.000Z");
        let v: serde_json::Value = serde_json::from_str(&json(&r)).unwrap();
        assert_eq!(v["extra_key"], serde_json::json!([1, 2]));
        assert_eq!(v["lat_deg"], 50.45);
        assert_eq!(v["class"], "LATITUDE");
    }

    #[test]
    fn the_interval_throttles_but_a_new_status_goes_at_once() {
        let t0 = Instant::now();
        let mut o = Outbox::new(Duration::from_secs(10));
        o.report(report("converging", "a"), t0);
        assert_eq!(leaves(&send_all(&mut o, t0)), ["status", "latitude"]);
        let t1 = t0 + Duration::from_secs(1);
        o.report(report("converging", "b"), t1);
        assert!(o.due(t1).is_empty(), "within the interval");
        let t2 = t0 + Duration::from_secs(2);
        o.report(report("converged", "c"), t2);
        assert_eq!(leaves(&send_all(&mut o, t2)), ["fix", "latitude"]);
        o.report(report("converged", "c2"), t2 + Duration::from_secs(1));
        assert!(
            o.due(t2 + Duration::from_secs(1)).is_empty(),
            "the fix too waits"
        );
        assert_eq!(o.held_until(), Some(t2 + Duration::from_secs(10)));
        assert_eq!(
            leaves(&o.due(t2 + Duration::from_secs(10))),
            ["fix", "latitude"]
        );
        let t3 = t2 + Duration::from_secs(10);
        o.report(report("converged", "d"), t3);
        assert_eq!(leaves(&send_all(&mut o, t3)), ["fix", "latitude"]);
    }

    #[test]
    fn the_expiry_is_three_spacings_and_a_stale_latitude_is_not_sent() {
        let t0 = Instant::now();
        let mut o = Outbox::new(Duration::ZERO);
        o.report(report("converging", "a"), t0);
        o.report(report("converging", "b"), t0 + Duration::from_secs(4));
        let now = t0 + Duration::from_secs(4);
        let lat = send_all(&mut o, now).pop().unwrap();
        assert_eq!((lat.leaf, lat.expiry_s), ("latitude", Some(12)));
        // The broker was away for 20 s: the report is older than its expiry.
        o.connected();
        let later = now + Duration::from_secs(20);
        o.drop_stale(later);
        assert_eq!(leaves(&o.due(later)), ["status"]);
        // A slow interval sets the spacing; the least expiry is MIN_EXPIRY.
        let mut o = Outbox::new(Duration::from_secs(30));
        o.report(report("converging", "a"), t0);
        assert_eq!(o.due(t0).pop().unwrap().expiry_s, Some(90));
        let mut o = Outbox::new(Duration::ZERO);
        o.report(report("converging", "a"), t0);
        assert_eq!(o.due(t0).pop().unwrap().expiry_s, Some(5));
    }

    #[test]
    fn a_silent_daemon_is_away_and_a_report_brings_it_back() {
        let t0 = Instant::now();
        let mut o = Outbox::new(Duration::ZERO);
        assert_eq!(o.status(), Online::DaemonUnreachable);
        o.report(report("converging", "a"), t0);
        o.report(report("converging", "b"), t0 + Duration::from_secs(1));
        send_all(&mut o, t0 + Duration::from_secs(1));
        assert!(!o.check_silent(t0 + Duration::from_secs(5)));
        assert!(o.check_silent(t0 + Duration::from_secs(7)));
        assert_eq!(
            o.due(t0 + Duration::from_secs(7))[0].payload,
            "daemon_unreachable"
        );
        o.report(report("converging", "c"), t0 + Duration::from_secs(8));
        assert_eq!(o.due(t0 + Duration::from_secs(8))[0].payload, "online");
    }
}
