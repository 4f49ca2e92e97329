//! `gyrolat simulate`: a synthetic IMU stream in any protocol, to a file, a serial device or pty,
//! or stdout, at a given speed.

use super::error::{CliError, note};
use crate::DeviceStatus;
use crate::config::{CanSpec, Config, Protocol, ReplayInput};
use crate::frame::kvh::{KvhFormat, KvhSettings};
use crate::frame::stim300::{self, LineEnd, Stim300Settings};
use crate::frame::text::{Checksum, TextSettings};
use crate::frame::{Emit, SerialProtocol};
use crate::physics;
use crate::sim::{Grade, ImuSpec, Scenario, Simulator, Sway, Turn, Vehicle};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the simulated vehicle does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum ScenarioArg {
    /// Parked, still.
    Still,
    /// Parked in the wind: quasi-static tilts (±--sway-deg at 0.2–2 Hz).
    Sway,
    /// One turn of --turn-deg at --turn-at seconds.
    Turn,
    /// Still positions --turn-deg apart, --dwell seconds each (the paper's Fig. 3 experiment).
    Steps,
    /// Parked and disturbed like the real record of a parked vehicle: engine vibration, rocking,
    /// occupants' tilt steps and a settling suspension, a slow yaw wander (meant for --imu
    /// real-record --rate 100; level and heading north, its x and y are the record's).
    Vehicle,
    /// That record's engine vibration alone: vibration without tilt change.
    Vibration,
}

/// An IMU preset, in place of a grade's figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum ImuPreset {
    /// The parked-vehicle record's ring-laser-gyro IMU: navigation-grade noise, increments in
    /// quanta of 0.1″ and 125 µg·s, a ±0.03 °/h gyro bias per axis (signs from --seed).
    RealRecord,
}

/// KVH message format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum FormatArg {
    /// Format A.
    A,
    /// Format B (timestamp).
    B,
    /// Format C (rotating aux field).
    C,
}

/// `gyrolat simulate`.
#[derive(Args, Debug)]
pub(crate) struct SimulateArgs {
    /// Latitude, degrees.
    #[arg(long, default_value_t = crate::config::NUMBERS.source.latitude_deg.default, allow_hyphen_values = true)]
    pub latitude: f64,
    /// Roll, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub roll: f64,
    /// Pitch, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub pitch: f64,
    /// Heading, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub heading: f64,
    /// Height, metres.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub height: f64,
    /// Sensor grade.
    #[arg(long, default_value = "navigation")]
    pub grade: Grade,
    /// An IMU preset instead of --grade's figures (which have no bias and no quantisation).
    #[arg(long, value_enum)]
    pub imu: Option<ImuPreset>,
    /// Samples per second (default 1000; for candump, the DBC's cycle time).
    #[arg(long)]
    pub rate: Option<f64>,
    /// RNG seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output protocol.
    #[arg(long, value_enum)]
    pub protocol: Protocol,
    /// The DBC for candump output.
    #[arg(long)]
    pub dbc: Option<PathBuf>,
    /// Take the protocol settings from a gyrolatd config: those of the protocol it reads
    /// captures in (its `protocol`; candump with its DBC and signals for a CAN source). Another
    /// --protocol has its defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Simulated seconds.
    #[arg(long)]
    pub duration: f64,
    /// Simulated seconds per wall-clock second; 0 = as fast as possible.
    #[arg(long, default_value_t = 0.0)]
    pub speed: f64,
    /// A file, a serial device or pty, or - for stdout.
    #[arg(long)]
    pub out: PathBuf,
    /// Baud rate when --out is a serial device.
    #[arg(long, default_value_t = crate::config::DEFAULT_BAUD)]
    pub baud: u32,
    /// What the vehicle does.
    #[arg(long, value_enum, default_value = "still")]
    pub scenario: ScenarioArg,
    /// Sway amplitude, degrees.
    #[arg(long, default_value_t = Sway::WIND.amplitude_deg)]
    pub sway_deg: f64,
    /// Heading change of a turn or step, degrees.
    #[arg(long, default_value_t = 30.0, allow_hyphen_values = true)]
    pub turn_deg: f64,
    /// When the turn starts, seconds (default: half the duration).
    #[arg(long)]
    pub turn_at: Option<f64>,
    /// How long a turn takes, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub turn_s: f64,
    /// Seconds at each still position (steps, --positions).
    #[arg(long, default_value_t = 60.0)]
    pub dwell: f64,
    /// Still positions at these headings (degrees from --heading, in order, e.g. 0,180 or
    /// 0,90,180,270), --dwell seconds each, turning for --turn-s between them; composes with
    /// --scenario (e.g. vibration).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub positions: Vec<f64>,
    /// Drive the turns between --positions (a U-turn) with this peak tangential acceleration,
    /// m/s², instead of turning in place.
    #[arg(long, default_value_t = 0.0)]
    pub drive: f64,
    /// Flag the gyro x channel failed from FROM to TO seconds (FROM,TO): the device status the
    /// protocol carries (KVH status byte; the DBC's status signal, 0x01).
    #[arg(long, value_delimiter = ',', value_name = "FROM,TO")]
    pub fail_gyro_x: Vec<f64>,
    /// A turn-on gyro bias drawn from --seed, 1σ per axis, °/h (a power-up's).
    #[arg(long, default_value_t = 0.0)]
    pub turn_on_bias_deg_h: f64,
    /// A turn-on accelerometer bias drawn from --seed, 1σ per axis, mg.
    #[arg(long, default_value_t = 0.0)]
    pub turn_on_bias_mg: f64,
    /// KVH format.
    #[arg(long, value_enum, default_value = "a")]
    pub kvh_format: FormatArg,
    /// STIM300 datagram id (hex like 0x93 or decimal).
    #[arg(long, default_value = "0x93", value_parser = parse_id)]
    pub stim_id: u8,
    /// STIM300: end datagrams with CR LF.
    #[arg(long)]
    pub crlf: bool,
    /// Text: add the `*hh` checksum.
    #[arg(long)]
    pub checksum: bool,
    /// candump: the interface name in the log.
    #[arg(long, default_value = "can0")]
    pub iface: String,
}

