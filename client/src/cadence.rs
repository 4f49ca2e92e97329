//! [`Cadence`]: when reports came, to tell a daemon that hangs from one that reports seldom.

use crate::Report;
use std::time::Duration;
use tokio::time::Instant;

/// How long the daemon may go without a report, at least, before [`Cadence::silent`] calls it
/// silent: three report spacings, as last seen, if longer.
pub const SILENT_AFTER: Duration = Duration::from_secs(5);

/// When the latest report came, and the time between the last two: a bridge's view of the
/// daemon's pace. Pure: the caller gives the time.
#[derive(Clone, Debug, Default)]
pub struct Cadence {
    last: Option<(String, Instant)>,
    spacing: Duration,
}

impl Cadence {
    /// Notes `report`, seen at `now`, if it is new (another `time` than the last one's); true
    /// when it is.
    pub fn note(&mut self, report: &Report, now: Instant) -> bool {
        if self.last.as_ref().is_some_and(|(t, _)| *t == report.time) {
            return false;
        }
        if let Some((_, at)) = &self.last {
            self.spacing = now.saturating_duration_since(*at);
        }
        self.last = Some((report.time.clone(), now));
        true
    }

    /// The time between the last two reports (zero before the second).
    pub fn spacing(&self) -> Duration {
        self.spacing
    }

    /// How old the latest report is at `now`; `None` before the first.
    pub fn age(&self, now: Instant) -> Option<Duration> {
        self.last
            .as_ref()
            .map(|(_, at)| now.saturating_duration_since(*at))
    }

    /// How long since the last report at `now`, if longer than the daemon's silence may be:
    /// [`SILENT_AFTER`], or three spacings if longer.
    pub fn silent(&self, now: Instant) -> Option<Duration> {
        self.age(now)
            .filter(|a| *a > SILENT_AFTER.max(self.spacing * 3))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(time: &str) -> Report {
        let line = format!(r#"{{"class":"LATITUDE","time":"{time}","status":"converging"}}"#);
        serde_json::from_str(&line).unwrap()
    }

    #[test]
    fn silent_after_three_spacings_or_five_seconds() {
        let t0 = Instant::now();
        let mut c = Cadence::default();
        assert!(c.silent(t0).is_none());
        assert!(c.note(&report("a"), t0));
        assert!(
            !c.note(&report("a"), t0 + Duration::from_secs(1)),
            "the same report"
        );
        assert!(c.note(&report("b"), t0 + Duration::from_secs(3)));
        assert_eq!(c.spacing(), Duration::from_secs(3));
        assert!(c.silent(t0 + Duration::from_secs(12)).is_none());
        assert_eq!(
            c.silent(t0 + Duration::from_secs(13)),
            Some(Duration::from_secs(10))
        );
        let mut fast = Cadence::default();
        fast.note(&report("a"), t0);
        fast.note(&report("b"), t0 + Duration::from_millis(100));
        assert!(fast.silent(t0 + Duration::from_secs(5)).is_none());
        assert!(fast.silent(t0 + Duration::from_secs(6)).is_some());
    }
}
