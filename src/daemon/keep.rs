//! What `[state]` keeps across a restart, and when it is written: the daemon's side of the
//! state file (`state.rs` is the file). At the start, a state file's window goes on if it is
//! young enough and the estimator takes it; its last converged result is kept, and shown
//! (`restored`) where the window does not go on.

use super::state::{Disk, Store, Stored};
use crate::config::StateConfig;
use crate::estimator::{Estimator, Status, Verdict};
use crate::publish::protocol::{self, Restored};
use std::time::{Duration, SystemTime};
use tokio::time::Instant;

/// How often the daemon looks whether `[state]` is due: it is written once the window has
/// changed by [`WINDOW_S`] of data (a kill loses at most that, and one look's worth of a
/// replay at speed), the status has changed, or [`EVERY`] has passed; and at a reset and at
/// the stop.
pub(super) const LOOK: Duration = Duration::from_millis(500);
/// Seconds of window data a kill may lose.
const WINDOW_S: f64 = 10.0;
/// The longest time between writes (the age a restart reads stays current).
const EVERY: Duration = Duration::from_secs(60);

/// `[state]` of a running daemon.
pub(super) struct Keeper {
    store: Store,
    /// The last converged result, to keep (this run's, or the one kept before it).
    kept: Option<Restored>,
    /// The kept result reports show, where the window did not go on.
    restored: Option<Restored>,
    /// The window's seconds and status at the last write, and its time.
    saved: (f64, Status, Instant),
}

impl Keeper {
    /// Opens `config.file` (written by `disk`) and takes up what it holds into `estimator`.
    pub(super) fn open(config: &StateConfig, disk: Disk, estimator: &mut Estimator) -> Keeper {
        let (store, stored) = Store::open(config, disk);
        let mut keeper = Keeper {
            store,
            kept: None,
            restored: None,
            saved: (0.0, Status::NoData, Instant::now()),
        };
        if let Some(stored) = stored {
            keeper.take_up(stored, config.resume, estimator);
        }
        keeper
    }

    fn take_up(&mut self, stored: Stored, resume: Duration, estimator: &mut Estimator) {
        self.kept = stored.converged;
        let age = protocol::unix_s(SystemTime::now()) - stored.written_unix_s;
        let resumed = match stored.checkpoint {
            None => {
                tracing::info!("state: no window kept (there was none); averaging starts afresh");
                false
            }
            // A clock set back, or a file from elsewhere: its age is unknown.
            Some(_) if age < -1.0 => {
                tracing::warn!(
                    "state: written {:.0} s in the future: not resumed (is the clock right?)",
                    -age
                );
                false
            }
            Some(_) if age > resume.as_secs_f64() => {
                tracing::info!(
                    "state: the window is {age:.0} s old, more than resume_s ({} s): not resumed",
                    resume.as_secs_f64()
                );
                false
            }
            Some(c) => match estimator.resume(c) {
                Ok(r) => {
                    tracing::info!(
                        "state: resumed {:.0} s of window ({age:.0} s old), on probation \
                         for the first {:.0} s of new data",
                        r.window_s,
                        r.probation_s
                    );
                    true
                }
                Err(e) => {
                    tracing::info!("state: not resumed: {e}");
                    false
                }
            },
        };
        if !resumed {
            self.restored = self.kept;
        }
    }

    /// The kept result that reports show, if any.
    pub(super) fn restored(&self) -> Option<Restored> {
        self.restored
    }

    /// The end of a resumed window's probation: logged; where the base had moved, the kept
    /// result is shown beside the fresh estimate.
    pub(super) fn verdict(&mut self, v: Verdict) {
        match v {
            Verdict::Kept { resumed_s } => {
                tracing::info!(
                    "state: the base has not moved; {resumed_s:.0} s of window carried over"
                );
            }
            Verdict::Tilted { deg, bound_deg } => {
                tracing::warn!(
                    "state: the base was tilted by {deg:.2}° while the daemon was down (more \
                     than {bound_deg:.2}°): the carried-over window is dropped"
                );
                self.restored = self.kept;
            }
            Verdict::Turned { deg_h, bound_deg_h } => {
                tracing::warn!(
                    "state: the base was turned while the daemon was down (its horizontal Earth \
                     rate moved by {deg_h:.2} °/h, more than {bound_deg_h:.2}): the carried-over \
                     window is dropped"
                );
                self.restored = self.kept;
            }
        }
    }

    /// What is kept now.
    fn stored(&mut self, estimator: &Estimator) -> Stored {
        let now = SystemTime::now();
        if let Some(r) = Restored::of(&estimator.estimate(), now) {
            self.kept = Some(r);
        }
        Stored {
            written_unix_s: protocol::unix_s(now),
            checkpoint: estimator.checkpoint(),
            converged: self.kept,
        }
    }

    /// Whether a write is due (see [`LOOK`]).
    pub(super) fn due(&self, estimator: &Estimator) -> bool {
        let e = estimator.estimate();
        let (window_s, status, at) = self.saved;
        (e.window_s - window_s).abs() >= WINDOW_S
            || e.window_s < window_s
            || e.status != status
            || at.elapsed() >= EVERY
    }

    /// Writes what is kept, in the background; a write in flight makes this one wait for the
    /// next look.
    pub(super) fn save(&mut self, estimator: &Estimator) {
        let e = estimator.estimate();
        let stored = self.stored(estimator);
        if self.store.save(stored) {
            self.saved = (e.window_s, e.status, Instant::now());
        }
    }

    /// The stop's write, within [`super::state::STOP_WAIT`]. What is kept is taken now: the
    /// future holds no borrow of `estimator` (not `Sync`), so the daemon's future stays `Send`.
    pub(super) fn save_last(&mut self, estimator: &Estimator) -> impl Future<Output = ()> + '_ {
        let stored = self.stored(estimator);
        self.store.save_last(stored)
    }
}
