//! `gyrolatd`'s wiring: the core loop (`core_loop.rs`), the tasks beside it (`tasks.rs`: the source,
//! `[nmea]`, gpsd), the clients, `[state]` (`keep.rs`, `state.rs`), systemd and signals.
//! [`main`] (`process.rs`, all the binary calls) decides where the listening socket comes from
//! (bound by [`crate::publish::bind`], or passed by systemd: [`crate::systemd::listener`]), the
//! runtime and the signals; [`run`] (`serve.rs`) serves it, so a test can wire the whole daemon
//! in one process. Those two, with their [`DaemonError`] and [`Hooks`] ([`SetLogLevel`]), are
//! what reaches the daemon from outside.
//!
//! The stop: `STOPPING=1`, then the clients and the tasks are told to stop and given
//! `serve.rs`'s `SHUTDOWN_GRACE`, while `[state]`'s last write is made (within `state.rs`'s `STOP_WAIT`),
//! all off the runtime's thread; `process.rs`'s runtime then gives what is still blocked 2 s
//! more. The whole stays within the unit's `TimeoutStopSec=10s`.

mod core_loop;
mod keep;
mod link;
mod process;
mod reload;
mod serve;
mod state;
mod summary;
mod tasks;

pub use core_loop::{Hooks, SetLogLevel};
pub use process::main;
pub use serve::{DaemonError, run};
