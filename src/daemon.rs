//! `gyrolatd`'s wiring: the socket, the source task, the core loop, systemd and signals.
//!
//! The core loop owns the [`Pipeline`] and is the only place that decides what is published:
//! it folds the source's state (open, closed, stale, ended) into the estimator's status, sends
//! a `LATITUDE` at once on every status change and every `interval_s` otherwise, and answers
//! client commands. Everything it waits on is in one `select!`, so the watchdog it feeds proves
//! the loop itself is alive.

use crate::config::Config;
use crate::estimator::{Estimate, Fault, Status};
use crate::notify::Notifier;
use crate::pipeline::Pipeline;
use crate::publish::protocol::{self, Snapshot};
use crate::publish::server::{self, Command, Hub, SocketFile};
use crate::source::{self, Sink, SourceEvent};
use anyhow::Context;
use std::sync::Arc;
use std::time::{Duration, SystemTime};
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior, interval};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// How often the core checks whether the source has gone silent.
const STALE_CHECK: Duration = Duration::from_millis(100);
/// Batches the source may queue ahead of the core.
const SOURCE_QUEUE: usize = 64;
/// How long shutdown waits for client tasks to finish.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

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

/// Runs the daemon until `shutdown` is cancelled; SIGHUP reloads the config from its file.
pub async fn run(config: Config, shutdown: CancellationToken, hooks: Hooks) -> anyhow::Result<()> {
    let notifier = Notifier::from_env();
    let (listener, socket_file): (_, Option<SocketFile>) =
        match server::from_systemd().context("taking the socket systemd passed")? {
            Some(l) => {
                tracing::info!("listening on the socket systemd passed");
                (l, None)
            }
            None => {
                let (l, f) = server::bind(&config.publish.socket, config.publish.socket_mode)?;
                tracing::info!(
                    "listening on {} (mode {:o})",
                    config.publish.socket.display(),
                    config.publish.socket_mode
                );
                (l, Some(f))
            }
        };
    let mut hangup = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())
        .context("installing the SIGHUP handler")?;

    let (snapshot_tx, snapshot_rx) = watch::channel(Snapshot::EMPTY);
    let (command_tx, command_rx) = mpsc::channel(16);
    let hub = Hub::new(config.publish.max_clients, snapshot_rx, command_tx);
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
    notifier.ready(&core.status_line());
    core.run(&shutdown, command_rx, &mut hangup, &hooks).await;

    tracing::info!("stopping");
    notifier.stopping();
    tasks.cancel();
    tracker.close();
    if tokio::time::timeout(SHUTDOWN_GRACE, tracker.wait())
        .await
        .is_err()
    {
        tracing::warn!("some tasks did not stop within {SHUTDOWN_GRACE:?}");
    }
    drop(socket_file);
    Ok(())
}

/// The source as the core sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum SourceState {
    /// Not open (yet, or again).
    Closed,
    /// Open; the last sign of life (opening or a valid sample) at this instant.
    Open { alive: Instant, stale: bool },
    /// A replay has ended: the final estimate is served unchanged.
    Ended,
}

