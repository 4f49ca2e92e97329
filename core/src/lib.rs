//! gyrolat-core: latitude from a strapdown IMU on a fixed base, as a pure library.
//!
//! A parked vehicle's IMU senses the Earth's rotation and gravity; averaged, the angle between
//! them is the latitude, whatever the IMU's tilt or heading. This crate is everything between
//! the device's bytes and that latitude with its σ: the decoders (and encoders) of the device
//! formats, the calibration, and the estimator with its status machine. It does no I/O, reads
//! no clock and starts no thread: the bytes come from the caller, time from the samples. The
//! daemon `gyrolatd` (package `gyrolat`) is its async edge: serial ports, SocketCAN, the socket,
//! systemd.
//!
//! KVH bytes in, latitude out:
//!
//! ```
//! use gyrolat_core::{Estimator, EstimatorConfig, SerialCodec, SerialProtocol};
//! use gyrolat_core::frame::kvh::{self, KvhFormat, KvhSettings};
//! use gyrolat_core::sim::{Grade, ImuSpec, Scenario, Simulator};
//!
//! // Two minutes of a calibrated navigation-grade IMU at 50.45° N, as a KVH 1750 would send
//! // them (Format A, 1000 frames a second, increments in radians and g): the bytes a serial
//! // port would deliver.
//! let settings = KvhSettings::default();
//! let imu = ImuSpec::grade(Grade::Navigation);
//! let mut sim = Simulator::new(imu, Scenario::still(50.45, 2.0, -1.0, 137.0), settings.rate_hz, 1);
//! let mut bytes = Vec::new();
//! for k in 0..120_000u32 {
//!     kvh::encode(&sim.next_sample(), &settings, KvhFormat::A, (k % 128) as u8, &mut bytes);
//! }
//!
//! // The decoder for the device's settings, and an estimator told what the IMU is: here one
//! // whose turn-on biases [`Calibration`] has taken out, with its datasheet's noise.
//! let mut codec = SerialCodec::new(&SerialProtocol::Kvh1750(settings));
//! let mut estimator = Estimator::new(
//!     EstimatorConfig::for_calibrated_imu().with_datasheet(Grade::Navigation.datasheet()),
//! );
//! let mut buf = bytes::BytesMut::from(&bytes[..]);
//! estimator.feed(codec.records(&mut buf));
//!
//! let e = estimator.estimate();
//! let (lat_deg, sigma_deg) = (e.lat_deg.unwrap(), e.sigma_deg.unwrap());
//! assert!((lat_deg - 50.45).abs() < 3.0 * sigma_deg && sigma_deg < 0.1);
//! assert_eq!(e.status, gyrolat_core::Status::Converged);
//! assert_eq!(codec.counts().bad(), 0);
//! ```
//!
//! The units are in the names: `_deg`, `_deg_h` (°/h), `_m_s2`, `_s`; [`EstimatorConfig`]
//! holds SI (rad, rad/s, m/s²) and is built from datasheet units by its constructors.
//! [`Estimate`] reports degrees.
//!
//! The comments cite the repository's documents by their numbered headings: `METHOD.md §4` is
//! "## 4." of `docs/METHOD.md` (the method, its error model, bound and checks), `INTERFACE.md
//! §3` that of `docs/INTERFACE.md` (CLI, config keys, socket protocol), and `PROTOCOLS.md,
//! "Format A"` a heading of `docs/PROTOCOLS.md` (the devices' byte layouts).
//!
//! # Modules
//!
//! - [`Sample`], [`Record`], [`DeviceStatus`]: what every layer shares, at the crate's root.
//! - [`physics`]: Earth rate, normal gravity, the two latitude forms, error model, budget.
//! - [`frame`]: device decoders and encoders (bad input counted, never an error).
//! - [`Calibration`]: `M (x − b)` per triad, and its sum form.
//! - [`estimator`]: sums, blocks, window, σ, motion and sway, the status machine.
//! - [`allan`]: the overlapping Allan deviation of a record, one pass, bounded memory.
//! - [`sim`] (feature `sim`, on by default): the seeded IMU model.
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#![warn(unreachable_pub)]

pub mod allan;
mod calibration;
pub mod estimator;
mod fit;
pub mod frame;
pub mod physics;
mod sample;
#[cfg(feature = "sim")]
pub mod sim;

#[cfg(fuzzing)]
#[doc(hidden)]
pub mod fuzzing;

pub use calibration::Calibration;
pub use estimator::{ConvergedBy, Estimate, Estimator, EstimatorConfig, Status};
pub use frame::{FrameCounts, SerialCodec, SerialProtocol};
pub use physics::Datasheet;
pub use sample::{DeviceStatus, Record, Sample};