fn parse_id(s: &str) -> Result<u8, String> {
    let r = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => s.parse(),
    };
    r.map_err(|e| format!("{s:?}: {e}"))
}

/// Base of candump timestamps: a fixed epoch, so the same seed gives the same file.
pub(crate) const CANDUMP_EPOCH_S: f64 = 1_700_000_000.0;

/// What the output is, with the choices of the arguments, and its sample rate: the config's
/// settings serve the protocol it speaks; any other protocol has its defaults.
fn capture(args: &SimulateArgs) -> Result<(ReplayInput, Emit, f64), String> {
    let config = match &args.config {
        Some(p) => Some(Config::load(p).map_err(|e| e.to_string())?),
        None => None,
    };
    let capture = config.as_ref().map(Config::capture);
    let rate = args
        .rate
        .unwrap_or(crate::config::NUMBERS.source.rate_hz.default);
    if !(rate.is_finite() && rate > 0.0) {
        return Err(format!("--rate {rate}: must be positive"));
    }
    let emit = Emit {
        kvh_format: match args.kvh_format {
            FormatArg::A => KvhFormat::A,
            FormatArg::B => KvhFormat::B,
            FormatArg::C => KvhFormat::C,
        },
        stim300_datagram: args.stim_id,
        stim300_line_end: if args.crlf {
            LineEnd::CrLf
        } else {
            LineEnd::Bare
        },
        text_checksum: if args.checksum {
            Checksum::Appended
        } else {
            Checksum::Omitted
        },
        can_interface: args.iface.clone(),
        candump_epoch_s: CANDUMP_EPOCH_S,
    };
    let serial = |p| Ok((ReplayInput::Serial(p), emit.clone(), rate));
    match args.protocol {
        Protocol::Kvh1750 => serial(SerialProtocol::Kvh1750(KvhSettings {
            rate_hz: rate,
            ..match capture {
                Some(ReplayInput::Serial(SerialProtocol::Kvh1750(k))) => k,
                _ => KvhSettings::default(),
            }
        })),
        Protocol::Stim300 => {
            if stim300::Layout::of(args.stim_id).is_none() {
                return Err(format!(
                    "--stim-id {:#04x} is not a STIM300 datagram id",
                    args.stim_id
                ));
            }
            serial(SerialProtocol::Stim300(Stim300Settings {
                rate_hz: rate,
                ..match capture {
                    Some(ReplayInput::Serial(SerialProtocol::Stim300(st))) => st,
                    _ => Stim300Settings::default(),
                }
            }))
        }
        Protocol::Text => serial(SerialProtocol::Text(match capture {
            Some(ReplayInput::Serial(SerialProtocol::Text(t))) => t,
            _ => TextSettings::default(),
        })),
        Protocol::Candump => {
            let can = match capture {
                Some(ReplayInput::Candump(can)) => Some(can),
                _ => None,
            };
            let spec = match (&args.dbc, can) {
                (Some(p), can) => CanSpec::new(
                    p.clone(),
                    std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?,
                    can.map(|c| c.signals).unwrap_or_default(),
                    args.rate,
                ),
                (None, Some(can)) => can.at_rate(args.rate),
                (None, None) if config.is_some() => {
                    return Err("the config reads no candump: give --dbc".into());
                }
                (None, None) => return Err("candump output needs --dbc (or --config)".into()),
            }
            .map_err(|e| e.to_string())?;
            let rate = 1.0 / spec.mapping().period_s();
            Ok((ReplayInput::Candump(Box::new(spec)), emit, rate))
        }
    }
}

