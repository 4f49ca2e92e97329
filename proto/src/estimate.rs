//! What the estimator says, and a report carries: the [`Estimate`], its [`Status`] (INTERFACE.md §3) and the failing
//! checks ([`Fault`]s).

/// The convergence status of INTERFACE.md §3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// No valid frames.
    NoData,
    /// Motion detected; the window was dropped.
    Moving,
    /// Averaging; σ above target or `min_duration_s` not reached.
    Converging,
    /// σ at or under target, still for at least `min_duration_s`, checks pass.
    Converged,
    /// A scalar check or the sensor's own status fails.
    Fault,
}

impl Status {
    /// The protocol's name for it.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::NoData => "no_data",
            Status::Moving => "moving",
            Status::Converging => "converging",
            Status::Converged => "converged",
            Status::Fault => "fault",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a report is `converged` (INTERFACE.md §3): "stop waiting", for one of two reasons.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConvergedBy {
    /// σ is at or under `target_sigma_deg`.
    Target,
    /// More averaging in the positions held cannot cut σ meaningfully: σ, less the turn-on
    /// bias no turn observed (waiting never removes it), is within
    /// gyrolat-core's `FLOOR_MARGIN` of the least it can reach; `advice` says what a
    /// turn would buy.
    Floor,
}

impl ConvergedBy {
    /// The protocol's name for it.
    pub fn as_str(self) -> &'static str {
        match self {
            ConvergedBy::Target => "target",
            ConvergedBy::Floor => "floor",
        }
    }
}

/// A failing check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Fault {
    /// `|ω̄|` is not the Earth rate.
    EarthRate = 1,
    /// `|f̄|` is not normal gravity.
    Gravity = 2,
    /// The device flags a channel invalid, or its built-in test fails.
    SensorStatus = 4,
    /// The source has gone silent (gyrolat-core's `SourceState::Silent`: the
    /// caller, which has the clock, says so).
    Stale = 8,
}

impl Fault {
    /// Every fault, in the order they are reported.
    pub const ALL: [Fault; 4] = [
        Fault::EarthRate,
        Fault::Gravity,
        Fault::SensorStatus,
        Fault::Stale,
    ];

    /// The protocol's name for it.
    pub fn as_str(self) -> &'static str {
        match self {
            Fault::EarthRate => "earth_rate",
            Fault::Gravity => "gravity",
            Fault::SensorStatus => "sensor_status",
            Fault::Stale => "stale",
        }
    }
}

/// A set of [`Fault`]s; on the wire, the list of their names in [`Fault::ALL`]'s order (a name
/// this version does not know is left out when read).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Faults(u8);

impl serde::Serialize for Faults {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter().map(Fault::as_str))
    }
}

impl<'de> serde::Deserialize<'de> for Faults {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let names = Vec::<String>::deserialize(d)?;
        let mut faults = Faults::default();
        for f in Fault::ALL {
            if names.iter().any(|n| n == f.as_str()) {
                faults.insert(f);
            }
        }
        Ok(faults)
    }
}

impl Faults {
    /// Adds a fault.
    pub fn insert(&mut self, fault: Fault) {
        self.0 |= fault as u8;
    }

    /// Whether the set holds `fault`.
    pub fn contains(self, fault: Fault) -> bool {
        self.0 & fault as u8 != 0
    }

    /// True when no check fails.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The faults in the set.
    pub fn iter(self) -> impl Iterator<Item = Fault> {
        Fault::ALL.into_iter().filter(move |f| self.contains(*f))
    }
}

