//! The orientation of `imu/data`: the rotation from the IMU's axes to ENU (REP 103), from the
//! attitude the gyrocompass found (METHOD.md §9: roll, pitch and the true heading of the body x
//! axis, Euler angles in the heading-pitch-roll order relative to north-east-down).

use crate::msg::{Quaternion, diagonal};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

/// North-east-down to east-north-up: x and y swap, z turns over (a proper rotation).
fn ned_to_enu() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 1.0, 0.0, //
        1.0, 0.0, 0.0, //
        0.0, 0.0, -1.0,
    ))
}

/// The rotation taking a vector in the IMU's axes to ENU, for the report's angles in degrees.
/// The body x axis's yaw (from east, anticlockwise seen from above) is then 90° − heading.
pub fn imu_to_enu(roll_deg: f64, pitch_deg: f64, heading_deg: f64) -> UnitQuaternion<f64> {
    // nalgebra's Euler angles are R = Rz(yaw) Ry(pitch) Rx(roll): the aerospace body-to-NED
    // matrix, with the heading as yaw.
    let body_to_ned = Rotation3::from_euler_angles(
        roll_deg.to_radians(),
        pitch_deg.to_radians(),
        heading_deg.to_radians(),
    );
    UnitQuaternion::from_rotation_matrix(&(ned_to_enu() * body_to_ned))
}

/// As the message writes it.
pub fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// The orientation's covariance, rad², about ENU's fixed x, y, z: the tilt's σ on roll and pitch
/// (the report gives one figure for both, the larger horizontal one), the heading's on yaw.
pub fn covariance(tilt_sigma_deg: f64, heading_sigma_deg: f64) -> [f64; 9] {
    let (t, h) = (tilt_sigma_deg.to_radians(), heading_sigma_deg.to_radians());
    diagonal([t * t, t * t, h * h])
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// The body-to-NED matrix as a textbook writes it (Titterton & Weston, eq. 3.47): the
    /// check is against it, not against nalgebra's Euler angles.
    fn textbook(roll: f64, pitch: f64, heading: f64) -> Matrix3<f64> {
        let (sf, cf) = roll.to_radians().sin_cos();
        let (st, ct) = pitch.to_radians().sin_cos();
        let (sp, cp) = heading.to_radians().sin_cos();
        Matrix3::new(
            ct * cp,
            -cf * sp + sf * st * cp,
            sf * sp + cf * st * cp,
            ct * sp,
            cf * cp + sf * st * sp,
            -sf * cp + cf * st * sp,
            -st,
            sf * ct,
            cf * ct,
        )
    }

    /// What a parked IMU at this attitude and latitude senses, in its own axes, and the
    /// rotation applied to it: the force goes to up, the rate's horizontal part to north, and
    /// yaw of x is 90° − heading.
    #[test]
    fn the_sensed_vectors_go_to_up_and_north() {
        let (lat, omega, g) = (50.45_f64.to_radians(), 7.292115e-5, 9.81);
        let force_ned = Vector3::new(0.0, 0.0, -g);
        let rate_ned = Vector3::new(omega * lat.cos(), 0.0, -omega * lat.sin());
        for (roll, pitch, heading) in [(0.0, 0.0, 0.0), (3.0, -2.0, 137.0), (-12.0, 25.0, 301.5)] {
            let c = textbook(roll, pitch, heading);
            let (f, w) = (c.transpose() * force_ned, c.transpose() * rate_ned);
            let q = imu_to_enu(roll, pitch, heading);
            let up = q * f;
            let angle = up.angle(&Vector3::z()).to_degrees();
            assert!(angle < 1e-9, "force {angle}° off up at {heading}");
            let horizontal = {
                let e = q * w;
                Vector3::new(e.x, e.y, 0.0)
            };
            let angle = horizontal.angle(&Vector3::y()).to_degrees();
            assert!(angle < 1e-9, "rate {angle}° off north at {heading}");
            let x = q * Vector3::x();
            let yaw = x.y.atan2(x.x).to_degrees();
            let want = 90.0 - heading;
            let off = (yaw - want + 540.0).rem_euclid(360.0) - 180.0;
            assert!(off.abs() < 1e-9, "yaw {yaw} against {want}");
        }
    }

    #[test]
    fn the_covariance_is_the_sigmas_squared_in_radians() {
        let c = covariance(0.5, 2.0);
        assert!((c[0] - 0.5_f64.to_radians().powi(2)).abs() < 1e-18);
        assert_eq!(c[0], c[4]);
        assert!((c[8] - 2.0_f64.to_radians().powi(2)).abs() < 1e-18);
        assert_eq!(c.iter().filter(|v| **v != 0.0).count(), 3);
    }
}