/// The scenario from the arguments.
fn scenario(args: &SimulateArgs) -> Scenario {
    let mut s = Scenario::still(args.latitude, args.roll, args.pitch, args.heading);
    s.height_m = args.height;
    match args.scenario {
        ScenarioArg::Still => {}
        ScenarioArg::Sway => {
            s.sway = Some(Sway {
                amplitude_deg: args.sway_deg,
                ..Sway::WIND
            })
        }
        ScenarioArg::Turn => s.turns.push(Turn {
            start_s: args.turn_at.unwrap_or(args.duration / 2.0),
            duration_s: args.turn_s,
            delta_deg: args.turn_deg,
            driven_m_s2: 0.0,
        }),
        ScenarioArg::Steps => {
            let count = ((args.duration + args.turn_s) / (args.dwell + args.turn_s))
                .floor()
                .max(1.0) as usize;
            s = s.steps(count, args.turn_deg, args.dwell, args.turn_s);
        }
        ScenarioArg::Vehicle => s.vehicle = Some(Vehicle::REAL_RECORD),
        ScenarioArg::Vibration => s.vehicle = Some(Vehicle::VIBRATION),
    }
    if !args.positions.is_empty() {
        s = s.positions(&args.positions, args.dwell, args.turn_s, args.drive);
    }
    s
}

/// The IMU's error model from the arguments.
fn imu(args: &SimulateArgs) -> ImuSpec {
    let spec = match args.imu {
        None => ImuSpec::grade(args.grade),
        Some(ImuPreset::RealRecord) => ImuSpec::real_record(args.seed),
    };
    spec.with_turn_on(
        physics::deg_h_to_rad_s(args.turn_on_bias_deg_h),
        args.turn_on_bias_mg * 1e-3 * physics::STANDARD_GRAVITY,
        args.seed,
    )
}

