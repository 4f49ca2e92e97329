//! gyrolat: latitude from a strapdown IMU on a fixed base.
//!
//! A parked vehicle's IMU senses the Earth's rotation and gravity; averaged, the angle between
//! them is the latitude, whatever the IMU's tilt or heading. This crate is the daemon
//! `gyrolatd`, the tool `gyrolat`, and the library both are made of.
//!
//! The comments cite the repository's own documents by their numbered headings: `METHOD.md
//! §4` is "## 4." of `docs/METHOD.md` (the method, its error model, bound and checks),
//! `INTERFACE.md §3` that of `docs/INTERFACE.md` (CLI, config keys, socket protocol), and
//! `PROTOCOLS.md, "Format A"` a heading of `docs/PROTOCOLS.md` (the devices' byte layouts).
//!
//! # The path of one frame
//!
//! ```text
//! source ──bytes──▶ frame ──Record──▶ estimator ──Estimate──▶ daemon ──LATITUDE──▶ publish
//! (serial, CAN,     (KVH, STIM300,    (calibration in the      (what the source    (Unix
//!  replay, sim)      text, DBC)        sums, blocks, window)    says; systemd)      socket)
//! ```
//!
//! A KVH frame is read from a serial port by the serial source (`source/serial.rs`, a timer:
//! it drains the port every few milliseconds) and decoded by [`frame::kvh`] through
//! [`frame::SerialCodec::records`] into a [`Record`]: a [`Sample`] in SI rates,
//! body axes, with the device's status. The source sends a batch of them to the `daemon`'s
//! core, which feeds them to the [`estimator::Estimator`]: it sums each into a sub-block,
//! applies the [`Calibration`] to the sums, looks for motion and sway, closes 1-second blocks
//! into the window and solves the latitude and its σ with [`physics`]. The core folds in what
//! it knows of the source (closed, silent, ended) and [`publish`] sends the `LATITUDE` report
//! to every subscriber. `gyrolat replay` and the evaluation take the same path from bytes to
//! estimate, without the socket: [`frame::SerialCodec::records`] into
//! [`estimator::Estimator::feed`].
//!
//! # Modules
//!
//! The pure part is the crate `gyrolat-core` (folder `core/`), its modules and root items
//! re-exported here under the same names so that one path reaches every item; a program that only wants bytes in and a
//! latitude out depends on it alone:
//!
//! - [`Sample`], [`Record`], [`DeviceStatus`]: what every layer shares.
//! - [`physics`]: Earth rate, normal gravity, the two latitude forms, error model, budget.
//! - [`frame`]: device decoders and encoders (pure; bad input counted, never an error).
//! - [`Calibration`]: `M (x − b)` per triad, and its sum form.
//! - [`estimator`]: sums, blocks, window, σ, motion and sway, the status machine (pure).
//! - [`sim`]: the seeded IMU model.
//!
//! This crate adds the edges:
//!
//! - [`config`]: TOML → validated config, errors naming the dotted key.
//! - `source` (private): the async edges (serial, SocketCAN, replay, simulator).
//! - [`publish`]: the socket protocol and the server, with its socket hygiene.
//! - [`systemd`]: sd_notify and the socket of socket activation; [`logging`]: tracing for
//!   terminals and journald.
//! - [`daemon`] and [`cli`]: the wiring of `gyrolatd` and the subcommands of `gyrolat`, whose
//!   insides are private. What reaches them from outside is deliberate and small: the two
//!   binaries' mains ([`daemon::main`], [`cli::main`]), the daemon in one process for tests
//!   ([`daemon::run`], [`daemon::Hooks`]), and the offline tools' functions the evaluation and
//!   the tests call ([`cli::tools`]).
#![warn(missing_docs, unreachable_pub)]

pub use gyrolat_core::{
    Calibration, DeviceStatus, Record, Sample, allan, estimator, frame, physics, sim,
};

pub mod cli;
pub mod config;
pub mod daemon;
mod gnss;
pub mod logging;
mod port;
pub mod publish;
mod source;
pub mod systemd;
