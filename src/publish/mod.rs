//! Publishing the estimate: the protocol's messages ([`protocol`]) and the Unix-socket server
//! that fans them out to subscribers ([`server`]).

pub mod protocol;
pub mod server;
