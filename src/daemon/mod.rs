//! `gyrolatd`'s wiring: the source task, the core loop, the clients, systemd and signals. The
//! binary decides where the listening socket comes from (bound by [`crate::publish::bind`], or
//! passed by systemd: [`crate::systemd::listener`]); [`run`] serves it, so a test can wire the
//! whole daemon in one process.
//!
//! The core loop owns the [`Estimator`] and is the only place that decides what is published:
//! it folds what it knows of the source (`link.rs`: open, closed, stale, ended) into the
//! estimator's status, sends a `LATITUDE` at once on every status change and every
//! `interval_s` otherwise, and answers client commands. Everything it waits on is in one
//! `select!`, so the watchdog it feeds proves the loop itself is alive.

mod link;
mod reload;
mod state;

use crate::config::{Config, SourceConfig};
use crate::estimator::{Estimator, Fault, Status, Verdict};
use crate::frame::DeviceHealth;
use crate::gnss::{self, Fix};
use crate::publish::nmea::{self, NmeaCounts};
use crate::publish::protocol::{self, Restored, Snapshot};
use crate::publish::server::{self, Command, Hub};
use crate::sample::Record;
use crate::source::{self, Sink, SourceEvent};
use crate::systemd::Notifier;
use link::{Effect, SourceLink};
use state::{Store, Stored};
use std::pin::pin;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, SystemTime};
use tokio::net::UnixListener;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior, interval};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// Batches the source may queue ahead of the core.
const SOURCE_QUEUE: usize = 64;
/// How long shutdown waits for client tasks to finish.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);
/// How often the daemon looks whether `[state]` is due: it is written once the window has
/// changed by [`STATE_WINDOW_S`] of data (a kill loses at most that, and one look's worth of a
/// replay at speed), the status has changed, or [`STATE_EVERY`] has passed; and at a reset
/// and at the stop.
const STATE_LOOK: Duration = Duration::from_millis(500);
/// Seconds of window data a kill may lose.
const STATE_WINDOW_S: f64 = 10.0;
/// The longest time between writes (the age a restart reads stays current).
const STATE_EVERY: Duration = Duration::from_secs(60);
/// How long the stop waits for a state write in flight before writing the last one.
const STATE_GRACE: Duration = Duration::from_secs(2);
/// How long a restarted task waits for the one it replaces to end before it starts anyway.
const HANDOVER_GRACE: Duration = Duration::from_secs(2);
/// Far enough ahead to stand for "never" in a timer.
const NEVER: Duration = Duration::from_secs(365 * 24 * 3600);

/// Applies a new `[log] level`; `Err` with the reason if it cannot.
pub type SetLogLevel = Box<dyn Fn(&str) -> Result<(), String> + Send + Sync>;

/// What the daemon may ask of the process around it.
pub struct Hooks {
    /// Applies a new `[log] level` on reload.
    pub set_log_level: SetLogLevel,
}

impl Default for Hooks {
    fn default() -> Self {
        Hooks {
            set_log_level: Box::new(|_| Ok(())),
        }
    }
}

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// A signal handler could not be installed.
    #[error("installing the {signal} handler: {source}")]
    Signal {
        /// Which.
        signal: &'static str,
        /// Why.
        source: std::io::Error,
    },
}

/// Serves `listener` with the config's source until `shutdown` is cancelled; SIGHUP reloads the
/// config from its file. Tells systemd (if there is one) when it is ready, how it is, and that it
/// is alive.
pub async fn run(
    config: Config,
    listener: UnixListener,
    shutdown: CancellationToken,
    hooks: Hooks,
) -> Result<(), DaemonError> {
    let notifier = Notifier::from_env();
    if let SourceConfig::Serial { device, .. } = &config.source
        && let Some(advice) = crate::systemd::device_policy_advice(device)
    {
        tracing::warn!("{advice}");
    }
    let mut hangup = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())
        .map_err(|source| DaemonError::Signal {
            signal: "SIGHUP",
            source,
        })?;

    let (snapshot_tx, snapshot_rx) = watch::channel(Snapshot::EMPTY);
    let (command_tx, command_rx) = mpsc::channel(16);
    let hub = Hub::new(&config.publish, snapshot_rx, command_tx);
    let tracker = TaskTracker::new();
    let tasks = shutdown.child_token();
    tracker.spawn(server::serve(
        listener,
        hub.clone(),
        tasks.clone(),
        tracker.clone(),
    ));

    let mut core = Core::new(
        config,
        hub,
        snapshot_tx,
        notifier.clone(),
        tasks.clone(),
        tracker.clone(),
    );
    core.start_source();
    core.start_nmea();
    core.start_gnss();
    notifier.ready(&core.status_line());
    core.run(&shutdown, command_rx, &mut hangup, &hooks).await;

    tracing::info!("stopping");
    core.save_state(true);
    notifier.stopping();
    tasks.cancel();
    tracker.close();
    if tokio::time::timeout(SHUTDOWN_GRACE, tracker.wait())
        .await
        .is_err()
    {
        tracing::warn!("some tasks did not stop within {SHUTDOWN_GRACE:?}");
    }
    Ok(())
}

