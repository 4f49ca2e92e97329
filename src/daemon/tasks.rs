//! The tasks the daemon runs beside its loop: the source, the `[nmea]` writer, gpsd's client,
//! the `[metrics]` textfile's writer, and whatever comes next. [`Supervised`] is the one way to
//! start, replace and stop them.
//!
//! - **Hand-over.** A replacement starts once the task it replaces has ended ([`after`]): a
//!   serial port is opened exclusive (TIOCEXCL), so the same device reopened with new settings
//!   would fail while the old task held it. An old task that has not ended within
//!   [`HANDOVER_GRACE`] is not waited for longer (the new one's own retries take over).
//! - **Stop.** A task is told to stop by its cancellation token, a child of the daemon's; it
//!   ends at its next await. The daemon's stop cancels them all and waits for them (the
//!   tracker) within its grace.
//! - **Ending.** A task that returns by itself has done its work (a replay's end) and is not
//!   started again; the others run until they are cancelled, retrying their device themselves.
//! - **Panic.** A task that panics is a bug: it is logged at error level with the panic's
//!   message, and the task is started again after [`RESTART_FIRST`], doubling up to
//!   [`RESTART_MOST`] while it keeps panicking (a run that lasts [`RESTART_MOST`] starts the
//!   count again). The daemon and its other tasks go on: a panicking `[nmea]` writer does not
//!   take the latitude with it.

use crate::config::{Config, SourceConfig};
use crate::gnss::{self, Fix};
use crate::publish::metrics;
use crate::publish::nmea::{self, NmeaCounts};
use crate::publish::protocol::Snapshot;
use crate::publish::server::Hub;
use crate::source::{self, Sink, SourceEvent};
use futures::FutureExt;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// How long a replacement waits for the task it replaces to end before it starts anyway.
const HANDOVER_GRACE: Duration = Duration::from_secs(2);
/// How long after a panic a task is started again, the first time.
const RESTART_FIRST: Duration = Duration::from_secs(1);
/// The longest wait before a restart after panics in a row.
const RESTART_MOST: Duration = Duration::from_secs(60);

/// The daemon's tasks, each started, replaced or stopped for a config.
pub(super) struct Tasks {
    source: Supervised,
    nmea: Supervised,
    gnss: Supervised,
    metrics: Supervised,
    /// What the `[nmea]` writers have written and lost, over all of them.
    nmea_counts: Arc<NmeaCounts>,
}

impl Tasks {
    /// None running yet; those started will be children of `parent`, tracked by `tracker`.
    pub(super) fn new(parent: &CancellationToken, tracker: &TaskTracker) -> Tasks {
        Tasks {
            source: Supervised::new("source", parent, tracker),
            nmea: Supervised::new("nmea", parent, tracker),
            gnss: Supervised::new("gnss", parent, tracker),
            metrics: Supervised::new("metrics", parent, tracker),
            nmea_counts: Arc::default(),
        }
    }

    /// (Re)starts `config`'s source, sending what it reads to `events`.
    pub(super) fn source(&mut self, config: &Config, events: mpsc::Sender<SourceEvent>) {
        let (source, record) = (config.source.clone(), config.record.clone());
        self.source.replace(move |cancel| {
            let sink = Sink::new(events.clone(), cancel);
            source::run(source.clone(), record.clone(), sink)
        });
    }

    /// (Re)starts `config`'s `[nmea]` writer on the reports of `snapshot`, or stops it if there
    /// is none.
    pub(super) fn nmea(&mut self, config: &Config, snapshot: &watch::Sender<Snapshot>) {
        let Some(nmea) = config.nmea.clone() else {
            self.nmea.stop();
            return;
        };
        // THS mode S: data that is not the vehicle's now (IEC 61162-1's simulator mode).
        let simulated = matches!(
            config.source,
            SourceConfig::Simulator(_) | SourceConfig::Replay { .. }
        );
        let (snapshot, counts) = (snapshot.subscribe(), self.nmea_counts.clone());
        self.nmea.replace(move |cancel| {
            nmea::run(
                nmea.clone(),
                simulated,
                snapshot.clone(),
                counts.clone(),
                cancel,
            )
        });
    }

    /// (Re)starts `config`'s `[metrics]` writer on what `hub` serves, or stops it if there is
    /// none.
    pub(super) fn metrics(&mut self, config: &Config, hub: &Arc<Hub>) {
        let Some(m) = config.metrics.clone() else {
            self.metrics.stop();
            return;
        };
        let hub = hub.clone();
        self.metrics
            .replace(move |cancel| metrics::run(m.clone(), hub.clone(), cancel));
    }

    /// What the `[nmea]` writers have written and lost.
    pub(super) fn nmea_counts(&self) -> &NmeaCounts {
        &self.nmea_counts
    }