struct Core {
    config: Config,
    pipeline: Pipeline,
    hub: Arc<Hub>,
    snapshot: watch::Sender<Snapshot>,
    notifier: Notifier,
    tasks: CancellationToken,
    tracker: TaskTracker,
    source: SourceState,
    source_rx: mpsc::Receiver<SourceEvent>,
    source_cancel: CancellationToken,
    published: Status,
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
        let pipeline = Pipeline::new(config.calibration, config.estimator);
        Core {
            config,
            pipeline,
            hub,
            snapshot,
            notifier,
            source_cancel: tasks.child_token(),
            tasks,
            tracker,
            source: SourceState::Closed,
            source_rx: mpsc::channel(1).1,
            published: Status::NoData,
        }
    }

    /// (Re)starts the source task for the current config.
    fn start_source(&mut self) {
        self.source_cancel.cancel();
        self.source_cancel = self.tasks.child_token();
        let (tx, rx) = mpsc::channel(SOURCE_QUEUE);
        self.source_rx = rx;
        self.source = SourceState::Closed;
        let sink = Sink::new(tx, self.source_cancel.clone());
        self.tracker
            .spawn(source::run(self.config.source.clone(), sink));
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
        let mut stale_check = interval(STALE_CHECK);
        stale_check.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let watchdog_every = self.notifier.watchdog_interval();
        let mut watchdog = interval(watchdog_every.unwrap_or(Duration::from_secs(3600)));
        let mut summary_every = self.config.summary;
        let mut summary = interval_after(summary_every);
        loop {
            tokio::select! {
                _ = shutdown.cancelled() => return,
                event = self.source_rx.recv() => match event {
                    Some(event) => self.on_source(event),
                    // The source task ended (only on cancellation): wait for the next one.
                    None => self.source_rx = mpsc::channel(1).1,
                },
                _ = publish.tick() => self.publish(),
                _ = stale_check.tick() => self.check_stale(),
                Some(cmd) = commands.recv() => match cmd {
                    Command::Reset => {
                        tracing::info!("averaging reset by a client");
                        self.pipeline.reset();
                        self.changed();
                    }
                },
                _ = watchdog.tick(), if watchdog_every.is_some() => self.notifier.watchdog(),
                _ = summary.tick(), if summary_every.is_some() => {
                    let line = self.status_line();
                    tracing::info!("{line}");
                    self.notifier.status(&line);
                }
                _ = hangup.recv() => {
                    self.reload(hooks);
                    publish = interval(self.config.publish.interval);
                    publish.set_missed_tick_behavior(MissedTickBehavior::Delay);
                    summary_every = self.config.summary;
                    summary = interval_after(summary_every);
                }
            }
        }
    }

    fn on_source(&mut self, event: SourceEvent) {
        if self.source == SourceState::Ended {
            return;
        }
        match event {
            SourceEvent::Opened(what) => {
                tracing::info!("source open: {what}");
                self.source = SourceState::Open {
                    alive: Instant::now(),
                    stale: false,
                };
            }
            SourceEvent::Records(records, counts) => {
                let had = records
                    .iter()
                    .any(|r| matches!(r, crate::sample::Record::Sample(_)));
                self.pipeline.feed(&records);
                self.pipeline.set_counts(counts);
                if had && let SourceState::Open { alive, stale } = &mut self.source {
                    if *stale {
                        tracing::info!("valid frames again");
                    }
                    *alive = Instant::now();
                    *stale = false;
                }
            }
            SourceEvent::Closed { reason, counts } => {
                tracing::debug!("source closed: {reason}");
                self.pipeline.end_session(counts);
                // What happened while the device was away is unknown: average afresh.
                self.pipeline.reset();
                self.source = SourceState::Closed;
            }
            SourceEvent::Ended(counts) => {
                self.pipeline.set_counts(counts);
                self.source = SourceState::Ended;
            }
        }
        self.changed();
    }

    fn check_stale(&mut self) {
        if let SourceState::Open {
            alive,
            stale: false,
        } = self.source
            && alive.elapsed() > self.config.stale
        {
            tracing::warn!("no valid frames for {:?}: no_data", self.config.stale);
            // The base may have moved while the device was silent.
            self.pipeline.reset();
            self.source = SourceState::Open { alive, stale: true };
            self.changed();
        }
    }

    /// The estimate as published: the estimator's, unless the source says there is no data.
    fn effective(&self) -> Estimate {
        match self.source {
            SourceState::Closed => Estimate::EMPTY,
            SourceState::Open { stale: true, .. } => {
                let mut e = Estimate::EMPTY;
                e.faults.insert(Fault::Stale);
                e
            }
            SourceState::Open { .. } | SourceState::Ended => self.pipeline.estimate(),
        }
    }

    fn snapshot_now(&self) -> Snapshot {
        Snapshot {
            estimate: self.effective(),
            frames: self.pipeline.frames(),
        }
    }

    /// After anything that may change the estimate: refresh the snapshot, and on a status
    /// change log it, tell systemd and publish at once.
    fn changed(&mut self) {
        let snap = self.snapshot_now();
        self.snapshot.send_replace(snap);
        let status = snap.estimate.status;
        if status != self.published {
            tracing::info!(
                "status {} → {}: {}",
                self.published,
                status,
                describe(&snap)
            );
            self.published = status;
            self.notifier.status(&self.status_line());
            self.hub
                .broadcast(&protocol::latitude_line(&snap, SystemTime::now()));
        }
    }

    fn publish(&mut self) {
        let snap = self.snapshot_now();
        self.snapshot.send_replace(snap);
        self.hub
            .broadcast(&protocol::latitude_line(&snap, SystemTime::now()));
    }

    /// One line for `STATUS=` and the periodic log summary.
    fn status_line(&self) -> String {
        let snap = self.snapshot_now();
        format!("{}; {} clients", describe(&snap), self.hub.clients())
    }

    fn reload(&mut self, hooks: &Hooks) {
        self.notifier.reloading();
        let path = self.config.path.clone();
        match Config::load(&path) {
            Err(e) => tracing::error!("reload failed, keeping the running config: {e}"),
            Ok(new) => {
                if let Err(e) = (hooks.set_log_level)(&new.log_level) {
                    tracing::warn!("log level: {e}");
                }
                let old = std::mem::replace(&mut self.config, new);
                let new = &self.config;
                if new.publish.socket != old.publish.socket
                    || new.publish.socket_mode != old.publish.socket_mode
                {
                    tracing::warn!(
                        "publish.socket and publish.socket_mode take effect at the next start"
                    );
                }
                self.hub.set_max_clients(new.publish.max_clients);
                if new.calibration != old.calibration || new.estimator != old.estimator {
                    tracing::info!("calibration or averaging settings changed: averaging restarts");
                    self.pipeline.reconfigure(new.calibration, new.estimator);
                }
                if old.source != new.source {
                    tracing::info!("source settings changed: reopening the source");
                    self.pipeline.close_session();
                    self.pipeline.reset();
                    self.start_source();
                }
                tracing::info!("config reloaded from {}", path.display());
                self.changed();
            }
        }
        self.notifier.ready(&self.status_line());
    }
}

/// An interval whose first tick is one period from now (an hour when there is none: the
/// branch using it is disabled then).
fn interval_after(period: Option<Duration>) -> tokio::time::Interval {
    let period = period.unwrap_or(Duration::from_secs(3600));
    let mut i = tokio::time::interval_at(Instant::now() + period, period);
    i.set_missed_tick_behavior(MissedTickBehavior::Delay);
    i
}

/// A readable one-line summary of a snapshot.
pub fn describe(s: &Snapshot) -> String {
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
    out += &format!(
        ", frames good {} bad {} dropped {}",
        s.frames.good,
        s.frames.bad(),
        s.frames.dropped
    );
    out
}