struct Core {
    config: Config,
    estimator: Estimator,
    link: SourceLink,
    hub: Arc<Hub>,
    snapshot: watch::Sender<Snapshot>,
    notifier: Notifier,
    tasks: CancellationToken,
    tracker: TaskTracker,
    source_rx: mpsc::Receiver<SourceEvent>,
    /// The source task still holds its sender: once it ends (a replay's end, a cancellation)
    /// the closed receiver would be ready at once, and the loop must stop asking it.
    source_live: bool,
    source_cancel: CancellationToken,
    /// The source task: a new one waits for it to end.
    source_task: Option<JoinHandle<()>>,
    /// The `[nmea]` writer's cancellation, its task (the last one started: a new one waits for
    /// it to end), and what it has written and lost.
    nmea_cancel: CancellationToken,
    nmea_task: Option<JoinHandle<()>>,
    nmea_counts: Arc<NmeaCounts>,
    /// gpsd's latest fix (`[gnss]`) from the running client's own channel, its client's
    /// cancellation, and whether the GNSS is in an episode of disagreeing with the inertial
    /// latitude (logged once an episode).
    gnss: watch::Receiver<Option<Fix>>,
    gnss_cancel: CancellationToken,
    gnss_inconsistent: bool,
    published: Status,
    /// `[state]`'s file, when on.
    store: Option<Store>,
    /// The last converged result, to keep (this run's, or the one kept before it).
    kept: Option<Restored>,
    /// The kept result reports show, where the window did not go on.
    restored: Option<Restored>,
    /// What the source's device has said of itself; `None` while it is closed.
    device: Option<DeviceHealth>,
    /// The window's seconds and status at the last `[state]` write, and its time.
    saved: (f64, Status, Instant),
}

impl Core {
    fn new(
        config: Config,
        hub: Arc<Hub>,
        snapshot: watch::Sender<Snapshot>,
        notifier: Notifier,
        tasks: CancellationToken,
        tracker: TaskTracker,
    ) -> Self {
        let mut core = Core {
            estimator: Estimator::new(config.estimator).with_calibration(config.calibration),
            link: SourceLink::new(config.stale),
            config,
            hub,
            snapshot,
            notifier,
            source_cancel: tasks.child_token(),
            source_task: None,
            nmea_cancel: tasks.child_token(),
            nmea_task: None,
            nmea_counts: Arc::default(),
            gnss: watch::channel(None).1,
            gnss_cancel: tasks.child_token(),
            gnss_inconsistent: false,
            tasks,
            tracker,
            source_rx: mpsc::channel(1).1,
            source_live: false,
            published: Status::NoData,
            store: None,
            kept: None,
            restored: None,
            device: None,
            saved: (0.0, Status::NoData, Instant::now()),
        };
        if let Some(c) = &core.config.state {
            let (store, stored) = Store::open(c);
            core.store = Some(store);
            if let Some(stored) = stored {
                core.take_up(stored, c.resume);
            }
        }
        core
    }

