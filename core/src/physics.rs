//! The physics of `docs/METHOD.md`: Earth rate, normal gravity, the two latitude
//! forms, the linear error model and the sensor budget. Pure functions, no state.
//!
//! Conventions: vectors are in body axes; `ω` is the gyro mean in rad/s, `f` the accelerometer
//! mean in m/s² (specific force, pointing **up** at rest). Angles are radians unless the name
//! says `_deg`.

use nalgebra::Vector3;
use std::f64::consts::PI;

/// Earth's sidereal rotation rate, WGS-84, rad/s (METHOD.md §1).
pub const EARTH_RATE_RAD_S: f64 = 7.292_115_0e-5;
/// Earth's rotation rate in °/h (15.041067 °/h).
pub const EARTH_RATE_DEG_H: f64 = EARTH_RATE_RAD_S * DEG_H_PER_RAD_S;
/// Standard gravity, m/s², the conversion factor from g: 9.80665 exactly, as defined by the 3rd
/// CGPM (1901) and ISO 80000-3. The STIM300 datasheet (TS1524) calls it k0 and uses the same
/// value; the KVH drivers (TRECVT/ros_kvh1750 `types.h`) too.
pub const STANDARD_GRAVITY: f64 = 9.806_65;
/// The paper's nominal gravity in its eq. (1.4), m/s².
pub(crate) const PAPER_GRAVITY: f64 = 9.81;
/// The paper's nominal Earth rate in its eq. (1.4), °/h.
pub(crate) const PAPER_EARTH_RATE_DEG_H: f64 = 15.04;
/// The Earth rate the paper's table is computed with, °/h (METHOD.md §3).
pub(crate) const PAPER_TABLE_EARTH_RATE_DEG_H: f64 = 15.0;
/// The Earth radius the paper's table converts metres to angle with (METHOD.md §3).
pub const PAPER_TABLE_EARTH_RADIUS_M: f64 = 6_371_000.0;
/// The paper's table latitude, degrees.
pub(crate) const PAPER_TABLE_LATITUDE_DEG: f64 = 60.0;
/// The position errors along the meridian of the paper's table, metres.
pub(crate) const PAPER_TABLE_ERRORS_M: [f64; 7] =
    [50.0, 100.0, 200.0, 300.0, 500.0, 1000.0, 2000.0];

/// Somigliana's normal gravity at the equator, WGS-84, m/s² (METHOD.md §7).
const SOMIGLIANA_GAMMA_E: f64 = 9.780_325_335_9;
/// Somigliana's constant k, WGS-84.
const SOMIGLIANA_K: f64 = 0.001_931_852_652_41;
/// First eccentricity squared, WGS-84.
const WGS84_E2: f64 = 0.006_694_379_990_13;
/// Free-air gradient of normal gravity, s⁻² (METHOD.md §7).
const FREE_AIR_GRADIENT: f64 = 3.086e-6;

/// °/h per rad/s.
pub(crate) const DEG_H_PER_RAD_S: f64 = 180.0 / PI * 3600.0;

/// Converts °/h to rad/s.
pub fn deg_h_to_rad_s(x: f64) -> f64 {
    x / DEG_H_PER_RAD_S
}

/// Converts rad/s to °/h.
pub fn rad_s_to_deg_h(x: f64) -> f64 {
    x * DEG_H_PER_RAD_S
}

/// Converts an angle random walk in °/√h to rad/√s (METHOD.md §4).
pub(crate) fn arw_deg_rt_h_to_rad_rt_s(x: f64) -> f64 {
    x.to_radians() / 60.0
}

/// Converts a velocity random walk in m/s/√h to m/s/√s (METHOD.md §4).
pub(crate) fn vrw_m_s_rt_h_to_m_s_rt_s(x: f64) -> f64 {
    x / 60.0
}

