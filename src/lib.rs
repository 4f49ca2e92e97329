//! gyrolat: latitude from a strapdown IMU on a fixed base.
#![warn(missing_docs)]

pub mod calibration;
pub mod cli;
pub mod config;
pub mod daemon;
pub mod estimator;
pub mod frame;
pub mod logging;
pub mod notify;
pub mod physics;
pub mod pipeline;
pub mod publish;
pub mod sample;
pub mod sim;
pub mod source;
