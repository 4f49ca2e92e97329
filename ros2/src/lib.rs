//! `gyrolat-ros2`: gyrolatd's IMU and attitude on ROS 2 topics, for a ROS 2 graph whose IMU
//! port the daemon owns (README, "In a ROS 2 graph"). It reads the daemon's sample stream and
//! reports on its Unix socket and publishes, over RustDDS (no ROS install):
//!
//! - `imu/data_raw` (`sensor_msgs/msg/Imu`): every sample (or every `decimate`-th), in the
//!   IMU's axes, stamped with the stream's system-clock time;
//! - `imu/data` (`sensor_msgs/msg/Imu`): at each report, the orientation the gyrocompass
//!   found, IMU axes to ENU, with the mean rate and force since the report before;
//! - `gyrolat/latitude` (`gyrolat_msgs/msg/Latitude`, the package in `ros2/gyrolat_msgs/`): the
//!   report, transient local;
//! - `/diagnostics` (`diagnostic_msgs/msg/DiagnosticArray`): every second, the daemon's state
//!   (OK converged, WARN converging or moving, ERROR fault, no data, or the daemon unheard).
//!
//! The library is the bridge without its process (`main.rs`), so that the tests can put its
//! messages through the serialiser RustDDS writes with.

pub mod bridge;
pub mod config;
pub mod diag;
pub mod msg;
pub mod orient;