/// Why a latitude could not be computed from a pair of mean vectors.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// A component is NaN or infinite.
    #[error("the input vectors are not finite")]
    NotFinite,
    /// The accelerometer mean has no direction.
    #[error("the specific force is zero: no vertical")]
    NoGravity,
    /// The gyro mean is zero.
    #[error("the angular rate is zero: no Earth rate")]
    NoRotation,
    /// The paper's form: `ω·f / (g Ω)` is outside [−1, 1], so `arcsin` has no value.
    #[error("the paper's form is undefined: ω·f / (g Ω) = {argument:.6} is outside [-1, 1]")]
    OutOfDomain {
        /// The value that was given to `arcsin`.
        argument: f64,
    },
}

/// The latitude and the geometry behind it (METHOD.md §2), from mean vectors in body axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solution {
    /// Latitude, radians, north positive.
    pub latitude: f64,
    /// Unit vector up, body axes: `f / |f|`.
    pub up: Vector3<f64>,
    /// Unit vector north, body axes: the horizontal part of `ω`, normalised. Zero at a pole,
    /// where north is undefined.
    pub north: Vector3<f64>,
    /// Vertical Earth-rate component `v = ω·u = Ω sin φ`, rad/s.
    pub vertical_rate: f64,
    /// Horizontal Earth-rate component `h = |ω − v u| = Ω cos φ`, rad/s.
    pub horizontal_rate: f64,
    /// `|ω|`, rad/s.
    pub earth_rate: f64,
    /// `|f|`, m/s².
    pub gravity: f64,
}

/// Latitude by the atan2 form (METHOD.md §2): `φ = atan2(ω·u, |ω − (ω·u) u|)`.
///
/// Divides by no nominal constant, so a common gyro scale error cancels and the result is always
/// within ±90°.
pub fn solve(omega: &Vector3<f64>, f: &Vector3<f64>) -> Result<Solution, SolveError> {
    if !omega.iter().chain(f.iter()).all(|x| x.is_finite()) {
        return Err(SolveError::NotFinite);
    }
    let gravity = f.norm();
    if gravity == 0.0 {
        return Err(SolveError::NoGravity);
    }
    let earth_rate = omega.norm();
    if earth_rate == 0.0 {
        return Err(SolveError::NoRotation);
    }
    let up = f / gravity;
    let vertical_rate = omega.dot(&up);
    let horizontal = omega - vertical_rate * up;
    let horizontal_rate = horizontal.norm();
    let north = if horizontal_rate > 0.0 {
        horizontal / horizontal_rate
    } else {
        Vector3::zeros()
    };
    Ok(Solution {
        latitude: vertical_rate.atan2(horizontal_rate),
        up,
        north,
        vertical_rate,
        horizontal_rate,
        earth_rate,
        gravity,
    })
}

/// Latitude by the paper's eq. (1.4): `φ = arcsin(ω·f / (g Ω))` with nominal `g` = 9.81 m/s²
/// and `Ω` = 15.04 °/h. `omega` in rad/s, `f` in m/s². Outside `arcsin`'s domain it is an
/// error, never a NaN.
pub fn solve_paper(omega: &Vector3<f64>, f: &Vector3<f64>) -> Result<f64, SolveError> {
    if !omega.iter().chain(f.iter()).all(|x| x.is_finite()) {
        return Err(SolveError::NotFinite);
    }
    let argument = omega.dot(f) / (PAPER_GRAVITY * deg_h_to_rad_s(PAPER_EARTH_RATE_DEG_H));
    if !(-1.0..=1.0).contains(&argument) {
        return Err(SolveError::OutOfDomain { argument });
    }
    Ok(argument.asin())
}

impl Solution {
    /// The unit vector, body axes, along which gyro errors move the latitude:
    /// `cos φ · u − sin φ · n`, in the meridian plane, perpendicular to the Earth's axis
    /// (METHOD.md §3).
    pub(crate) fn gyro_sensitive_axis(&self) -> Vector3<f64> {
        self.latitude.cos() * self.up - self.latitude.sin() * self.north
    }

