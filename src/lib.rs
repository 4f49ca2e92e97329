//! gyrolat: latitude from a strapdown IMU on a fixed base.
#![warn(missing_docs)]

pub mod frame;
pub mod sample;
