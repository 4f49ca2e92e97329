//! Publishing the estimate: the protocol's messages ([`protocol`]) and the Unix-socket server
//! that fans them out to subscribers ([`server`]), with the socket hygiene of [`bind`].

pub mod protocol;
pub mod server;

pub use server::{BindError, SocketFile, bind};