    /// (Re)starts `config`'s gpsd client, or stops it if there is none; its fixes come on the
    /// channel returned. Each client gets a channel of its own and owns its sender: the old
    /// one, stopping, may still read a fix before it sees the cancellation, and that fix must
    /// not reach the reports.
    pub(super) fn gnss(&mut self, config: &Config) -> watch::Receiver<Option<Fix>> {
        let (fixes, latest) = watch::channel(None);
        match &config.gnss {
            Some(g) => {
                let address = g.gpsd.clone();
                self.gnss
                    .replace(move |cancel| gnss::run(address.clone(), fixes.clone(), cancel));
            }
            None => self.gnss.stop(),
        }
        latest
    }
}

/// One task the daemon runs, and may replace or stop.
struct Supervised {
    /// What it is, for the log (`source`, `nmea`, `gnss`, `metrics`).
    what: &'static str,
    /// The daemon's tasks: a task's token is a child of this, and the tracker waits for it.
    parent: CancellationToken,
    tracker: TaskTracker,
    /// The running task's token, and its handle: a replacement waits for it to end.
    cancel: CancellationToken,
    handle: Option<JoinHandle<()>>,
}

impl Supervised {
    /// No task yet; the tasks started will be children of `parent`, tracked by `tracker`.
    fn new(what: &'static str, parent: &CancellationToken, tracker: &TaskTracker) -> Self {
        Supervised {
            what,
            parent: parent.clone(),
            tracker: tracker.clone(),
            cancel: parent.child_token(),
            handle: None,
        }
    }

    /// Stops the running task, if any, and starts the one `make` builds once it has let go.
    /// `make` is given the task's cancellation token; it is called again for a restart after a
    /// panic (module doc).
    fn replace<M, F>(&mut self, make: M)
    where
        M: FnMut(CancellationToken) -> F + Send + 'static,
        F: Future<Output = ()> + Send + 'static,
    {
        self.cancel.cancel();
        self.cancel = self.parent.child_token();
        let old = self.handle.take();
        let (what, cancel) = (self.what, self.cancel.clone());
        let task = restarting(what, cancel.clone(), make);
        self.handle = Some(self.tracker.spawn(after(old, what, cancel, task)));
    }

    /// Stops the running task, if any. The handle is kept: a task started later still waits
    /// for this one to end.
    fn stop(&mut self) {
        self.cancel.cancel();
    }
}

/// Runs what `make` builds until it ends or `cancel` comes, starting it again after a panic
/// (module doc).
async fn restarting<M, F>(what: &str, cancel: CancellationToken, mut make: M)
where
    M: FnMut(CancellationToken) -> F,
    F: Future<Output = ()>,
{
    let mut wait = RESTART_FIRST;
    loop {
        let started = Instant::now();
        // `make` is called inside the guard too: a panic while building the task is the
        // task's.
        let run = async { make(cancel.clone()).await };
        let Err(panic) = AssertUnwindSafe(run).catch_unwind().await else {
            return;
        };
        if cancel.is_cancelled() {
            return;
        }
        if started.elapsed() >= RESTART_MOST {
            wait = RESTART_FIRST;
        }
        let message = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".into());
        tracing::error!("{what}: the task panicked ({message}), a bug: started again in {wait:?}");
        tokio::select! {
            _ = cancel.cancelled() => return,
            _ = tokio::time::sleep(wait) => {}
        }
        wait = (wait * 2).min(RESTART_MOST);
    }
}

/// Runs `task` once `old`, the task it replaces (already told to stop), has ended: the old one
/// may still hold what the new one opens. If the old one has not ended within
/// [`HANDOVER_GRACE`], the new one starts anyway (and its own retries take over); if `cancel`
/// came meanwhile, it does not start.
///
/// The wait is kept even when `cancel` comes: two reloads in quick succession make a chain,
/// and the third task waits for the second, which must not end before the first has.
pub(super) async fn after(
    old: Option<JoinHandle<()>>,
    what: &str,
    cancel: CancellationToken,
    task: impl Future<Output = ()>,
) {
    if let Some(old) = old
        && tokio::time::timeout(HANDOVER_GRACE, old).await.is_err()
        && !cancel.is_cancelled()
    {
        tracing::warn!(
            "{what}: the task being replaced did not stop within {HANDOVER_GRACE:?}; starting \
             the new one anyway"
        );
    }
    if !cancel.is_cancelled() {
        task.await
    }
}

#[cfg(test)]
mod tests {
    //! The hand-over of a replaced task, and the restart of one that panics, on a paused clock.

    use super::*;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::sync::{Arc, Mutex};

    /// A task standing for the old writer: it holds its port until `hold` has passed, or for
    /// ever.
    fn old_task(held: &Arc<AtomicBool>, hold: Option<Duration>) -> JoinHandle<()> {
        let held = held.clone();
        held.store(true, Ordering::SeqCst);
        tokio::spawn(async move {
            match hold {
                Some(hold) => tokio::time::sleep(hold).await,
                None => std::future::pending().await,
            }
            held.store(false, Ordering::SeqCst);
        })
    }