/// What the estimator knows now. Serialised, its fields are those of a `LATITUDE` report
/// (INTERFACE.md §3) under the same names; reading one, a field a report leaves out takes its
/// [`Estimate::EMPTY`] value.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Estimate {
    /// The convergence status.
    pub status: Status,
    /// Latitude, degrees north positive, atan2 form.
    pub lat_deg: Option<f64>,
    /// 1-σ uncertainty of `lat_deg`, degrees.
    pub sigma_deg: Option<f64>,
    /// The σ that more averaging in the positions held can reach at best (the sensor's bias
    /// floors and the turn-on bias no turn observed; with a sliding window, also the data's
    /// noise in a full window), degrees.
    pub sigma_floor_deg: Option<f64>,
    /// Why the status is `converged`; `None` when it is not.
    pub converged_by: Option<ConvergedBy>,
    /// Whether waiting here can no longer cut σ meaningfully (what `converged` by the floor
    /// needs): σ less the turn-on bias no turn observed is within gyrolat-core's `FLOOR_MARGIN` of what it
    /// can reach.
    pub waited_out: bool,
    /// Seconds of still data behind the estimate.
    pub window_s: f64,
    /// Seconds of the window carried over from before a restart (gyrolat-core's `Estimator::resume`); 0
    /// when none.
    pub resumed_s: f64,
    /// Samples behind the estimate.
    pub samples: u64,
    /// Estimated seconds until `converged`; `None` if unknown or unreachable.
    pub eta_s: Option<f64>,
    /// `|ω̄|`, °/h.
    pub earth_rate_deg_h: Option<f64>,
    /// `|f̄|`, m/s².
    pub gravity_m_s2: Option<f64>,
    /// Failing checks.
    pub faults: Faults,
    /// Latitude by the paper's form (nominal constants), degrees; `None` where undefined.
    pub lat_paper_deg: Option<f64>,
    /// Roll of the body, degrees (METHOD.md §9).
    pub roll_deg: Option<f64>,
    /// Pitch of the body, degrees.
    pub pitch_deg: Option<f64>,
    /// True heading of the body x-axis, degrees, 0…360; `None` at a pole.
    pub heading_deg: Option<f64>,
    /// 1-σ of roll and pitch, degrees: the accelerometers' horizontal noise over g.
    pub tilt_sigma_deg: Option<f64>,
    /// 1-σ of the heading, degrees: the east gyro noise (and bias floor) over the horizontal
    /// Earth rate `Ω cos φ`, so poor near the poles (METHOD.md §9).
    pub heading_sigma_deg: Option<f64>,
    /// The window sways (wind on a parked vehicle) and the estimate is sway-compensated.
    pub sway: bool,
    /// Still positions combined into the estimate, this one included; 0 without an estimate.
    pub positions: u8,
    /// The smallest arc of heading that holds every combined position's, degrees.
    pub heading_spread_deg: Option<f64>,
    /// The gyro bias per body axis, °/h, where the turns observed it (its prior σ halved at
    /// least); `None` where not.
    pub gyro_bias_deg_h: [Option<f64>; 3],
    /// 1-σ of each [`Estimate::gyro_bias_deg_h`], °/h.
    pub gyro_bias_sigma_deg_h: [Option<f64>; 3],
    /// A turn, degrees about the vertical, after which one more position would cut σ by more
    /// than half; `None` when none would (or positions are not kept).
    pub advice_turn_deg: Option<f64>,
    /// The σ after the advised turn and one more position like this one, degrees.
    pub advice_sigma_deg: Option<f64>,
    /// The mean gyro vector now less the Earth rate the estimate implies, body axes, °/h: the
    /// bias this power-up shows, in its observable part only (in one position, the excess of
    /// `|ω̄|` over Ω along ω̄; after turns, the vertical bias too).
    pub gyro_residual_deg_h: Option<[f64; 3]>,
    /// The mean specific force now less the normal gravity the estimate implies, body axes,
    /// m/s² (in one position: the excess of `|f̄|` over γ along up).
    pub accel_residual_m_s2: Option<[f64; 3]>,
}

/// The heading is valid (INTERFACE.md §2, `[nmea]`: `HDT` sent) when the
/// estimate is `converged` and the heading's σ is at most this, degrees: what a marine
/// gyrocompass's heading holds to.
pub const HEADING_VALID_SIGMA_DEG: f64 = 1.0;

impl Estimate {
    /// The heading, degrees, if it is valid ([`HEADING_VALID_SIGMA_DEG`]): the one rule for
    /// every output that says whether it has a heading.
    pub fn valid_heading_deg(&self) -> Option<f64> {
        match (self.status, self.heading_deg, self.heading_sigma_deg) {
            (Status::Converged, Some(h), Some(s)) if s <= HEADING_VALID_SIGMA_DEG => Some(h),
            _ => None,
        }
    }

    /// The estimate before any data.
    pub const EMPTY: Estimate = Estimate {
        status: Status::NoData,
        lat_deg: None,
        sigma_deg: None,
        sigma_floor_deg: None,
        converged_by: None,
        waited_out: false,
        window_s: 0.0,
        resumed_s: 0.0,
        samples: 0,
        eta_s: None,
        earth_rate_deg_h: None,
        gravity_m_s2: None,
        faults: Faults(0),
        lat_paper_deg: None,
        roll_deg: None,
        pitch_deg: None,
        heading_deg: None,
        tilt_sigma_deg: None,
        heading_sigma_deg: None,
        sway: false,
        positions: 0,
        heading_spread_deg: None,
        gyro_bias_deg_h: [None; 3],
        gyro_bias_sigma_deg_h: [None; 3],
        advice_turn_deg: None,
        advice_sigma_deg: None,
        gyro_residual_deg_h: None,
        accel_residual_m_s2: None,
    };
}

impl Default for Estimate {
    /// [`Estimate::EMPTY`].
    fn default() -> Self {
        Estimate::EMPTY
    }
}
