#![no_main]
//! DBC signal extraction: the input chooses the layout of every signal (start bit, size, byte
//! order, sign, float, factor, unit, message size and id), the mapping is built from a DBC text
//! made of it (it may rightly refuse), and then the rest of the input is pushed as CAN frames.
//! The encoder's frames must decode back to a sample.

use gyrolat_core::frame::can::CanFrame;
use gyrolat_core::frame::dbc::{CanSignals, DbcDecoder, DbcMapping};
use gyrolat_core::Sample;
use libfuzzer_sys::fuzz_target;

/// Three different values from one (converted to the sample's vectors with `into`).
fn triad(x: f64) -> [f64; 3] {
    [x, -x / 2.0, x / 3.0]
}

const GYRO_UNITS: [&str; 6] = ["rad/s", "deg/s", "deg/h", "rad", "deg", "bogus"];
const ACCEL_UNITS: [&str; 5] = ["m/s2", "g", "m/s", "mg", "rad/s"];

struct Input<'a>(&'a [u8]);

impl Input<'_> {
    fn byte(&mut self) -> u8 {
        match self.0.split_first() {
            Some((&b, rest)) => {
                self.0 = rest;
                b
            }
            None => 0,
        }
    }
}

fn signal(input: &mut Input, name: &str, units: &[&str], floats: &mut Vec<(String, u8)>) -> String {
    let start = input.byte() % 128;
    let size = input.byte() % 65;
    let flags = input.byte();
    let order = flags & 1;
    let sign = if flags & 2 != 0 { '-' } else { '+' };
    let factor = [1.0, 0.001, 1e-8, -0.5, 0.0, 1e300][usize::from(flags >> 2 & 7) % 6];
    let offset = [0.0, -32.0, 1e-3, 7.0][usize::from(flags >> 5 & 3)];
    let unit = units[usize::from(input.byte()) % units.len()];
    match flags >> 7 {
        1 if size == 32 => floats.push((name.to_string(), 1)),
        1 if size == 64 => floats.push((name.to_string(), 2)),
        _ => {}
    }
    format!(
        " SG_ {name} : {start}|{size}@{order}{sign} ({factor},{offset}) [0|0] \"{unit}\" Vector__XXX\n"
    )
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input(data);
    let same = input.byte() & 1 == 1;
    let gsize = [8u8, 16, 64, 3][usize::from(input.byte() % 4)];
    let asize = [8u8, 16, 64, 12][usize::from(input.byte() % 4)];
    let gid: u32 = if input.byte() & 1 == 1 {
        0x8000_0100
    } else {
        0x100
    };
    let aid: u32 = if same { gid } else { 0x101 };
    let mut floats = Vec::new();
    let mut dbc = String::from("VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: IMU\n\n");
    dbc.push_str(&format!("BO_ {gid} G: {gsize} IMU\n"));
    for n in ["GX", "GY", "GZ"] {
        dbc.push_str(&signal(&mut input, n, &GYRO_UNITS, &mut floats));
    }
    dbc.push_str(&signal(&mut input, "CNT", &[""], &mut floats));
    let accel_msg = if same { "G" } else { "A" };
    if !same {
        dbc.push_str(&format!("\nBO_ {aid} A: {asize} IMU\n"));
    }
    for n in ["AX", "AY", "AZ"] {
        dbc.push_str(&signal(&mut input, n, &ACCEL_UNITS, &mut floats));
    }
    if !same {
        dbc.push_str(&signal(&mut input, "CNT", &[""], &mut floats));
    }
    dbc.push('\n');
    for (name, kind) in &floats {
        let id = if name.starts_with('A') { aid } else { gid };
        dbc.push_str(&format!("SIG_VALTYPE_ {id} {name} : {kind};\n"));
    }
    let signals = CanSignals {
        gyro_x: "G.GX".into(),
        gyro_y: "G.GY".into(),
        gyro_z: "G.GZ".into(),
        accel_x: format!("{accel_msg}.AX"),
        accel_y: format!("{accel_msg}.AY"),
        accel_z: format!("{accel_msg}.AZ"),
        counter: (input.byte() & 1 == 1).then(|| "G.CNT".into()),
        ..CanSignals::default()
    };
    let Ok(map) = DbcMapping::new(&dbc, &signals, Some(100.0)) else {
        return;
    };
    let mut decoder = DbcDecoder::from_mapping(map.clone());
    // What the encoder writes, the decoder reads as one sample (values may saturate).
    let x = f64::from(input.byte()) * 1e-3;
    let sample = Sample::new(1.0, 0.01, triad(x).into(), triad(9.8 - x).into());
    let produced = map
        .encode(&sample, u64::from(input.byte()))
        .iter()
        .filter_map(|f| decoder.push(f))
        .count();
    let c = decoder.counts();
    assert!(produced <= 1);
    assert!(
        produced == 1 || c.parse > 0 || c.dropped > 0,
        "{dbc}\n{c:?}"
    );
    // Then arbitrary frames.
    let mut time = 0.0;
    while !input.0.is_empty() {
        let kind = input.byte();
        let len = usize::from(input.byte()) % 65;
        let take = len.min(input.0.len());
        let (payload, rest) = input.0.split_at(take);
        input.0 = rest;
        time += f64::from(kind) * 1e-3;
        let id = [gid & 0x1FFF_FFFF, aid & 0x1FFF_FFFF, 0x7FF, 0x1FFF_FFFF][usize::from(kind & 3)];
        let extended = kind & 4 != 0;
        let frame = if kind & 8 != 0 {
            CanFrame::new_fd(id, extended, kind >> 4, payload, time)
        } else {
            CanFrame::new(id, extended, payload, time)
        };
        if let Ok(frame) = frame {
            if let Some(s) = decoder.push(&frame) {
                assert!(s.gyro.iter().chain(s.accel.iter()).all(|v| v.is_finite()));
            }
        }
    }
    decoder.finish();
});
