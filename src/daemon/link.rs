//! What the daemon knows of its source, which the estimator's status takes in: open, gone
//! silent (stale), closed, or a replay that has ended; and the frame counts over every
//! session (a device that is reopened gets a fresh decoder, whose counts start at zero). Pure:
//! the time comes in as an argument.

use crate::estimator::SourceState;
use crate::frame::FrameCounts;
use std::time::Duration;
use tokio::time::Instant;

/// The source as the daemon sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum State {
    /// Not open (yet, or again).
    Closed,
    /// Open; the last sign of life (opening or a valid sample) at `alive`; `fed` once a valid
    /// sample has come in this session.
    Open {
        alive: Instant,
        stale: bool,
        fed: bool,
    },
    /// A replay has ended: the final estimate is served unchanged.
    Ended,
}

/// What a change of the source asks of the estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[must_use]
pub(crate) enum Effect {
    /// Nothing.
    None,
    /// Average afresh: what happened while the device was away or silent is unknown (the base
    /// may have moved).
    Reset,
    /// Valid samples flow again after the source was stale.
    Revived,
}

/// The source's state and the frame counts since the daemon started.
#[derive(Clone, Debug)]
pub(crate) struct SourceLink {
    state: State,
    /// No valid sample for this long: stale.
    stale_after: Duration,
    /// Counts of the sessions that have ended.
    closed: FrameCounts,
    /// Counts of the session now.
    current: FrameCounts,
}

impl SourceLink {
    /// A source not yet open.
    pub(crate) fn new(stale_after: Duration) -> SourceLink {
        SourceLink {
            state: State::Closed,
            stale_after,
            closed: FrameCounts::default(),
            current: FrameCounts::default(),
        }
    }

    /// The source opened (or a replay started) at `now`.
    pub(crate) fn opened(&mut self, now: Instant) {
        if self.state != State::Ended {
            self.state = State::Open {
                alive: now,
                stale: false,
                fed: false,
            };
        }
    }

    /// The source sent records at `now` (some of them samples, if `samples`), with its
    /// decoder's running counts.
    pub(crate) fn records(&mut self, samples: bool, counts: FrameCounts, now: Instant) -> Effect {
        if self.state == State::Ended {
            return Effect::None;
        }
        self.current = counts;
        match &mut self.state {
            State::Open { alive, stale, fed } if samples => {
                let revived = std::mem::replace(stale, false);
                *alive = now;
                *fed = true;
                if revived {
                    Effect::Revived
                } else {
                    Effect::None
                }
            }
            _ => Effect::None,
        }
    }

    /// The source closed with its decoder's final counts; it will be tried again. `Reset` if
    /// the session gave samples: a session that gave none added nothing to average afresh
    /// from, and a window carried over a restart (`[state]`) stays for the device to come.
    pub(crate) fn closed(&mut self, counts: FrameCounts) -> Effect {
        let fed = matches!(self.state, State::Open { fed: true, .. });
        if self.state == State::Ended {
            return Effect::None;
        }
        self.current = counts;
        self.end_session();
        self.state = State::Closed;
        if fed { Effect::Reset } else { Effect::None }
    }

    /// A replay reached its end with these counts: nothing more will come, and the estimate
    /// stays as it is.
    pub(crate) fn ended(&mut self, counts: FrameCounts) {
        if self.state != State::Ended {
            self.current = counts;
            self.state = State::Ended;
        }
    }

    /// The source is being restarted (a reload changed it): the session's counts join the
    /// totals and the source counts as closed until it opens again.
    pub(crate) fn restart(&mut self) {
        self.end_session();
        self.state = State::Closed;
    }

    fn end_session(&mut self) {
        self.closed += &self.current;
        self.current = FrameCounts::default();
    }

    /// When the source goes stale if no valid sample comes before: `None` unless it is open
    /// and not stale already.
    pub(crate) fn stale_at(&self) -> Option<Instant> {
        match self.state {
            State::Open {
                alive,
                stale: false,
                ..
            } => Some(alive + self.stale_after),
            _ => None,
        }
    }

    /// Whether the source has gone stale by `now`; `Reset` the moment it does, if it had given
    /// samples (an IMU still booting behind an open port has not: a window carried over a
    /// restart waits for it, and its probation tells whether the base moved meanwhile).
    pub(crate) fn check_stale(&mut self, now: Instant) -> Effect {
        match &mut self.state {
            State::Open {
                alive,
                stale: stale @ false,
                fed,
            } if now.saturating_duration_since(*alive) >= self.stale_after => {
                *stale = true;
                if *fed { Effect::Reset } else { Effect::None }
            }
            _ => Effect::None,
        }
    }

    /// The stale time, on a reload.
    pub(crate) fn set_stale_after(&mut self, stale_after: Duration) {
        self.stale_after = stale_after;
    }

