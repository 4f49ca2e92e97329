//! The daemon's loop ([`Core::run`]): it owns the [`Estimator`] and is the only place that
//! decides what is published. It folds what it knows of the source (`link.rs`: open, closed,
//! stale, ended) into the estimator's status, sends a `LATITUDE` at once on every status change
//! and every `interval_s` otherwise, answers client commands, and applies a reload. Everything
//! it waits on is in one `select!`, so the watchdog it feeds proves the loop itself is alive;
//! nothing in it blocks (a reload's read, `[state]`'s writes and the tasks run off it).

use super::keep::{self, Keeper};
use super::link::{Effect, SourceLink};
use super::reload;
use super::state::Disk;
use super::summary::{self, describe};
use super::tasks::Tasks;
use crate::Record;
use crate::config::Config;
use crate::estimator::{Estimator, Status};
use crate::frame::DeviceHealth;
use crate::gnss::{self, Fix};
use crate::publish::protocol::{self, Snapshot};
use crate::publish::samples::SampleFeed;
use crate::publish::server::{Command, Hub};
use crate::source::SourceEvent;
use crate::systemd::Notifier;
use std::pin::pin;
use std::sync::Arc;
use std::time::{Duration, SystemTime};
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior, interval};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// Batches the source may queue ahead of the core.
const SOURCE_QUEUE: usize = 64;

/// Far enough ahead to stand for "never" in a timer.
const NEVER: Duration = Duration::from_secs(365 * 24 * 3600);

/// Ticks every `period` from `first`, a late tick delayed rather than bunched with the next.
fn ticks(first: Instant, period: Duration) -> tokio::time::Interval {
    let mut i = tokio::time::interval_at(first, period);
    i.set_missed_tick_behavior(MissedTickBehavior::Delay);
    i
}

/// Ticks whose first is one period from now (never, in effect, when there is none: the
/// branch using it is disabled then).
fn interval_after(period: Option<Duration>) -> tokio::time::Interval {
    let period = period.unwrap_or(NEVER);
    ticks(Instant::now() + period, period)
}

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

/// The daemon's loop and what it decides: the estimate, what is published, and which tasks run.
pub(super) struct Core {
    config: Config,
    estimator: Estimator,
    link: SourceLink,
    hub: Arc<Hub>,
    snapshot: watch::Sender<Snapshot>,
    notifier: Notifier,
    /// The source, `[nmea]` and gpsd's client.
    tasks: Tasks,
    source_rx: mpsc::Receiver<SourceEvent>,
    /// The source task still holds its sender: once it ends (a replay's end, a cancellation)
    /// the closed receiver would be ready at once, and the loop must stop asking it.
    source_live: bool,
    /// gpsd's latest fix (`[gnss]`), from the running client's own channel, and an episode of
    /// the GNSS disagreeing with the inertial latitude (logged once an episode).
    fix: watch::Receiver<Option<Fix>>,
    episode: gnss::Episode,
    published: Status,
    /// `[state]`, when on.
    keep: Option<Keeper>,
    /// What the source's device has said of itself; `None` while it is closed.
    device: Option<DeviceHealth>,
    /// The calibrated samples, for the clients that read them.
    samples: SampleFeed,
}

impl Core {
    /// The core of a daemon on `config`, its tasks children of `tasks`; `[state]`, if on, is
    /// opened and taken up now, and written by `disk`.
    pub(super) fn new(
        config: Config,
        hub: Arc<Hub>,
        snapshot: watch::Sender<Snapshot>,
        notifier: Notifier,
        (tasks, tracker): (&CancellationToken, &TaskTracker),
        disk: Disk,
    ) -> Self {
        let mut estimator = Estimator::new(config.estimator).with_calibration(config.calibration);
        let keep = (config.state.as_ref()).map(|c| Keeper::open(c, disk, &mut estimator));
        let samples = SampleFeed::new(hub.samples().clone(), &config, &run_name(SystemTime::now()));
        Core {
            samples,
            estimator,
            link: SourceLink::new(config.stale),
            config,
            hub,
            snapshot,
            notifier,
            tasks: Tasks::new(tasks, tracker),
            source_rx: mpsc::channel(1).1,
            source_live: false,
            fix: watch::channel(None).1,
            episode: gnss::Episode::default(),
            published: Status::NoData,
            keep,
            device: None,
        }
    }

    /// Starts the tasks the config asks for.
    pub(super) fn start(&mut self) {
        self.start_source();
        self.tasks.nmea(&self.config, &self.snapshot);
        self.tasks.metrics(&self.config, &self.hub);
        self.start_gnss();
    }

    /// The stop's `[state]` write, if `[state]` is on.
    pub(super) async fn save_last(&mut self) {
        if let Some(keep) = &mut self.keep {
            keep.save_last(&self.estimator).await;
        }
    }