/// Opens the output: stdout, a serial device (raw, at `baud`), or a file.
fn open(args: &SimulateArgs) -> Result<Box<dyn Write>, String> {
    if args.out.as_os_str() == "-" {
        return Ok(Box::new(std::io::stdout().lock()));
    }
    use std::os::unix::fs::FileTypeExt;
    let is_char = std::fs::metadata(&args.out)
        .map(|m| m.file_type().is_char_device())
        .unwrap_or(false);
    if is_char {
        let port = tokio_serial::new(args.out.to_string_lossy(), args.baud)
            .timeout(Duration::from_secs(3600))
            .open()
            .map_err(|e| format!("{}: {e}", args.out.display()))?;
        Ok(Box::new(port))
    } else {
        let f =
            std::fs::File::create(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
        Ok(Box::new(std::io::BufWriter::new(f)))
    }
}

/// Runs the subcommand. `Err` exits 2 for an invalid argument, an unreadable `--config` or
/// `--dbc`, an output that cannot be opened, or a write error; a write whose reader went
/// away is a broken pipe (exit 0, with no summary).
pub(crate) fn run(args: &SimulateArgs) -> Result<(), CliError> {
    let fail = |e: String| CliError::failed("simulate", e, 2);
    if !(-90.0..=90.0).contains(&args.latitude) {
        return Err(fail(format!(
            "--latitude {} is outside ±90°",
            args.latitude
        )));
    }
    if !matches!(args.fail_gyro_x[..], [] | [_, _]) {
        return Err(fail(
            "--fail-gyro-x takes FROM,TO: two times, seconds".into(),
        ));
    }
    let (slowest, fastest) = crate::config::NUMBERS.source.speed.range;
    if !(args.duration.is_finite()
        && args.duration >= 0.0
        && (args.speed == 0.0 || (slowest..=fastest).contains(&args.speed)))
    {
        return Err(fail(format!(
            "--duration must be 0 or more, --speed 0 (as fast as possible) or {slowest} to {fastest}"
        )));
    }
    let (output, emit, rate) = capture(args).map_err(fail)?;
    let mut out = open(args).map_err(fail)?;
    let mut sim = Simulator::new(imu(args), scenario(args), rate, args.seed);
    let n = (args.duration * rate).round() as u64;
    let start = Instant::now();
    let mut buf = Vec::with_capacity(64 * 1024);
    let mut written = 0u64;
    for i in 0..n {
        let mut s = sim.next_sample();
        if let [from, to] = args.fail_gyro_x[..]
            && (from..to).contains(&s.time_s)
        {
            // The device flags its gyro x channel: bit 0 of the KVH and imu.dbc layouts.
            s.status = DeviceStatus::new([false, true, true], [true; 3], 0x01);
        }
        output
            .encode(i, &s, &emit, &mut buf)
            .map_err(|e| fail(e.to_string()))?;
        let last = i + 1 == n;
        // Write in chunks: at least every 10 ms of simulated time when paced, 64 kB otherwise.
        let paced_flush = args.speed > 0.0 && (i + 1) % ((rate / 100.0).ceil() as u64).max(1) == 0;
        if last || paced_flush || buf.len() >= 60 * 1024 {
            if args.speed > 0.0 {
                let due = Duration::try_from_secs_f64(s.time_s / args.speed)
                    .ok()
                    .and_then(|d| start.checked_add(d));
                if let Some(wait) = due.and_then(|d| d.checked_duration_since(Instant::now())) {
                    std::thread::sleep(wait);
                }
            }
            // Stdout, a file or a serial port alike: a reader gone (a pipe to `head`, or a
            // FIFO) is a broken pipe, anything else a write error.
            out.write_all(&buf)
                .and_then(|_| out.flush())
                .map_err(|source| CliError::Write {
                    tool: "simulate",
                    what: "writing",
                    code: 2,
                    source,
                })?;
            written += buf.len() as u64;
            buf.clear();
        }
    }
    let imu = match args.imu {
        None => args.grade.as_str(),
        Some(ImuPreset::RealRecord) => "real-record",
    };
    note(format_args!(
        "gyrolat simulate: {n} samples ({written} bytes) of a {imu} IMU at {}°, {:?}\n",
        args.latitude, args.protocol
    ));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: SimulateArgs,
    }

    fn parse(extra: &[&str]) -> SimulateArgs {
        let base = [
            "gyrolat",
            "--protocol",
            "text",
            "--duration",
            "1",
            "--out",
            "-",
        ];
        Cli::try_parse_from(base.iter().chain(extra)).unwrap().args
    }

    #[test]
    fn the_defaults_are_a_still_grade_imu() {
        let args = parse(&[]);
        assert_eq!(args.imu, None);
        assert_eq!(imu(&args), ImuSpec::grade(Grade::Navigation));
        let s = scenario(&args);
        assert_eq!(s, Scenario::still(s.latitude_deg, 0.0, 0.0, 0.0));
    }

    #[test]
    fn vehicle_and_vibration_scenarios_and_the_record_s_imu() {
        let args = parse(&[
            "--scenario",
            "vehicle",
            "--imu",
            "real-record",
            "--seed",
            "4",
            "--latitude",
            "45",
            "--heading",
            "30",
        ]);
        assert_eq!(scenario(&args), Scenario::vehicle(45.0, 0.0, 0.0, 30.0));
        assert_eq!(imu(&args), ImuSpec::real_record(4));
        let args = parse(&["--scenario", "vibration", "--grade", "tactical"]);
        assert_eq!(scenario(&args).vehicle, Some(Vehicle::VIBRATION));
        assert_eq!(imu(&args), ImuSpec::grade(Grade::Tactical));
    }
}
