//! gyrolat: latitude from a strapdown IMU on a fixed base.
//!
//! A parked vehicle's IMU senses the Earth's rotation and gravity; averaged, the angle between
//! them is the latitude, whatever the IMU's tilt or heading (`../shared/design/physics.md`).
//! This crate is the daemon `gyrolatd`, the tool `gyrolat`, and the library both are made of.
//!
//! # The path of one frame
//!
//! ```text
//! source ──bytes──▶ frame ──Sample──▶ pipeline ─▶ estimator ──Estimate──▶ daemon ─▶ publish
//! (serial, CAN,     (KVH, STIM300,    (counts)    (calibration in the     (status,     (Unix
//!  replay, sim)      text, DBC)                    sums, blocks, window)   systemd)     socket)
//! ```
//!
//! A KVH frame read from a serial port by [`source::serial`] is decoded by [`frame::kvh`] into a
//! [`sample::Sample`] (SI rates, body axes, the device's status); [`pipeline::Pipeline`] counts
//! it and hands it to the [`estimator::Estimator`], which sums it into a sub-block, applies the
//! [`calibration`] to the sums, looks for motion and sway, closes 1-second blocks into a sliding
//! window and solves the latitude and its σ with [`physics`]. The [`daemon`] folds in what it
//! knows of the source (closed, silent, ended), and [`publish`] sends the `LATITUDE` report to
//! every subscriber.
//!
//! # Modules
//!
//! - [`sample`]: the one type every layer shares.
//! - [`physics`]: Earth rate, normal gravity, the two latitude forms, error model, budget.
//! - [`frame`]: device decoders and encoders (pure; counted, never erroring on bad input).
//! - [`calibration`]: `M (x − b)` per triad.
//! - [`estimator`]: block window, σ, motion and sway, the status machine (pure).
//! - [`sim`]: the seeded IMU model.
//! - [`pipeline`]: decoded records → estimate, shared by the daemon and `gyrolat replay`.
//! - [`config`]: TOML → validated config, errors naming the dotted key.
//! - [`source`]: the async edges (serial, SocketCAN, replay, simulator).
//! - [`publish`]: the socket protocol and server.
//! - [`notify`]: sd_notify; [`logging`]: tracing for terminals and journald.
//! - [`daemon`]: the wiring of `gyrolatd`; [`cli`]: the subcommands of `gyrolat`.
#![warn(missing_docs)]

pub mod calibration;
pub mod cli;
pub mod config;
pub mod daemon;
pub mod estimator;
pub mod frame;
pub mod logging;
pub mod physics;
pub mod publish;
pub mod sample;
pub mod sim;
pub mod source;
pub mod systemd;
