//! Publishing the estimate: the protocol's messages ([`protocol`]) and the Unix-socket server
//! that fans them out to subscribers (`server.rs`), with the socket hygiene of [`bind`] and
//! the check of who may send `reset` (`control.rs`); and NMEA 0183 out on a serial port
//! (`nmea.rs`).

mod control;
pub(crate) mod nmea;
pub mod protocol;
pub(crate) mod server;

pub use server::{BindError, SocketFile, bind};