    /// Writes `[state]` in the background, if it is on.
    fn save_state(&mut self) {
        if let Some(keep) = &mut self.keep {
            keep.save(&self.estimator);
        }
    }

    /// (Re)starts the source task for the current config (`tasks.rs`).
    fn start_source(&mut self) {
        // The old source's Closed goes into the channel dropped below: what its device said
        // goes now, not at the new source's first frame.
        self.device = None;
        let (tx, rx) = mpsc::channel(SOURCE_QUEUE);
        self.source_rx = rx;
        self.source_live = true;
        self.tasks.source(&self.config, tx);
    }

    /// (Re)starts gpsd's client for the current config, on a channel of its own.
    fn start_gnss(&mut self) {
        self.fix = self.tasks.gnss(&self.config);
        self.episode = gnss::Episode::default();
    }

    /// The loop, until `shutdown`.
    pub(super) async fn run(
        &mut self,
        shutdown: &CancellationToken,
        mut commands: mpsc::Receiver<Command>,
        hangup: &mut tokio::signal::unix::Signal,
        hooks: &Hooks,
    ) {
        let mut publish = ticks(Instant::now(), self.config.publish.interval);
        // Armed for when the source goes stale if nothing comes; looked at only then, so a
        // source that sends all the time costs no wake-ups for it.
        let mut stale_check = pin!(tokio::time::sleep(NEVER));
        let watchdog_every = self.notifier.watchdog_interval();
        let mut watchdog = interval(watchdog_every.unwrap_or(NEVER));
        let mut summary_every = self.config.summary;
        let mut summary = interval_after(summary_every);
        let mut state_look = interval_after(Some(keep::LOOK));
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
                        self.save_state();
                    }
                },
                _ = state_look.tick(), if self.keep.is_some() => {
                    if self.keep.as_ref().is_some_and(|k| k.due(&self.estimator)) {
                        self.save_state();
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
                            publish = ticks(Instant::now(), self.config.publish.interval);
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
                self.samples.opened();
            }
            SourceEvent::Records(records, counts, health) => {
                let samples = records.iter().any(|r| matches!(r, Record::Sample(_)));
                self.device = Some(health);
                self.samples
                    .feed(&records, health.kind.as_str(), unix_ns(SystemTime::now()));
                self.estimator.feed(&records);
                if let (Some(v), Some(keep)) = (self.estimator.take_verdict(), &mut self.keep) {
                    keep.verdict(v);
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
            restored: self.keep.as_ref().and_then(Keeper::restored),
            device: self.device,
            gnss: *self.fix.borrow(),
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
        self.episode.look(snap.gnss, &snap.estimate);
        self.snapshot.send_replace(snap);
        self.hub
            .broadcast(&protocol::latitude_line(&snap, SystemTime::now()));
    }

    /// One line for `STATUS=` and the periodic log summary.
    pub(super) fn status_line(&self) -> String {
        let nmea = self.config.nmea.as_ref().map(|_| self.tasks.nmea_counts());
        summary::status_line(&self.snapshot_now(), self.hub.clients(), nmea)
    }

    /// Applies `new`, read by a reload (`reload.rs`): what changed is restarted, the rest goes on.
    fn reload(&mut self, new: Config, hooks: &Hooks) {
        if let Err(e) = (hooks.set_log_level)(&new.log_level) {
            tracing::warn!("log level: {e}");
        }
        let changed = reload::Changes::between(&self.config, &new);
        self.config = new;
        let new = &self.config;
        self.hub.configure(&new.publish);
        self.samples.configure(new);
        self.link.set_stale_after(new.stale);
        if changed.averaging {
            tracing::info!("calibration or averaging settings changed: averaging restarts");
            self.estimator = Estimator::new(new.estimator).with_calibration(new.calibration);
        }
        if changed.source {
            tracing::info!("source settings changed: reopening the source");
            self.link.restart();
            self.estimator.reset();
            self.start_source();
        }
        if changed.nmea {
            self.tasks.nmea(&self.config, &self.snapshot);
        }
        if changed.gnss {
            self.start_gnss();
        }
        if changed.metrics {
            self.tasks.metrics(&self.config, &self.hub);
        }
        tracing::info!("config reloaded from {}", self.config.path.display());
        self.changed();
    }
}

/// This run of the daemon, as the sample stream names it: its pid and start time.
fn run_name(start: SystemTime) -> String {
    format!("{}@{}", std::process::id(), unix_ns(start))
}

/// Nanoseconds since the Unix epoch (negative before it; saturating centuries away).
fn unix_ns(t: SystemTime) -> i64 {
    match t.duration_since(SystemTime::UNIX_EPOCH) {
        Ok(d) => i64::try_from(d.as_nanos()).unwrap_or(i64::MAX),
        Err(e) => i64::try_from(e.duration().as_nanos()).map_or(i64::MIN, |n| -n),
    }
}
