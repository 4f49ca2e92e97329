//! `gyrolat replay` at full speed, the whole process, beside two yardsticks in the same run:
//! `cat` of the same capture into /dev/null (what reading the file costs), and the CRC alone
//! over its frames, in this process (the least any checked decoder must do)
//! (docs/BENCHMARKS.md, "Replay").
//!
//!     cargo bench --bench replay
//!
//! The capture: 2 000 000 KVH 1750 Format A frames of a tactical IMU at 1 kHz (72 MB), in a
//! temporary file, replayed with the default config (a 300 s sliding window). Each command runs
//! `ROUNDS` times, in turn; the median and the best are reported, as frames per second.

mod common;

use gyrolat::frame::kvh;
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator};
use std::hint::black_box;
use std::process::{Command, Stdio};
use std::time::Instant;

const FRAMES: usize = 2_000_000;
const ROUNDS: usize = 9;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a filter that is not ours skips this benchmark.
    if std::env::args()
        .skip(1)
        .any(|a| !a.starts_with('-') && !"replay".contains(&a))
    {
        return;
    }
    let settings = kvh::KvhSettings::default();
    let sim = Simulator::new(
        ImuSpec::grade(Grade::Tactical),
        Scenario::still(50.45, 1.5, -2.0, 40.0),
        1000.0,
        1,
    );
    let mut bytes = Vec::with_capacity(FRAMES * common::KVH_LEN);
    for (i, s) in sim.take(FRAMES).enumerate() {
        kvh::encode(
            &s,
            &settings,
            kvh::KvhFormat::A,
            (i % 128) as u8,
            &mut bytes,
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture.bin");
    std::fs::write(&capture, &bytes).unwrap();
    let config = dir.path().join("replay.toml");
    std::fs::write(
        &config,
        format!(
            "[source]\nkind = \"replay\"\nfile = \"{}\"\n",
            capture.display()
        ),
    )
    .unwrap();

    let time = |cmd: &mut Command| {
        let t = Instant::now();
        let status = cmd.stdout(Stdio::null()).status().unwrap();
        assert!(status.success());
        t.elapsed().as_secs_f64()
    };
    let (mut replay, mut cat, mut crc) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..ROUNDS {
        replay.push(time(
            Command::new(env!("CARGO_BIN_EXE_gyrolat"))
                .args(["replay", "--json", "--config"])
                .arg(&config),
        ));
        cat.push(time(Command::new("cat").arg(&capture)));
        let t = Instant::now();
        black_box(bytes.chunks_exact(common::KVH_LEN).fold(0u32, |x, f| {
            x ^ common::crc32_mpeg2(&f[..common::KVH_LEN - 4])
        }));
        crc.push(t.elapsed().as_secs_f64());
    }
    // The replay read every frame.
    let out = Command::new(env!("CARGO_BIN_EXE_gyrolat"))
        .args(["replay", "--json", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["frames"]["good"], FRAMES as u64, "{report}");

    println!(
        "replay: {FRAMES} KVH Format A frames ({} MB), {ROUNDS} rounds, in turn",
        bytes.len() / 1_000_000
    );
    println!(
        "  {:44} {:>10} {:>12} {:>10}",
        "", "median s", "M frames/s", "best s"
    );
    for (name, xs) in [
        ("gyrolat replay (the whole process)", &replay),
        ("cat of the capture into /dev/null", &cat),
        ("the CRC alone over the frames (in process)", &crc),
    ] {
        let m = median(xs.clone());
        let best = xs.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "  {name:44} {m:>10.3} {:>12.1} {best:>10.3}",
            FRAMES as f64 / m / 1e6
        );
    }
}
