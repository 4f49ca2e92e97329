//! The windowed latitude estimator (METHOD.md §2–§8, INTERFACE.md §3). Pure: samples and their time
//! come in as arguments; no clock, no I/O.
//!
//! Samples are summed into sub-blocks of 0.1 s (the motion detector's step),
//! sub-blocks into blocks of `block_s`, and blocks into a sliding window of `window_s` (or one
//! running sum since the last reset when `window_s` is 0). The latitude comes from the window
//! means by the atan2 form; its σ from the noise really in those means (the Allan variance of
//! the window's blocks, fitted and carried to the window's length) through the Jacobian of
//! METHOD.md §4, floored by the datasheet figures. The status machine is INTERFACE.md §3.
//!
//! | room | holds |
//! |---|---|
//! | this file | the folder's face: what the rooms below hand out |
//! | `engine` | [`Estimator`]: the per-sample loop, sub-block and block closes, the status machine, and taking up a checkpoint |
//! | `config` | [`EstimatorConfig`], its defaults (the one place they are written), and the block count a latitude needs |
//! | `sums` | what samples are summed into (`Accum`, and `EvenRun`, the hot path) |
//! | `motion` | the motion detector, per sub-block |
//! | `window` | the completed blocks behind the estimate: sliding, or since the last reset |
//! | `stats` | weighted mean of the block means, and the sums the sway analysis reads |
//! | `noise` | the Allan sums of the blocks: the variance of the window's mean |
//! | `vertical` | the turn about the vertical and its noise level, which sway does not reach |
//! | `sway` | the sway analysis and its correction |
//! | `positions` | still segments kept across moves, the rotation between them, and their combination |
//! | `solve` | the window's latitude, σ, scalar checks, attitude and time to converge |
//! | `checkpoint` | going on after a restart: what is carried over, its checks, and the probation of the base |
//! | crate `gyrolat-proto` | what comes out: [`Estimate`], [`Status`], [`Fault`], a report's part, so shared with the socket's clients |
//!
mod checkpoint;
mod config;
mod engine;
mod motion;
mod noise;
mod positions;
mod solve;
mod stats;
mod sums;
mod sway;
mod vertical;
mod window;

pub use checkpoint::{Checkpoint, Refused, Resumed, Verdict};
pub use config::{EstimatorConfig, MIN_BLOCKS};
pub use engine::{Estimator, SourceState};
// What comes out is a report's part too: its types are the protocol's crate's, shared with the
// daemon and the clients.
pub use gyrolat_proto::{ConvergedBy, Estimate, Fault, Faults, Status};

#[cfg(test)]
mod tests;
