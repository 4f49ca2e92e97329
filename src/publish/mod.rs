//! Publishing the estimate: the protocol's messages ([`protocol`]) and the Unix-socket server
//! that fans them out to subscribers (`server.rs`), with the socket hygiene of [`bind`] and
//! the check of who may send `reset` (`control.rs`).

mod control;
pub mod protocol;
pub(crate) mod server;

pub use server::{BindError, SocketFile, bind};
