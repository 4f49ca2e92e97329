//! `gyrolat budget`: the sensor accuracy a latitude error needs (METHOD.md §3), and the paper's
//! table.

use super::error::{CliError, Stdout};
use super::solve::FormArg;
use crate::physics::{self, Form, PAPER_TABLE_EARTH_RADIUS_M};
use clap::{ArgGroup, Args};

/// `gyrolat budget`.
#[derive(Args, Debug)]
#[command(group(ArgGroup::new("error").args(["error_deg", "error_arcmin", "error_m"])))]
pub(crate) struct BudgetArgs {
    /// Latitude, degrees.
    #[arg(
        long,
        allow_hyphen_values = true,
        required_unless_present = "paper_table"
    )]
    pub latitude: Option<f64>,
    /// Latitude error, degrees.
    #[arg(long)]
    pub error_deg: Option<f64>,
    /// Latitude error, arc minutes.
    #[arg(long)]
    pub error_arcmin: Option<f64>,
    /// Position error along the meridian, metres (R = 6371 km).
    #[arg(long)]
    pub error_m: Option<f64>,
    /// Latitude formula.
    #[arg(long, value_enum, default_value = "atan2")]
    pub form: FormArg,
    /// Print the source paper's table (φ = 60°, 50–2000 m).
    #[arg(long, conflicts_with_all = ["latitude", "error"])]
    pub paper_table: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The latitude error in radians from whichever flag was given.
fn error_rad(args: &BudgetArgs) -> Option<f64> {
    args.error_deg
        .map(f64::to_radians)
        .or(args.error_arcmin.map(|m| (m / 60.0).to_radians()))
        .or(args.error_m.map(|m| m / PAPER_TABLE_EARTH_RADIUS_M))
}

/// Runs the subcommand. `Err` exits 2 without a latitude and an error, or with one out of
/// range.
pub(crate) fn run(args: &BudgetArgs) -> Result<(), CliError> {
    let mut out = Stdout::new("budget");
    if args.paper_table {
        let rows = physics::paper_table();
        if args.json {
            writeln!(
                out,
                "{}",
                serde_json::to_string(&rows).expect("plain numbers serialise")
            )?;
        } else {
            writeln!(
                out,
                "paper's table: φ = 60°, paper's form, Ω = 15 °/h, R = 6371 km"
            )?;
            writeln!(
                out,
                "{:>8} {:>12} {:>12} {:>14} {:>14} {:>14}",
                "error m", "error °", "error '", "gyro °/h", "accel m/s²", "accel g"
            )?;
            for r in rows {
                writeln!(
                    out,
                    "{:>8} {:>12.9} {:>12.9} {:>14.6e} {:>14.6e} {:>14.6e}",
                    r.error_m,
                    r.error_deg,
                    r.error_arcmin,
                    r.gyro_drift_deg_h,
                    r.accel_error_m_s2,
                    r.accel_error_g
                )?;
            }
        }
        return out.flush();
    }
    let (Some(lat), Some(err)) = (args.latitude, error_rad(args)) else {
        return Err(CliError::failed(
            "budget",
            "give --latitude and one of --error-deg, --error-arcmin, --error-m",
            2,
        ));
    };
    if !(-90.0..=90.0).contains(&lat) || !err.is_finite() || err < 0.0 {
        return Err(CliError::failed(
            "budget",
            "the latitude must be within ±90° and the error a non-negative number",
            2,
        ));
    }
    let b = physics::budget(lat.to_radians(), err, Form::from(args.form));
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&b).expect("plain numbers serialise")
        )?;
    } else {
        writeln!(
            out,
            "for {:.6}° ({:.4}', {:.1} m) at latitude {lat}°, {} form:\n  gyro drift        ≤ {:.4} °/h\n  accelerometer     ≤ {:.4} m/s² ({:.3e} g)",
            err.to_degrees(),
            err.to_degrees() * 60.0,
            err * PAPER_TABLE_EARTH_RADIUS_M,
            match args.form {
                FormArg::Atan2 => "atan2",
                FormArg::Paper => "paper's",
            },
            b.gyro_drift_deg_h,
            b.accel_error_m_s2,
            b.accel_error_g
        )?;
    }
    out.flush()
}
