//! `gyrolat-mqtt`: gyrolatd's reports to a fleet's MQTT broker (README, "In a fleet").
//!
//! Three retained topics per vehicle, `<prefix>/<id>/…`: `latitude` (every report, or one per
//! `interval_s`, with an MQTT 5 message expiry of three report spacings so that a stale value
//! cannot look current), `fix` (the last converged report, no expiry) and `status` (`online`,
//! `daemon_unreachable`, `offline`: the last will, and said at a clean stop).
//!
//! [`outbox`] decides what to publish and when (pure); [`broker`] keeps the MQTT session;
//! [`bridge`] runs the two. Nothing from the broker reaches the daemon: the bridge subscribes
//! to nothing.
#![warn(missing_docs, unreachable_pub)]

pub mod bridge;
pub mod broker;
pub mod config;
pub mod outbox;