    /// The source's state as the estimator takes it ([`Estimator::set_source`]): a replay that
    /// has ended counts as open (its last estimate stands).
    ///
    /// [`Estimator::set_source`]: crate::estimator::Estimator::set_source
    pub(crate) fn source(&self) -> SourceState {
        match self.state {
            State::Closed => SourceState::Closed,
            State::Open { stale: true, .. } => SourceState::Silent,
            State::Open { .. } | State::Ended => SourceState::Open,
        }
    }

    /// Frame counts since the daemon started, over every session.
    pub(crate) fn frames(&self) -> FrameCounts {
        let mut c = self.closed;
        c += &self.current;
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(good: u64) -> FrameCounts {
        FrameCounts {
            good,
            ..FrameCounts::default()
        }
    }

    /// The clock is tokio's, paused: time moves only when the test says.
    #[tokio::test(start_paused = true)]
    async fn silence_makes_the_source_stale_and_samples_revive_it() {
        let mut link = SourceLink::new(Duration::from_secs(1));
        assert_eq!(link.stale_at(), None);
        assert_eq!(link.source(), SourceState::Closed);
        link.opened(Instant::now());
        let opened = Instant::now();
        assert_eq!(link.stale_at(), Some(opened + Duration::from_secs(1)));
        assert_eq!(link.source(), SourceState::Open);

        // Samples keep it alive; records without samples (only bad frames) do not.
        tokio::time::advance(Duration::from_millis(600)).await;
        assert_eq!(link.records(true, counts(10), Instant::now()), Effect::None);
        tokio::time::advance(Duration::from_millis(600)).await;
        assert_eq!(link.check_stale(Instant::now()), Effect::None);
        assert_eq!(
            link.records(false, counts(10), Instant::now()),
            Effect::None
        );
        tokio::time::advance(Duration::from_millis(400)).await;
        assert_eq!(link.check_stale(Instant::now()), Effect::Reset);
        // Once: it is stale now, with nothing more to check until it revives.
        assert_eq!(link.check_stale(Instant::now()), Effect::None);
        assert_eq!(link.stale_at(), None);
        assert_eq!(link.source(), SourceState::Silent);

        assert_eq!(
            link.records(true, counts(11), Instant::now()),
            Effect::Revived
        );
        assert_eq!(link.source(), SourceState::Open);
        assert_eq!(link.frames().good, 11);
    }

    /// A session that never gave a sample (the IMU still booting, a wrong baud) asks for no
    /// reset: there is nothing of it to forget.
    #[tokio::test(start_paused = true)]
    async fn a_session_without_samples_resets_nothing() {
        let mut link = SourceLink::new(Duration::from_secs(1));
        link.opened(Instant::now());
        tokio::time::advance(Duration::from_secs(2)).await;
        assert_eq!(link.check_stale(Instant::now()), Effect::None);
        assert_eq!(link.source(), SourceState::Silent);
        assert_eq!(link.closed(counts(0)), Effect::None);
        assert_eq!(link.source(), SourceState::Closed);
    }

    #[tokio::test(start_paused = true)]
    async fn counts_add_up_over_sessions_and_a_closed_source_has_no_data() {
        let mut link = SourceLink::new(Duration::from_secs(1));
        link.opened(Instant::now());
        assert_eq!(link.records(true, counts(5), Instant::now()), Effect::None);
        assert_eq!(link.records(true, counts(7), Instant::now()), Effect::None);
        assert_eq!(link.frames().good, 7);
        // Unplugged: the decoder's final counts join the totals, the estimate goes.
        assert_eq!(link.closed(counts(8)), Effect::Reset);
        assert_eq!(link.source(), SourceState::Closed);
        assert_eq!(link.stale_at(), None);
        tokio::time::advance(Duration::from_secs(10)).await;
        assert_eq!(link.check_stale(Instant::now()), Effect::None);
        // Plugged in again: a fresh decoder counts from zero.
        link.opened(Instant::now());
        assert_eq!(link.records(true, counts(3), Instant::now()), Effect::None);
        assert_eq!(link.frames().good, 11);
        // A reload restarts the source: counts are kept.
        link.restart();
        assert_eq!(link.frames().good, 11);
        assert_eq!(link.source(), SourceState::Closed);
    }

    #[tokio::test(start_paused = true)]
    async fn an_ended_replay_serves_its_final_estimate_for_ever() {
        let mut link = SourceLink::new(Duration::from_secs(1));
        link.opened(Instant::now());
        assert_eq!(
            link.records(true, counts(100), Instant::now()),
            Effect::None
        );
        link.ended(counts(101));
        tokio::time::advance(Duration::from_secs(3600)).await;
        assert_eq!(link.check_stale(Instant::now()), Effect::None);
        assert_eq!(link.source(), SourceState::Open);
        // Nothing that comes late changes it.
        assert_eq!(link.closed(counts(0)), Effect::None);
        link.opened(Instant::now());
        assert_eq!(link.records(true, counts(0), Instant::now()), Effect::None);
        assert_eq!(link.frames().good, 101);
    }
}
