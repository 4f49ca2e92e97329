//! `gyrolat solve`: the latitude from averaged vectors, by hand (METHOD.md §2).

use super::error::{CliError, Stdout};
use crate::frame::text::{AccelUnit, GyroUnit};
use crate::physics::{self, Form, format_dms};
use clap::{Args, ValueEnum};
use nalgebra::Vector3;

/// Which formula, for the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FormArg {
    /// atan2(v, h) with measured norms (METHOD.md §2).
    Atan2,
    /// The paper's arcsin with nominal 9.81 m/s² and 15.04 °/h.
    Paper,
}

impl From<FormArg> for Form {
    fn from(f: FormArg) -> Form {
        match f {
            FormArg::Atan2 => Form::Atan2,
            FormArg::Paper => Form::Paper,
        }
    }
}

/// `gyrolat solve`.
#[derive(Args, Debug)]
pub(crate) struct SolveArgs {
    /// Mean angular rate X,Y,Z.
    #[arg(long, value_parser = super::args::parse_triple, allow_hyphen_values = true)]
    pub gyro: [f64; 3],
    /// Mean specific force X,Y,Z.
    #[arg(long, value_parser = super::args::parse_triple, allow_hyphen_values = true)]
    pub accel: [f64; 3],
    /// Unit of --gyro: deg/h, deg/s or rad/s (the text protocol's units).
    #[arg(long, default_value = "deg/h")]
    pub gyro_unit: GyroUnit,
    /// Unit of --accel: m/s2 or g.
    #[arg(long, default_value = "m/s2")]
    pub accel_unit: AccelUnit,
    /// Latitude formula.
    #[arg(long, value_enum, default_value = "atan2")]
    pub form: FormArg,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// What `solve` prints.
#[derive(Debug, serde::Serialize)]
pub(crate) struct SolveOutput {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Latitude in degrees, minutes, seconds.
    pub lat_dms: String,
    /// `|ω|`, °/h.
    pub earth_rate_deg_h: f64,
    /// `|f|`, m/s².
    pub gravity_m_s2: f64,
}

/// Computes the output, or the reason there is none.
pub(crate) fn solve(args: &SolveArgs) -> Result<SolveOutput, physics::SolveError> {
    let omega = Vector3::from(args.gyro) * args.gyro_unit.to_rad_s();
    let f = Vector3::from(args.accel) * args.accel_unit.to_m_s2();
    let sol = physics::solve(&omega, &f)?;
    let lat = match Form::from(args.form) {
        Form::Atan2 => sol.latitude,
        Form::Paper => physics::solve_paper(&omega, &f)?,
    };
    let lat_deg = lat.to_degrees();
    Ok(SolveOutput {
        lat_deg,
        lat_dms: format_dms(lat_deg).unwrap_or_default(),
        earth_rate_deg_h: physics::rad_s_to_deg_h(sol.earth_rate),
        gravity_m_s2: sol.gravity,
    })
}

/// Runs the subcommand. `Err` exits 1 when there is no latitude.
pub(crate) fn run(args: &SolveArgs) -> Result<(), CliError> {
    let out = solve(args).map_err(|e| CliError::failed("solve", e.to_string(), 1))?;
    let mut stdout = Stdout::new("solve");
    if args.json {
        writeln!(
            stdout,
            "{}",
            serde_json::to_string(&out).expect("plain numbers serialise")
        )?;
    } else {
        writeln!(
            stdout,
            "latitude {:.6}° ({})\n|ω| {:.4} °/h (Earth rate {:.4} °/h)\n|f| {:.5} m/s²",
            out.lat_deg,
            out.lat_dms,
            out.earth_rate_deg_h,
            physics::EARTH_RATE_DEG_H,
            out.gravity_m_s2
        )?;
    }
    stdout.flush()
}
