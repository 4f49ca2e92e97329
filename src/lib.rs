//! gyrolat: latitude from a strapdown IMU on a fixed base.
#![warn(missing_docs)]

pub mod calibration;
pub mod estimator;
pub mod frame;
pub mod physics;
pub mod sample;
pub mod sim;