    /// The new task, started by [`after`]: when it started, and whether the old one held on.
    fn new_task(
        held: &Arc<AtomicBool>,
        old: Option<JoinHandle<()>>,
        cancel: CancellationToken,
    ) -> JoinHandle<Option<(Duration, bool)>> {
        let held = held.clone();
        let t0 = Instant::now();
        let started = Arc::new(Mutex::new(None));
        let task = {
            let started = started.clone();
            async move {
                *started.lock().unwrap() = Some((t0.elapsed(), held.load(Ordering::SeqCst)));
            }
        };
        tokio::spawn(async move {
            after(old, "test", cancel, task).await;
            *started.lock().unwrap()
        })
    }

    #[tokio::test(start_paused = true)]
    async fn a_new_task_starts_once_the_old_one_has_ended() {
        let held = Arc::new(AtomicBool::new(false));
        let old = old_task(&held, Some(Duration::from_millis(300)));
        let started = new_task(&held, Some(old), CancellationToken::new());
        let (at, old_held) = started.await.unwrap().expect("the new task did not start");
        assert!(!old_held, "the new task started while the old one held on");
        assert_eq!(at, Duration::from_millis(300));
    }

    #[tokio::test(start_paused = true)]
    async fn with_no_old_task_the_new_one_starts_at_once() {
        let held = Arc::new(AtomicBool::new(false));
        let started = new_task(&held, None, CancellationToken::new());
        assert_eq!(started.await.unwrap(), Some((Duration::ZERO, false)));
    }

    #[tokio::test(start_paused = true)]
    async fn an_old_task_that_does_not_end_holds_the_new_one_up_for_the_grace_only() {
        let held = Arc::new(AtomicBool::new(false));
        let old = old_task(&held, None);
        let started = new_task(&held, Some(old), CancellationToken::new());
        assert_eq!(started.await.unwrap(), Some((HANDOVER_GRACE, true)));
    }

    #[tokio::test(start_paused = true)]
    async fn a_new_task_cancelled_while_it_waits_never_starts() {
        let held = Arc::new(AtomicBool::new(false));
        let old = old_task(&held, None);
        let cancel = CancellationToken::new();
        let started = new_task(&held, Some(old), cancel.clone());
        tokio::time::sleep(Duration::from_millis(100)).await;
        cancel.cancel();
        assert_eq!(started.await.unwrap(), None);
    }

    #[tokio::test(start_paused = true)]
    async fn two_reloads_in_a_row_keep_the_third_task_waiting_for_the_first() {
        // A holds its port for 1 s; B replaces it and is itself replaced (cancelled) at 100 ms by
        // C. C must not start before A has let go, though B never ran.
        let held = Arc::new(AtomicBool::new(false));
        let a = old_task(&held, Some(Duration::from_secs(1)));
        let cancel_b = CancellationToken::new();
        let b = tokio::spawn(after(Some(a), "test", cancel_b.clone(), async {
            panic!("B ran though it was replaced")
        }));
        tokio::time::sleep(Duration::from_millis(100)).await;
        cancel_b.cancel();
        let started = new_task(&held, Some(b), CancellationToken::new());
        let (at, a_held) = started.await.unwrap().expect("C did not start");
        assert!(!a_held, "C started while A held the port");
        assert_eq!(at, Duration::from_millis(900));
    }

    /// A task that panics twice is started again 1 s and then 2 s later, logged each time, and
    /// its third run, which ends, is the last; a cancelled one is not started again.
    #[tokio::test(start_paused = true)]
    async fn a_task_that_panics_is_started_again_with_a_growing_wait() {
        let runs = Arc::new(Mutex::new(Vec::new()));
        let t0 = Instant::now();
        let make = {
            let runs = runs.clone();
            move |_cancel: CancellationToken| {
                let runs = runs.clone();
                async move {
                    let n = {
                        let mut runs = runs.lock().unwrap();
                        runs.push(t0.elapsed());
                        runs.len()
                    };
                    if n < 3 {
                        panic!("run {n}");
                    }
                }
            }
        };
        restarting("test", CancellationToken::new(), make).await;
        assert_eq!(
            *runs.lock().unwrap(),
            [Duration::ZERO, RESTART_FIRST, RESTART_FIRST * 3]
        );

        let count = Arc::new(AtomicUsize::new(0));
        let cancel = CancellationToken::new();
        let task = tokio::spawn(restarting("test", cancel.clone(), {
            let count = count.clone();
            move |_| {
                count.fetch_add(1, Ordering::SeqCst);
                async { panic!("always") }
            }
        }));
        tokio::time::sleep(RESTART_FIRST / 2).await;
        cancel.cancel();
        task.await.unwrap();
        assert_eq!(count.load(Ordering::SeqCst), 1);
    }
}