    /// The row `J` of METHOD.md §4: `δφ = J · (δω, δf)`, with `δω` in rad/s and `δf` in m/s².
    #[cfg(test)]
    pub(crate) fn jacobian(&self) -> nalgebra::SVector<f64, 6> {
        let g = self.gyro_sensitive_axis() / self.earth_rate;
        let a = self.north / self.gravity;
        nalgebra::SVector::<f64, 6>::from_column_slice(&[g.x, g.y, g.z, a.x, a.y, a.z])
    }

    /// Latitude change, radians, for small errors in the mean vectors (the linear error model
    /// of METHOD.md §3).
    pub fn error(&self, d_omega: &Vector3<f64>, d_f: &Vector3<f64>) -> f64 {
        self.gyro_sensitive_axis().dot(d_omega) / self.earth_rate
            + self.north.dot(d_f) / self.gravity
    }

    /// Roll and pitch of the body x/y axes from the vertical, and true heading of the body
    /// x-axis from north (METHOD.md §9), radians, relative to local north-east-down.
    /// Heading is `None` at a pole, where north is undefined.
    pub(crate) fn attitude(&self) -> Attitude {
        // Down in body axes is −u; roll and pitch as for a ZYX (heading, pitch, roll) sequence.
        let d = -self.up;
        let pitch = (-d.x).clamp(-1.0, 1.0).asin();
        let roll = d.y.atan2(d.z);
        let heading = if self.horizontal_rate > 0.0 {
            // North and east in body axes; heading is the angle of the body x-axis's horizontal
            // projection from north, positive towards east.
            let east = d.cross(&self.north);
            Some(east.x.atan2(self.north.x).rem_euclid(2.0 * PI))
        } else {
            None
        };
        Attitude {
            roll,
            pitch,
            heading,
        }
    }
}

/// Body attitude relative to local north-east-down, radians (ZYX Euler angles).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Attitude {
    /// Rotation about the body x-axis.
    pub roll: f64,
    /// Rotation about the body y-axis.
    pub pitch: f64,
    /// Heading of the body x-axis from true north, 0…2π; `None` at a pole.
    pub heading: Option<f64>,
}

/// The latitude error of the paper's nominal form, its eq. (4.4), radians:
/// `δφ = δω_up / (Ω cos φ) + δf_north / g + tan φ · δf_up / g`.
#[cfg(test)]
pub(crate) fn paper_form_error(latitude: f64, d_omega_up: f64, d_f_north: f64, d_f_up: f64) -> f64 {
    let omega = deg_h_to_rad_s(PAPER_EARTH_RATE_DEG_H);
    d_omega_up / (omega * latitude.cos())
        + d_f_north / PAPER_GRAVITY
        + latitude.tan() * d_f_up / PAPER_GRAVITY
}

/// Normal gravity on the WGS-84 ellipsoid, Somigliana's formula, less the free-air gradient
/// times `height_m` (METHOD.md §7), m/s².
pub fn normal_gravity(latitude: f64, height_m: f64) -> f64 {
    let s2 = latitude.sin().powi(2);
    SOMIGLIANA_GAMMA_E * (1.0 + SOMIGLIANA_K * s2) / (1.0 - WGS84_E2 * s2).sqrt()
        - FREE_AIR_GRADIENT * height_m
}

/// Which latitude formula.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Form {
    /// `atan2(v, h)` with measured norms (ours, METHOD.md §2).
    Atan2,
    /// `arcsin(ω·f / (g Ω))` with nominal constants (the paper's eq. (1.4)).
    Paper,
}

/// The sensor accuracy a latitude error needs (METHOD.md §3).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Budget {
    /// Gyro drift allowed, °/h.
    pub gyro_drift_deg_h: f64,
    /// Accelerometer error allowed, m/s².
    pub accel_error_m_s2: f64,
    /// Accelerometer error allowed, in units of the gravity used.
    pub accel_error_g: f64,
}

