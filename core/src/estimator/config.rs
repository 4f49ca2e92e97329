//! The estimator's settings, [`EstimatorConfig`], with their defaults: the one place they are
//! written (the daemon's config takes its keys' defaults from `EstimatorConfig::default()`).

use crate::physics::{self, Datasheet};

/// Blocks needed before the estimator gives a latitude: two for a spread, one more so that the
/// first figure is not a two-point guess.
pub const MIN_BLOCKS: usize = 3;

/// `converged` by the floor when σ, less the turn-on bias no turn observed, is within this
/// fraction over the least it can reach here: four times the averaging would then cut it by
/// under 4 % (the data's part of it is under a third of the floor).
pub(crate) const FLOOR_MARGIN: f64 = 0.05;

// The defaults of [`EstimatorConfig::default`], in datasheet units: the one place they are
// written. The daemon's config takes its keys' defaults from `EstimatorConfig::default()`
// (`gyrolat::config`, `keys.rs`).
const DEFAULT_WINDOW_S: f64 = 300.0;
const DEFAULT_BLOCK_S: f64 = 1.0;
const DEFAULT_MIN_DURATION_S: f64 = 30.0;
const DEFAULT_TARGET_SIGMA_DEG: f64 = 0.1;
/// The noise figures of [`EstimatorConfig::default`]: a KVH 1750 class FOG.
const DEFAULT_DATASHEET: Datasheet = Datasheet::TACTICAL;
/// A tactical FOG's bias repeatability, °/h.
const DEFAULT_GYRO_TURN_ON_BIAS_DEG_H: f64 = 1.0;
/// 1 mg.
const DEFAULT_ACCEL_TURN_ON_BIAS_M_S2: f64 = 0.001 * physics::STANDARD_GRAVITY;
/// A move longer than this starts afresh.
const DEFAULT_MAX_MOVE_S: f64 = 120.0;
const DEFAULT_EARTH_RATE_TOLERANCE_DEG_H: f64 = 1.0;
const DEFAULT_GRAVITY_TOLERANCE_M_S2: f64 = 0.05;
const DEFAULT_SETTLE_S: f64 = 5.0;
/// An attitude change that is motion, not sway.
const DEFAULT_MOTION_DEG: f64 = 0.5;
/// A change of mean specific force that is motion.
const DEFAULT_MOTION_M_S2: f64 = 0.2;

/// The estimator's settings, in SI units (the config layer converts from the file's units).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EstimatorConfig {
    /// Sliding window, seconds; 0 = everything since the last reset.
    pub window_s: f64,
    /// Block length for the data-driven noise estimate, seconds.
    pub block_s: f64,
    /// Never `converged` before this much still data, seconds.
    pub min_duration_s: f64,
    /// `converged` needs σ at or under this, radians.
    pub target_sigma: f64,
    /// Gyro angle random walk, rad/√s: a floor under the data-driven white-noise term.
    pub gyro_arw: f64,
    /// Gyro bias instability, rad/s: adds `(B_g/Ω)²` to σ².
    pub gyro_bias_instability: f64,
    /// Accelerometer velocity random walk, m/s/√s.
    pub accel_vrw: f64,
    /// Accelerometer bias instability, m/s²: adds `(B_a/g)²` to σ².
    pub accel_bias_instability: f64,
    /// Gyro turn-on bias, 1σ per axis, rad/s: a prior on the bias, in σ wherever no turn
    /// observes it (0: the bias is calibrated out).
    pub gyro_turn_on_bias: f64,
    /// Accelerometer turn-on bias, 1σ per axis, m/s².
    pub accel_turn_on_bias: f64,
    /// Keep still positions across moves and combine them (`[averaging] positions = "auto"`).
    pub multi_position: bool,
    /// A move longer than this, seconds, starts afresh.
    pub max_move_s: f64,
    /// `|ω̄|` may differ from Ω by this much (plus 3σ), rad/s.
    pub earth_rate_tolerance: f64,
    /// `|f̄|` may differ from normal gravity by this much (plus 3σ), m/s².
    pub gravity_tolerance: f64,
    /// Height for normal gravity, metres.
    pub height_m: f64,
    /// Still time after motion before averaging restarts, seconds.
    pub settle_s: f64,
    /// Attitude change that counts as motion, radians.
    pub motion_angle: f64,
    /// Change of mean specific force that counts as motion, m/s².
    pub motion_accel: f64,
}

/// The daemon's defaults, for an uncalibrated IMU: a turn-on bias of 1 °/h and 1 mg per axis in
/// σ wherever no turn observes it (in one position: 3.8° of latitude); the noise figures of a
/// tactical FOG of the KVH 1750 class (the simulator's tactical grade's datasheet).
impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            window_s: DEFAULT_WINDOW_S,
            block_s: DEFAULT_BLOCK_S,
            min_duration_s: DEFAULT_MIN_DURATION_S,
            target_sigma: DEFAULT_TARGET_SIGMA_DEG.to_radians(),
            gyro_arw: DEFAULT_DATASHEET.gyro_arw(),
            gyro_bias_instability: DEFAULT_DATASHEET.gyro_bias_instability(),
            accel_vrw: DEFAULT_DATASHEET.accel_vrw(),
            accel_bias_instability: DEFAULT_DATASHEET.accel_bias_instability_m_s2,
            gyro_turn_on_bias: physics::deg_h_to_rad_s(DEFAULT_GYRO_TURN_ON_BIAS_DEG_H),
            accel_turn_on_bias: DEFAULT_ACCEL_TURN_ON_BIAS_M_S2,
            multi_position: true,
            max_move_s: DEFAULT_MAX_MOVE_S,
            earth_rate_tolerance: physics::deg_h_to_rad_s(DEFAULT_EARTH_RATE_TOLERANCE_DEG_H),
            gravity_tolerance: DEFAULT_GRAVITY_TOLERANCE_M_S2,
            height_m: 0.0,
            settle_s: DEFAULT_SETTLE_S,
            motion_angle: DEFAULT_MOTION_DEG.to_radians(),
            motion_accel: DEFAULT_MOTION_M_S2,
        }
    }
}

impl EstimatorConfig {
    /// The daemon's defaults for an IMU whose turn-on biases `[calibration]` has taken out
    /// (this power-up's, measured): no turn-on bias in σ, so one still position can reach the
    /// datasheet's floors. Noise figures: the default's until [`Self::with_datasheet`].
    pub fn for_calibrated_imu() -> Self {
        EstimatorConfig::default().calibrated()
    }

    /// This config with `sheet`'s noise figures as the floors.
    pub fn with_datasheet(self, sheet: Datasheet) -> Self {
        EstimatorConfig {
            gyro_arw: sheet.gyro_arw(),
            gyro_bias_instability: sheet.gyro_bias_instability(),
            accel_vrw: sheet.accel_vrw(),
            accel_bias_instability: sheet.accel_bias_instability_m_s2,
            ..self
        }
    }

    /// This config with no datasheet floors and no turn-on bias: σ from the data alone.
    #[cfg(test)]
    pub(crate) fn without_floors(self) -> Self {
        EstimatorConfig {
            gyro_arw: 0.0,
            gyro_bias_instability: 0.0,
            accel_vrw: 0.0,
            accel_bias_instability: 0.0,
            ..self.calibrated()
        }
    }

    /// This config for an IMU whose turn-on biases are calibrated out (`[calibration]`).
    pub(crate) fn calibrated(self) -> Self {
        EstimatorConfig {
            gyro_turn_on_bias: 0.0,
            accel_turn_on_bias: 0.0,
            ..self
        }
    }
}
