//! Publishing the estimate: the protocol's messages ([`protocol`]) and the Unix-socket server
//! that fans them out to subscribers (`server.rs`), with the socket hygiene of [`bind`] and
//! the check of who may send `reset` (`control.rs`); the calibrated samples handed on to the
//! clients that ask (`samples.rs`, with their sequence and system-clock time from `stamp.rs`);
//! NMEA 0183 out on a serial port (`nmea.rs`); and the metrics' textfile for node_exporter
//! (`metrics.rs`).

mod client_io;
mod control;
pub(crate) mod metrics;
pub(crate) mod nmea;
pub mod protocol;
pub(crate) mod samples;
pub(crate) mod server;
mod stamp;

pub use server::{BindError, SocketFile, bind};