/// The sensor budget for a latitude error `error` (radians) at `latitude` (radians).
///
/// Paper's form, eq. (4.5) and (4.8): `δω = Ω cos φ δφ`, `δg = g cos φ δφ`, with its nominal
/// `Ω` = 15.04 °/h and `g` = 9.81 m/s². Our form: `δω = Ω δφ`, `δg = g δφ`, with the WGS-84
/// Earth rate and normal gravity at the latitude.
pub fn budget(latitude: f64, error: f64, form: Form) -> Budget {
    match form {
        Form::Paper => budget_with(latitude, error, form, PAPER_EARTH_RATE_DEG_H, PAPER_GRAVITY),
        Form::Atan2 => budget_with(
            latitude,
            error,
            form,
            EARTH_RATE_DEG_H,
            normal_gravity(latitude, 0.0),
        ),
    }
}

/// [`budget`] with explicit constants: `earth_rate_deg_h` and `gravity` in m/s².
pub(crate) fn budget_with(
    latitude: f64,
    error: f64,
    form: Form,
    earth_rate_deg_h: f64,
    gravity: f64,
) -> Budget {
    let factor = match form {
        Form::Paper => latitude.cos(),
        Form::Atan2 => 1.0,
    };
    let accel_error_g = factor * error;
    Budget {
        gyro_drift_deg_h: earth_rate_deg_h * factor * error,
        accel_error_m_s2: gravity * accel_error_g,
        accel_error_g,
    }
}

/// One row of the paper's table (METHOD.md §3).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PaperTableRow {
    /// Position error along the meridian, metres.
    pub error_m: f64,
    /// The same as a latitude error, degrees.
    pub error_deg: f64,
    /// The same in arc minutes.
    pub error_arcmin: f64,
    /// Gyro drift allowed, °/h.
    pub gyro_drift_deg_h: f64,
    /// Accelerometer error allowed, m/s² (with the paper's g = 9.81 m/s²).
    pub accel_error_m_s2: f64,
    /// Accelerometer error allowed, g.
    pub accel_error_g: f64,
}

/// The paper's table: φ = 60°, the paper's form, `Ω` = 15 °/h, `δφ = d / R` with
/// `R` = 6371 km.
pub fn paper_table() -> Vec<PaperTableRow> {
    let latitude = PAPER_TABLE_LATITUDE_DEG.to_radians();
    PAPER_TABLE_ERRORS_M
        .iter()
        .map(|&error_m| {
            let error = error_m / PAPER_TABLE_EARTH_RADIUS_M;
            let b = budget_with(
                latitude,
                error,
                Form::Paper,
                PAPER_TABLE_EARTH_RATE_DEG_H,
                PAPER_GRAVITY,
            );
            PaperTableRow {
                error_m,
                error_deg: error.to_degrees(),
                error_arcmin: error.to_degrees() * 60.0,
                gyro_drift_deg_h: b.gyro_drift_deg_h,
                accel_error_m_s2: b.accel_error_m_s2,
                accel_error_g: b.accel_error_g,
            }
        })
        .collect()
}