    /// What a state file held: its window goes on if it is young enough and the estimator takes
    /// it (the same settings); its last converged result is kept, and shown where the window
    /// does not go on.
    fn take_up(&mut self, stored: Stored, resume: Duration) {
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
            Some(c) => match self.estimator.resume(c) {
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

    /// What `[state]` keeps now.
    fn stored(&mut self) -> Stored {
        let now = SystemTime::now();
        if let Some(r) = Restored::of(&self.estimator.estimate(), now) {
            self.kept = Some(r);
        }
        Stored {
            written_unix_s: protocol::unix_s(now),
            checkpoint: self.estimator.checkpoint(),
            converged: self.kept,
        }
    }

    /// Whether `[state]` is due (see [`STATE_LOOK`]).
    fn state_due(&self) -> bool {
        let e = self.estimator.estimate();
        let (window_s, status, at) = self.saved;
        (e.window_s - window_s).abs() >= STATE_WINDOW_S
            || e.window_s < window_s
            || e.status != status
            || at.elapsed() >= STATE_EVERY
    }

    /// Writes `[state]`: in the background (a write in flight makes this one wait for the
    /// next), or, at the stop, now.
    fn save_state(&mut self, stop: bool) {
        if self.store.is_none() {
            return;
        }
        let e = self.estimator.estimate();
        let stored = self.stored();
        let Some(store) = &self.store else { return };
        if stop {
            store.save_now(stored, STATE_GRACE);
        } else if store.save(stored) {
            self.saved = (e.window_s, e.status, Instant::now());
        }
    }

    /// (Re)starts the source task for the current config. The new source starts once the old
    /// one has ended ([`after`]): a serial port is opened exclusive (TIOCEXCL), so the same
    /// device reopened with new settings would fail to open while the old task held it.
    fn start_source(&mut self) {
        self.source_cancel.cancel();
        // The old source's Closed goes into the channel dropped below: what its device said
        // goes now, not at the new source's first frame.
        self.device = None;
        self.source_cancel = self.tasks.child_token();
        let (tx, rx) = mpsc::channel(SOURCE_QUEUE);
        self.source_rx = rx;
        self.source_live = true;
        let sink = Sink::new(tx, self.source_cancel.clone());
        let run = source::run(self.config.source.clone(), self.config.record.clone(), sink);
        let (old, cancel) = (self.source_task.take(), self.source_cancel.clone());
        self.source_task = Some(self.tracker.spawn(after(old, "source", cancel, run)));
    }

    /// (Re)starts the `[nmea]` writer for the current config, if there is one. The new writer
    /// starts once the old one has ended ([`after`]): the port is opened exclusive (TIOCEXCL),
    /// so while the old writer holds it, the new one's open would fail.
    fn start_nmea(&mut self) {
        self.nmea_cancel.cancel();
        self.nmea_cancel = self.tasks.child_token();
        let old = self.nmea_task.take();
        let Some(config) = self.config.nmea.clone() else {
            // Kept, so that a writer a later reload starts waits for this one too.
            self.nmea_task = old;
            return;
        };
        // THS mode S: data that is not the vehicle's now (IEC 61162-1's simulator mode).
        let simulated = matches!(
            self.config.source,
            SourceConfig::Simulator(_) | SourceConfig::Replay { .. }
        );
        let run = nmea::run(
            config,
            simulated,
            self.snapshot.subscribe(),
            self.nmea_counts.clone(),
            self.nmea_cancel.clone(),
        );
        let cancel = self.nmea_cancel.clone();
        self.nmea_task = Some(self.tracker.spawn(after(old, "nmea", cancel, run)));
    }

    /// (Re)starts gpsd's client for the current config, if there is one. Each client gets a
    /// channel of its own and owns its sender: the old one, cancelled, may still read a fix
    /// before it sees the cancellation, and that fix must not reach the reports.
    fn start_gnss(&mut self) {
        self.gnss_cancel.cancel();
        self.gnss_cancel = self.tasks.child_token();
        let (fixes, latest) = watch::channel(None);
        self.gnss = latest;
        self.gnss_inconsistent = false;
        if let Some(g) = &self.config.gnss {
            self.tracker
                .spawn(gnss::run(g.gpsd.clone(), fixes, self.gnss_cancel.clone()));
        }
    }

    /// Logs the start and the end of an episode of the GNSS disagreeing with the inertial
    /// latitude: a warning once, not a fault of the estimate.
    fn check_gnss(&mut self, snap: &Snapshot) {
        // No fix (gpsd gone, a stale fix): the episode, if any, is over; the next disagreement
        // is news again.
        let Some(g) = (snap.gnss).and_then(|f| gnss::report(&f, &snap.estimate, Instant::now()))
        else {
            self.gnss_inconsistent = false;
            return;
        };
        match g.consistent {
            Some(false) if !self.gnss_inconsistent => {
                self.gnss_inconsistent = true;
                let e = &snap.estimate;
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
            Some(true) if self.gnss_inconsistent => {
                self.gnss_inconsistent = false;
                tracing::info!(
                    "gnss: the GNSS latitude {:.4}° agrees with the inertial one again",
                    g.lat_deg
                );
            }
            _ => {}
        }
    }

    async fn run(
        &mut self,
        shutdown: &CancellationToken,
        mut commands: mpsc::Receiver<Command>,
        hangup: &mut tokio::signal::unix::Signal,
        hooks: &Hooks,
    ) {
        let mut publish = interval(self.config.publish.interval);
        publish.set_missed_tick_behavior(MissedTickBehavior::Delay);
        // Armed for when the source goes stale if nothing comes; looked at only then, so a
        // source that sends all the time costs no wake-ups for it.
        let mut stale_check = pin!(tokio::time::sleep(NEVER));
        let watchdog_every = self.notifier.watchdog_interval();
        let mut watchdog = interval(watchdog_every.unwrap_or(NEVER));
        let mut summary_every = self.config.summary;
        let mut summary = interval_after(summary_every);
        let mut state_look = interval_after(Some(STATE_LOOK));
        // A reload's read of its files, while one is under way (`reload.rs`).
        let mut reading: Option<reload::Read> = None;
        loop {
            let stale_at = self.link.stale_at();
            // Armed at `at` when it would fire later (at first it waits for ever) or has fired
            // already; left alone when pending sooner, since it looks again when it fires.
            if let Some(at) = stale_at
                && (stale_check.deadline() > at || stale_check.deadline() <= Instant::now())
            {
                stale_check.as_mut().reset(at);
            }
            tokio::select! {
                _ = shutdown.cancelled() => return,
                event = self.source_rx.recv(), if self.source_live => match event {
                    Some(event) => self.on_source(event),
                    // The source task ended (a replay's end, or cancelled for a new one): idle
                    // until `start_source` gives the loop another.
                    None => self.source_live = false,
                },
                _ = publish.tick() => self.publish(),
                _ = &mut stale_check, if stale_at.is_some() => {
                    match self.link.stale_at() {
                        // Something came meanwhile: look again when it could be stale.
                        Some(at) if at > Instant::now() => stale_check.as_mut().reset(at),
                        _ => self.check_stale(),
                    }
                }
                Some(cmd) = commands.recv() => match cmd {
                    Command::Reset => {
                        tracing::info!("averaging reset by a client");
                        self.estimator.reset();
                        self.changed();
                        // A restart must not bring back what the reset dropped.
                        self.save_state(false);
                    }
                },
                _ = state_look.tick(), if self.store.is_some() => {
                    if self.state_due() {
                        self.save_state(false);
                    }
                }
                _ = watchdog.tick(), if watchdog_every.is_some() => self.notifier.watchdog(),
                _ = summary.tick(), if summary_every.is_some() => {
                    let line = self.status_line();
                    tracing::info!("{line}");
                    self.notifier.status(&line);
                }
                _ = hangup.recv() => match reading.as_mut() {
                    Some(read) => {
                        tracing::info!("SIGHUP during a reload: read again once this read ends");
                        read.again = true;
                    }
                    None => {
                        self.notifier.reloading();
                        reading = Some(reload::Read::start(self.config.path.clone()));
                    }
                },
                outcome = async { reading.as_mut().expect("only while reading").outcome().await },
                    if reading.is_some() =>
                {
                    let again = reading.take().is_some_and(|r| r.again);
                    match outcome {
                        reload::Outcome::Loaded(new) => {
                            self.reload(*new, hooks);
                            publish = interval(self.config.publish.interval);
                            publish.set_missed_tick_behavior(MissedTickBehavior::Delay);
                            summary_every = self.config.summary;
                            summary = interval_after(summary_every);
                        }
                        reload::Outcome::Refused(why) => {
                            tracing::error!("reload failed, keeping the running config: {why}");
                        }
                    }
                    if again {
                        reading = Some(reload::Read::start(self.config.path.clone()));
                    } else {
                        self.notifier.ready(&self.status_line());
                    }
                }
            }
        }
    }

    fn on_source(&mut self, event: SourceEvent) {
        let now = Instant::now();
        match event {
            SourceEvent::Opened(what) => {
                tracing::info!("source open: {what}");
                self.link.opened(now);
            }
            SourceEvent::Records(records, counts, health) => {
                let samples = records.iter().any(|r| matches!(r, Record::Sample(_)));
                self.device = Some(health);
                self.estimator.feed(&records);
                if let Some(v) = self.estimator.take_verdict() {
                    self.on_verdict(v);
                }
                if self.link.records(samples, counts, now) == Effect::Revived {
                    tracing::info!("valid frames again");
                }
            }
            SourceEvent::Closed { reason, counts } => {
                tracing::debug!("source closed: {reason}");
                self.device = None;
                if self.link.closed(counts) == Effect::Reset {
                    // What happened while the device was away is unknown: average afresh.
                    self.estimator.reset();
                }
            }
            SourceEvent::Ended(counts) => self.link.ended(counts),
        }
        self.changed();
    }

    /// The end of a resumed window's probation: logged; where the base had moved, the kept
    /// result is shown beside the fresh estimate.
    fn on_verdict(&mut self, v: Verdict) {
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

    fn check_stale(&mut self) {
        if self.link.check_stale(Instant::now()) == Effect::Reset {
            tracing::warn!("no valid frames for {:?}: no_data", self.config.stale);
            // The base may have moved while the device was silent.
            self.estimator.reset();
            self.changed();
        }
    }

    fn snapshot_now(&self) -> Snapshot {
        Snapshot {
            estimate: self.estimator.estimate(),
            frames: self.link.frames(),
            restored: self.restored,
            device: self.device,
            gnss: *self.gnss.borrow(),
        }
    }

    /// After anything that may change the estimate: refresh the snapshot, and on a status
    /// change log it, tell systemd and publish at once.
    fn changed(&mut self) {
        self.estimator.set_source(self.link.source());
        let snap = self.snapshot_now();
        self.snapshot.send_replace(snap);
        let status = snap.estimate.status;
        if status != self.published {
            // Losing the data or a fault is a warning (journald's priority 4, so `journalctl
            // -p warning` lists them); the rest of the way to `converged` is news.
            let (from, line) = (self.published, describe(&snap));
            if matches!(status, Status::NoData | Status::Fault) {
                tracing::warn!("status {from} → {status}: {line}");
            } else {
                tracing::info!("status {from} → {status}: {line}");
            }
            self.published = status;
            self.notifier.status(&self.status_line());
            self.hub
                .broadcast(&protocol::latitude_line(&snap, SystemTime::now()));
        }
    }

    fn publish(&mut self) {
        let snap = self.snapshot_now();
        self.check_gnss(&snap);
        self.snapshot.send_replace(snap);
        self.hub
            .broadcast(&protocol::latitude_line(&snap, SystemTime::now()));
    }

    /// One line for `STATUS=` and the periodic log summary.
    fn status_line(&self) -> String {
        let snap = self.snapshot_now();
        let mut line = format!("{}; {} clients", describe(&snap), self.hub.clients());
        if self.config.nmea.is_some() {
            let c = &self.nmea_counts;
            line += &format!(
                "; nmea {} sentences written, {} lost",
                c.written.load(Ordering::Relaxed),
                c.lost.load(Ordering::Relaxed)
            );
        }
        line
    }

    /// Applies `new`, read by a reload (`reload.rs`): what changed is restarted, the rest goes on.
    fn reload(&mut self, new: Config, hooks: &Hooks) {
        let path = new.path.clone();
        if let Err(e) = (hooks.set_log_level)(&new.log_level) {
            tracing::warn!("log level: {e}");
        }
        let old = std::mem::replace(&mut self.config, new);
        let new = &self.config;
        if new.publish.socket != old.publish.socket
            || new.publish.socket_mode != old.publish.socket_mode
        {
            tracing::warn!("publish.socket and publish.socket_mode take effect at the next start");
        }
        if new.state != old.state {
            tracing::warn!("[state] takes effect at the next start");
        }
        self.hub.configure(&new.publish);
        self.link.set_stale_after(new.stale);
        if new.calibration != old.calibration || new.estimator != old.estimator {
            tracing::info!("calibration or averaging settings changed: averaging restarts");
            self.estimator = Estimator::new(new.estimator).with_calibration(new.calibration);
        }
        let nmea_changed = old.nmea != new.nmea || old.source != new.source;
        let gnss_changed = old.gnss != new.gnss;
        if old.source != new.source || old.record != new.record {
            tracing::info!("source settings changed: reopening the source");
            self.link.restart();
            self.estimator.reset();
            self.start_source();
        }
        if nmea_changed {
            self.start_nmea();
        }
        if gnss_changed {
            self.start_gnss();
        }
        tracing::info!("config reloaded from {}", path.display());
        self.changed();
    }
}

/// Runs `task` once `old`, the task it replaces (already told to stop), has ended: the old one
/// may still hold what the new one opens. If the old one has not ended within
/// [`HANDOVER_GRACE`], the new one starts anyway (and its own retries take over); if `cancel`
/// came meanwhile, it does not start.
///
/// The wait is kept even when `cancel` comes: two reloads in quick succession make a chain,
/// and the third task waits for the second, which must not end before the first has.
async fn after(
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

/// An interval whose first tick is one period from now (never, in effect, when there is none:
/// the branch using it is disabled then).
fn interval_after(period: Option<Duration>) -> tokio::time::Interval {
    let period = period.unwrap_or(NEVER);
    let mut i = tokio::time::interval_at(Instant::now() + period, period);
    i.set_missed_tick_behavior(MissedTickBehavior::Delay);
    i
}

/// A readable one-line summary of a snapshot.
fn describe(s: &Snapshot) -> String {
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

#[cfg(test)]
mod tests;
