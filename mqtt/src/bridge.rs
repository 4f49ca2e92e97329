//! The bridge's loop: reports from the daemon into the outbox, the outbox to the broker while
//! a session is up. Nothing goes the other way: the bridge subscribes to no topic, so nothing
//! from the broker reaches the daemon.

use crate::broker::{self, Session};
use crate::config::Config;
use crate::outbox::{Message, Online, Outbox};
use gyrolat_client::{Error, Subscriber};
use rumqttc::v5::MqttOptions;
use std::time::Duration;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// How often the bridge looks for a daemon gone silent (or not reached yet).
const TICK: Duration = Duration::from_millis(500);
/// How long a clean stop waits for `offline` and the disconnect to go out.
const STOP_WAIT: Duration = Duration::from_secs(3);

/// Publishes until `shutdown`, then says `offline` and disconnects cleanly; `Err` only when
/// the daemon speaks a protocol this bridge cannot read.
pub async fn run(
    config: &Config,
    options: MqttOptions,
    shutdown: &CancellationToken,
) -> Result<(), String> {
    let socket = &config.daemon.socket;
    let mut sub = Subscriber::waiting(socket);
    let (client, mut session) = broker::start(options);
    let mut outbox = Outbox::new(config.interval());
    let mut up = false;
    // One log line per episode of the broker's outage (since when, and whether it was said),
    // and of the daemon's.
    let mut outage = Some((Instant::now(), false));
    let mut daemon_said = false;
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let outcome = loop {
        // A latitude the interval holds goes when the interval ends, not at the next tick (one
        // already due that the queue had no room for waits for the next event).
        let held = outbox.held_until().filter(|t| up && *t > Instant::now());
        tokio::select! {
            _ = shutdown.cancelled() => break Ok(()),
            _ = tokio::time::sleep_until(held.unwrap_or_else(Instant::now)), if held.is_some() => {}
            _ = tick.tick() => {
                if let (false, Some(e)) = (daemon_said, sub.unreachable()) {
                    tracing::warn!("waiting for gyrolatd ({e}): {} published", Online::DaemonUnreachable.text());
                    daemon_said = true;
                }
                if outbox.check_silent(Instant::now()) {
                    tracing::warn!("gyrolatd sends no reports: {} published", Online::DaemonUnreachable.text());
                    daemon_said = true;
                }
            }
            next = sub.next() => match next {
                Some(Ok(r)) => {
                    if daemon_said || outbox.status() != Online::Online {
                        tracing::info!("gyrolatd reports at {}", socket.display());
                        daemon_said = false;
                    }
                    outbox.report(r, Instant::now());
                }
                None => break Err("the daemon speaks another major version of the protocol".into()),
                Some(Err(e @ Error::Incompatible { .. })) => break Err(format!("{}: {e}", socket.display())),
                Some(Err(e)) => {
                    if !daemon_said {
                        tracing::warn!("gyrolatd is away ({e}): {} published; retrying", Online::DaemonUnreachable.text());
                        daemon_said = true;
                    }
                    outbox.daemon_away();
                }
            },
            event = session.recv() => match event {
                Some(Session::Up) => {
                    let (url, id) = (&config.mqtt.url, config.client_id());
                    match outage.take() {
                        Some((t, true)) => tracing::info!(
                            "connected to the broker {url} as {id}, {:.1} s after the first failure",
                            t.elapsed().as_secs_f64()
                        ),
                        _ => tracing::info!("connected to the broker {url} as {id}"),
                    }
                    up = true;
                    outbox.connected();
                }
                Some(Session::Down(why)) => {
                    let (_, said) = outage.get_or_insert((Instant::now(), false));
                    if !*said {
                        tracing::warn!(
                            "the broker {}: {why}; retrying every {} s at most, the newest report kept",
                            config.mqtt.url,
                            broker::BACKOFF_MAX.as_secs()
                        );
                        *said = true;
                    }
                    up = false;
                }
                Some(Session::Closed) | None => break Err("the MQTT session ended".into()),
            },
        }
        if up {
            flush(&client, config, &mut outbox);
        } else {
            outbox.drop_stale(Instant::now());
        }
    };
    stop(&client, config, &mut session, up).await;
    outcome
}

/// Hands what is due to the session; what does not fit stays due.
fn flush(client: &rumqttc::v5::AsyncClient, config: &Config, outbox: &mut Outbox) {
    let now = Instant::now();
    for m in outbox.due(now) {
        if !broker::publish(client, config, &m) {
            break;
        }
        outbox.sent(&m);
    }
}

/// A clean stop: `offline`, retained, then a clean disconnect (which suppresses the will, so
/// `offline` must be said by us).
async fn stop(
    client: &rumqttc::v5::AsyncClient,
    config: &Config,
    session: &mut tokio::sync::mpsc::Receiver<Session>,
    up: bool,
) {
    if !up {
        return; // the broker has the will, or nothing of ours
    }
    let offline = Message {
        leaf: "status",
        payload: Online::Offline.text().into(),
        expiry_s: None,
    };
    let sent = broker::publish(client, config, &offline) && client.try_disconnect().is_ok();
    if !sent {
        tracing::warn!("the queue to the broker is full: the broker publishes the will instead");
        return;
    }
    let closed = tokio::time::timeout(STOP_WAIT, async {
        while let Some(e) = session.recv().await {
            if matches!(e, Session::Closed) {
                return true;
            }
        }
        false
    })
    .await;
    if !matches!(closed, Ok(true)) {
        tracing::warn!(
            "no clean disconnect within {} s: the broker publishes the will",
            STOP_WAIT.as_secs()
        );
    }
}