/// Formats a latitude in degrees, minutes and seconds with a hemisphere letter:
/// `50°27'00.0"N`. `None` for a non-finite value.
pub fn format_dms(lat_deg: f64) -> Option<String> {
    if !lat_deg.is_finite() {
        return None;
    }
    let hemisphere = if lat_deg < 0.0 { 'S' } else { 'N' };
    // Round once, in tenths of an arc second, so that 59.96" carries into the minutes.
    let tenths = (lat_deg.abs() * 36_000.0).round() as u64;
    let deg = tenths / 36_000;
    let min = (tenths % 36_000) / 600;
    let sec_tenths = tenths % 600;
    Some(format!(
        "{deg}°{min:02}'{:02}.{}\"{hemisphere}",
        sec_tenths / 10,
        sec_tenths % 10
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    fn deg_h(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z).map(deg_h_to_rad_s)
    }

    /// The paper's experiments (METHOD.md §12), printed inputs, and the values computed from
    /// them — not the paper's printed results, which do not follow from its inputs.
    const KYIV: ([f64; 3], [f64; 3]) = ([9.426, 11.663, 1.055], [0.0437, 9.8117, 0.0070]);
    const KHARKIV: ([f64; 3], [f64; 3]) = ([9.556, 11.460, 0.057], [0.0236, 9.8092, 0.0626]);

    fn site(s: ([f64; 3], [f64; 3])) -> (Vector3<f64>, Vector3<f64>) {
        (deg_h(s.0[0], s.0[1], s.0[2]), Vector3::from(s.1))
    }

    #[test]
    fn paper_experiments_atan2_form() {
        for (s, want, rate, g) in [
            (KYIV, 51.138646, 15.0329, 9.81180),
            (KHARKIV, 50.314855, 14.9215, 9.80943),
        ] {
            let (w, f) = site(s);
            let sol = solve(&w, &f).unwrap();
            assert!(
                (sol.latitude.to_degrees() - want).abs() < 1e-6,
                "{}",
                sol.latitude.to_degrees()
            );
            assert!((rad_s_to_deg_h(sol.earth_rate) - rate).abs() < 5e-5);
            assert!((sol.gravity - g).abs() < 5e-6);
        }
    }

    #[test]
    fn paper_experiments_paper_form() {
        for (s, want) in [(KYIV, 51.118121), (KHARKIV, 49.770061)] {
            let (w, f) = site(s);
            let lat = solve_paper(&w, &f).unwrap().to_degrees();
            assert!((lat - want).abs() < 1e-6, "{lat}");
        }
    }

    #[test]
    fn dms() {
        assert_eq!(format_dms(50.45).unwrap(), "50°27'00.0\"N");
        assert_eq!(format_dms(-33.8688).unwrap(), "33°52'07.7\"S");
        assert_eq!(format_dms(51.138646).unwrap(), "51°08'19.1\"N");
        assert_eq!(format_dms(49.770061).unwrap(), "49°46'12.2\"N");
        assert_eq!(format_dms(10.999999).unwrap(), "11°00'00.0\"N");
        assert_eq!(format_dms(0.0).unwrap(), "0°00'00.0\"N");
        assert_eq!(format_dms(f64::NAN), None);
    }

    #[test]
    fn budget_check_values() {
        let b = budget(60f64.to_radians(), 1f64.to_radians(), Form::Paper);
        assert!((b.gyro_drift_deg_h - 0.13).abs() < 0.005, "{b:?}");
        let b = budget(60f64.to_radians(), 0.1f64.to_radians(), Form::Paper);
        assert!((b.accel_error_m_s2 - 0.0086).abs() < 0.00005, "{b:?}");
        // Our form needs no cos φ: twice the paper's at 60°.
        let ours = budget(60f64.to_radians(), 1f64.to_radians(), Form::Atan2);
        assert!((ours.gyro_drift_deg_h - EARTH_RATE_DEG_H.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn paper_table_every_cell() {
        // The paper's table as printed: δφ °, δφ ', δω °/h, δg g.
        let printed = [
            [0.000449868, 0.026992053, 5.88577e-05, 3.92384e-06],
            [0.000899735, 0.053984106, 0.000117715, 7.84769e-06],
            [0.00179947, 0.107968213, 0.000235431, 1.56954e-05],
            [0.002699205, 0.161952319, 0.000353146, 2.35431e-05],
            [0.004498676, 0.269920532, 0.000588577, 3.92384e-05],
            [0.008997351, 0.539841063, 0.001177153, 7.84769e-05],
            [0.017994702, 1.079682126, 0.002354307, 0.000156954],
        ];
        let rows = paper_table();
        assert_eq!(rows.len(), printed.len());
        for (row, p) in rows.iter().zip(printed) {
            let ours = [
                row.error_deg,
                row.error_arcmin,
                row.gyro_drift_deg_h,
                row.accel_error_g,
            ];
            for (o, p) in ours.iter().zip(p) {
                assert!((o / p - 1.0).abs() < 0.005, "{o} vs {p}");
            }
        }
    }

    #[test]
    fn somigliana() {
        assert!((normal_gravity(0.0, 0.0) - 9.7803253359).abs() < 1e-10);
        assert!((normal_gravity(PI / 2.0, 0.0) - 9.8321849378).abs() < 1e-9);
        assert!((normal_gravity(0.0, 1000.0) - (9.7803253359 - 3.086e-3)).abs() < 1e-10);
    }

    /// Vectors an ideal IMU senses at `lat` in the NED-aligned attitude.
    fn ideal(lat: f64) -> (Vector3<f64>, Vector3<f64>) {
        let w = EARTH_RATE_RAD_S * Vector3::new(lat.cos(), 0.0, -lat.sin());
        let f = Vector3::new(0.0, 0.0, -normal_gravity(lat, 0.0));
        (w, f)
    }

    #[test]
    fn poles_and_equator_are_finite() {
        for lat in [-90.0f64, 0.0, 90.0] {
            let (w, f) = ideal(lat.to_radians());
            let sol = solve(&w, &f).unwrap();
            assert!((sol.latitude.to_degrees() - lat).abs() < 1e-9);
            assert!(sol.jacobian().iter().all(|x| x.is_finite()));
            let att = sol.attitude();
            assert!(att.roll.is_finite() && att.pitch.is_finite());
        }
    }

    #[test]
    fn paper_form_out_of_domain_is_an_error() {
        // A 10 % scale error at 85° pushes ω·f/(gΩ) past 1.
        let (w, f) = ideal(85f64.to_radians());
        match solve_paper(&(w * 1.1), &f) {
            Err(SolveError::OutOfDomain { argument }) => assert!(argument > 1.0),
            other => panic!("{other:?}"),
        }
        assert!(solve(&(w * 1.1), &f).unwrap().latitude.is_finite());
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let z = Vector3::zeros();
        let (w, f) = ideal(0.5);
        assert_eq!(solve(&w, &z), Err(SolveError::NoGravity));
        assert_eq!(solve(&z, &f), Err(SolveError::NoRotation));
        assert_eq!(
            solve(&Vector3::new(f64::NAN, 0.0, 0.0), &f),
            Err(SolveError::NotFinite)
        );
        assert_eq!(
            solve_paper(&w, &Vector3::new(f64::INFINITY, 0.0, 0.0)),
            Err(SolveError::NotFinite)
        );
    }

    #[test]
    fn error_model_matches_finite_differences() {
        let lat = 50f64.to_radians();
        let (w, f) = ideal(lat);
        let sol = solve(&w, &f).unwrap();
        let eps_w = 1e-9;
        let eps_f = 1e-5;
        for i in 0..3 {
            let mut dw = Vector3::zeros();
            dw[i] = eps_w;
            let mut df = Vector3::zeros();
            df[i] = eps_f;
            let num_w = solve(&(w + dw), &f).unwrap().latitude - sol.latitude;
            let num_f = solve(&w, &(f + df)).unwrap().latitude - sol.latitude;
            assert!(
                (sol.error(&dw, &Vector3::zeros()) - num_w).abs() < 1e-3 * eps_w / EARTH_RATE_RAD_S
            );
            assert!((sol.error(&Vector3::zeros(), &df) - num_f).abs() < 1e-9);
        }
        // In NED: the gyro-sensitive axis is along (sin φ, 0, cos φ)·... up = (0,0,-1), north = x.
        let axis = sol.gyro_sensitive_axis();
        assert!((axis - Vector3::new(-lat.sin(), 0.0, -lat.cos())).norm() < 1e-12);
        // The paper's form: an up-gyro error counts 1/cos φ more.
        let paper = paper_form_error(lat, 1e-7, 0.0, 0.0);
        assert!((paper - 1e-7 / (deg_h_to_rad_s(15.04) * lat.cos())).abs() < 1e-15);
    }

    #[test]
    fn attitude_from_known_rotation() {
        let lat = 45f64.to_radians();
        let (wn, fnv) = ideal(lat);
        let (roll, pitch, heading) = (0.1, -0.2, 2.0);
        let c_nb = Rotation3::from_euler_angles(roll, pitch, heading);
        let sol = solve(&(c_nb.inverse() * wn), &(c_nb.inverse() * fnv)).unwrap();
        let att = sol.attitude();
        assert!((att.roll - roll).abs() < 1e-9, "{att:?}");
        assert!((att.pitch - pitch).abs() < 1e-9, "{att:?}");
        assert!((att.heading.unwrap() - heading).abs() < 1e-9, "{att:?}");
    }

    fn unit_quaternion() -> impl Strategy<Value = Rotation3<f64>> {
        (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
            .prop_filter("non-zero", |(a, b, c, d)| {
                a * a + b * b + c * c + d * d > 1e-3
            })
            .prop_map(|(a, b, c, d)| {
                nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(a, b, c, d))
                    .to_rotation_matrix()
            })
    }

    proptest! {
        #[test]
        fn rotation_invariance(lat_deg in -90.0f64..=90.0, rot in unit_quaternion(),
                               scale in 0.5f64..2.0) {
            let (w, f) = ideal(lat_deg.to_radians());
            let w = w * scale;
            let base = solve(&w, &f).unwrap().latitude.to_degrees();
            let turned = solve(&(rot * w), &(rot * f)).unwrap().latitude.to_degrees();
            prop_assert!((base - lat_deg).abs() < 1e-9);
            prop_assert!((turned - base).abs() < 1e-9, "{} vs {}", turned, base);
            // The paper's form is rotation invariant too, where it is defined.
            if let (Ok(a), Ok(b)) = (solve_paper(&w, &f), solve_paper(&(rot * w), &(rot * f))) {
                prop_assert!((a - b).to_degrees().abs() < 1e-9);
            }
        }

        #[test]
        fn any_finite_input_gives_a_number_or_an_error(
            w in proptest::array::uniform3(-1e3f64..1e3), f in proptest::array::uniform3(-1e3f64..1e3)) {
            let (w, f) = (Vector3::from(w), Vector3::from(f));
            if let Ok(s) = solve(&w, &f) {
                prop_assert!(s.latitude.is_finite() && s.latitude.abs() <= PI / 2.0);
            }
            match solve_paper(&w, &f) {
                Ok(lat) => prop_assert!(lat.is_finite()),
                Err(SolveError::OutOfDomain { argument }) => prop_assert!(argument.abs() > 1.0),
                Err(e) => prop_assert!(false, "{e}"),
            }
        }
    }
}

/// A sensor's datasheet noise figures, in datasheet units (the keys of `[sensor]`): the floors
/// under the data-driven σ, and the simulator's grades.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Datasheet {
    /// Gyro angle random walk, °/√h.
    pub gyro_arw_deg_rt_h: f64,
    /// Gyro bias instability, °/h.
    pub gyro_bias_instability_deg_h: f64,
    /// Accelerometer velocity random walk, m/s/√h.
    pub accel_vrw_m_s_rt_h: f64,
    /// Accelerometer bias instability, m/s².
    pub accel_bias_instability_m_s2: f64,
}

impl Datasheet {
    /// A tactical FOG IMU of the KVH 1750 class: the estimator's default noise figures (the
    /// daemon's default `[sensor]`), and the simulator's tactical grade. The other grades'
    /// figures are the simulator's alone (`sim::Grade::datasheet`).
    pub(crate) const TACTICAL: Datasheet = Datasheet {
        gyro_arw_deg_rt_h: 0.012,
        gyro_bias_instability_deg_h: 0.05,
        accel_vrw_m_s_rt_h: 0.03,
        accel_bias_instability_m_s2: 0.0005,
    };

    /// Gyro angle random walk, rad/√s.
    pub(crate) fn gyro_arw(&self) -> f64 {
        arw_deg_rt_h_to_rad_rt_s(self.gyro_arw_deg_rt_h)
    }

    /// Gyro bias instability, rad/s.
    pub(crate) fn gyro_bias_instability(&self) -> f64 {
        deg_h_to_rad_s(self.gyro_bias_instability_deg_h)
    }

    /// Accelerometer velocity random walk, m/s/√s.
    pub(crate) fn accel_vrw(&self) -> f64 {
        vrw_m_s_rt_h_to_m_s_rt_s(self.accel_vrw_m_s_rt_h)
    }
}
