//! What a CAN bus carries, read through a DBC (no I/O: the frames come stamped with the
//! listening's seconds): which of the DBC's messages arrive and at what rate, and which mapping
//! of `[source.can_signals]` fits them. Every pair of X/Y/Z triads of the messages that arrive
//! (the gyro's and the accelerometers', one message or two) is a candidate, with a counter
//! signal both messages share and a status signal where there are such; the core's
//! [`DbcMapping`] accepts or refuses each (units, layout), and of those it accepts the one whose
//! decoded samples read nearest a still IMU's Earth rate and gravity is chosen.

use super::sniff::{FOUND_SAMPLES, PLAUSIBLE, miss, nominal_rate};
use crate::frame::MAX_RATE_HZ;
use crate::frame::can::{CanFrame, CanKind};
use crate::frame::dbc::{CanSignals, DbcDecoder, DbcError, DbcMapping};
use crate::physics::{EARTH_RATE_RAD_S, STANDARD_GRAVITY};
use can_dbc::{Dbc, Message, MessageId};
use nalgebra::Vector3;

/// A message seen on the bus: the DBC's name for it, if it has one.
#[derive(Clone, Debug)]
pub(crate) struct Seen {
    /// The DBC's name, `None` for an identifier the DBC does not describe.
    pub name: Option<String>,
    /// The identifier.
    pub id: u32,
    /// 29-bit.
    pub extended: bool,
    /// Frames heard.
    pub frames: u64,
    /// Frames a second, from the first to the last heard: `None` for fewer than
    /// [`FOUND_SAMPLES`] over less than 0.2 s, or beyond what a config takes.
    pub rate_hz: Option<f64>,
}

/// The mapping that fits, with what it decoded.
#[derive(Clone, Debug)]
pub(crate) struct Fit {
    /// `[source.can_signals]`.
    pub signals: CanSignals,
    /// `[source] rate_hz`: the gyro message's rate, measured, where the DBC gives no cycle time.
    pub rate_hz: Option<f64>,
    /// Samples decoded.
    pub samples: u64,
    /// The norm of the mean rate, rad/s.
    pub gyro_rad_s: f64,
    /// The norm of the mean specific force, m/s².
    pub accel_m_s2: f64,
    /// Channels the status signal flags as failed at the end of the listening.
    pub flagged: bool,
    /// What the magnitudes could not settle.
    pub doubts: Vec<String>,
}

/// The messages heard (the DBC's first, by name; then the others, by identifier) and the
/// mapping that fits, if any. `Err` for a DBC that does not parse.
pub(crate) fn sniff(
    dbc_text: &str,
    frames: &[CanFrame],
) -> Result<(Vec<Seen>, Option<Fit>), String> {
    let dbc = Dbc::try_from(dbc_text).map_err(|e| format!("the DBC does not parse: {e}"))?;
    let seen = heard(&dbc, frames);
    let arrived: Vec<&Message> = dbc
        .messages
        .iter()
        .filter(|m| seen.iter().any(|s| s.name.as_deref() == Some(&m.name)))
        .collect();
    let rate_of = |m: &Message| {
        seen.iter()
            .find(|s| s.name.as_deref() == Some(&m.name))
            .and_then(|s| s.rate_hz)
            .map(nominal_rate)
    };
    let mut fits: Vec<(f64, Fit)> = Vec::new();
    for gm in &arrived {
        for am in &arrived {
            for g in triads(gm) {
                for a in triads(am) {
                    if let Some(fit) = fit(dbc_text, gm, am, &g, &a, rate_of(gm), frames) {
                        let score = miss(fit.gyro_rad_s, EARTH_RATE_RAD_S)
                            + miss(fit.accel_m_s2, STANDARD_GRAVITY);
                        fits.push((score, fit));
                    }
                }
            }
        }
    }
    fits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut best = fits.first().map(|(_, f)| f.clone());
    if let (Some(b), Some((s0, _)), Some((s1, other))) = (&mut best, fits.first(), fits.get(1))
        && s1 - s0 < 0.1
    {
        b.doubts.push(format!(
            "another mapping fits as well (gyro {}, accelerometer {}); this one (gyro {}, accelerometer {}) is taken",
            other.signals.gyro_x, other.signals.accel_x, b.signals.gyro_x, b.signals.accel_x
        ));
    }
    if let Some(b) = &mut best {
        for (what, v, expected) in [
            (
                "the gyro (the Earth's rate)",
                b.gyro_rad_s,
                EARTH_RATE_RAD_S,
            ),
            (
                "the accelerometer (gravity)",
                b.accel_m_s2,
                STANDARD_GRAVITY,
            ),
        ] {
            if miss(v, expected) > PLAUSIBLE {
                b.doubts.push(format!(
                    "{what} reads {v:.3e} in SI units, far from a still IMU's: moving, or the DBC's units are wrong"
                ));
            }
        }
    }
    Ok((seen, best))
}

/// Each identifier heard, with its frames and rate, named by the DBC where it can.
fn heard(dbc: &Dbc, frames: &[CanFrame]) -> Vec<Seen> {
    let mut seen: Vec<(Seen, f64, f64)> = Vec::new();
    let data = |f: &&CanFrame| matches!(f.kind(), CanKind::Data | CanKind::Fd { .. });
    for f in frames.iter().filter(data) {
        let key = (f.id(), f.is_extended());
        match seen.iter_mut().find(|(s, _, _)| (s.id, s.extended) == key) {
            Some((s, _, last)) => {
                s.frames += 1;
                *last = f.time_s();
            }
            None => {
                let name = dbc
                    .messages
                    .iter()
                    .find(|m| id_of(m.id) == key)
                    .map(|m| m.name.clone());
                let s = Seen {
                    name,
                    id: key.0,
                    extended: key.1,
                    frames: 1,
                    rate_hz: None,
                };
                seen.push((s, f.time_s(), f.time_s()));
            }
        }
    }
    let mut out: Vec<Seen> = seen
        .into_iter()
        .map(|(mut s, first, last)| {
            let span = last - first;
            s.rate_hz = Some((s.frames - 1) as f64 / span).filter(|r| {
                s.frames >= FOUND_SAMPLES && span >= 0.2 && r.is_finite() && *r <= MAX_RATE_HZ
            });
            s
        })
        .collect();
    out.sort_by(|a, b| (a.name.is_none(), &a.name, a.id).cmp(&(b.name.is_none(), &b.name, b.id)));
    out
}

fn id_of(id: MessageId) -> (u32, bool) {
    match id {
        MessageId::Standard(id) => (u32::from(id), false),
        MessageId::Extended(id) => (id, true),
    }
}

/// The message's X/Y/Z triads: three signals whose names differ only in a last letter X, Y, Z
/// (`RATE_X`, `GyroX`), as `MESSAGE.SIGNAL` names.
fn triads(m: &Message) -> Vec<[String; 3]> {
    let mut out = Vec::new();
    for s in &m.signals {
        let Some(stem) = s.name.strip_suffix(['X', 'x']) else {
            continue;
        };
        let axis = |c: [char; 2]| {
            m.signals
                .iter()
                .find(|o| {
                    o.name.len() == s.name.len() && o.name.starts_with(stem) && o.name.ends_with(c)
                })
                .map(|o| format!("{}.{}", m.name, o.name))
        };
        if let (Some(y), Some(z)) = (axis(['Y', 'y']), axis(['Z', 'z'])) {
            out.push([format!("{}.{}", m.name, s.name), y, z]);
        }
    }
    out
}

/// A signal of `m` whose name, in capitals, holds one of `words`.
fn named<'a>(m: &'a Message, words: &[&str]) -> impl Iterator<Item = &'a str> {
    m.signals
        .iter()
        .map(|s| s.name.as_str())
        .filter(move |n| words.iter().any(|w| n.to_uppercase().contains(w)))
}

/// The gyro triad `g` of `gm` and the accelerometer triad `a` of `am`, as a mapping the core
/// accepts (with a counter both share and a status signal where it takes them), and what it
/// decodes of `frames`; `None` if the core refuses it or it decodes nothing.
fn fit(
    dbc_text: &str,
    gm: &Message,
    am: &Message,
    g: &[String; 3],
    a: &[String; 3],
    measured_hz: Option<f64>,
    frames: &[CanFrame],
) -> Option<Fit> {
    let counter = named(gm, &["COUNT", "CNT", "SEQ", "CTR"])
        .find(|c| am.signals.iter().any(|s| s.name == *c))
        .map(|c| format!("{}.{c}", gm.name));
    let status = named(gm, &["STAT"])
        .next()
        .map(|s| format!("{}.{s}", gm.name))
        .or_else(|| {
            named(am, &["STAT"])
                .next()
                .map(|s| format!("{}.{s}", am.name))
        });
    let base = CanSignals {
        gyro_x: g[0].clone(),
        gyro_y: g[1].clone(),
        gyro_z: g[2].clone(),
        accel_x: a[0].clone(),
        accel_y: a[1].clone(),
        accel_z: a[2].clone(),
        counter: None,
        status: None,
        ..CanSignals::default()
    };
    // The fullest mapping the core takes, and whose status word (read with the default masks,
    // config/imu.dbc's) does not flag the channels: counter and status, either, or neither.
    let variants = [
        (counter.clone(), status.clone()),
        (counter, None),
        (None, status),
        (None, None),
    ];
    let mut flagged = None;
    for (counter, status) in variants {
        let signals = CanSignals {
            counter,
            status,
            ..base.clone()
        };
        // The DBC's cycle time first; without one, the rate heard.
        let (rate_hz, mapping) = match DbcMapping::new(dbc_text, &signals, None) {
            Ok(m) => (None, m),
            Err(DbcError::Period { .. }) => {
                match DbcMapping::new(dbc_text, &signals, measured_hz) {
                    Ok(m) => (measured_hz, m),
                    Err(_) => continue,
                }
            }
            Err(_) => continue,
        };
        let Some(mut fit) = decode(mapping, frames, signals, rate_hz) else {
            continue;
        };
        if let Some(st) = &fit.signals.status
            && fit.flagged
        {
            flagged.get_or_insert_with(|| st.clone());
            continue;
        }
        if let Some(st) = flagged {
            fit.doubts.push(format!(
                "{st} flags channels as failed with the default status_fault_mask (0x77): left out; set status and its masks from the device's manual"
            ));
        }
        return Some(fit);
    }
    None
}

/// What `mapping` decodes of `frames`; `None` for fewer than [`FOUND_SAMPLES`] samples.
fn decode(
    mapping: DbcMapping,
    frames: &[CanFrame],
    signals: CanSignals,
    rate_hz: Option<f64>,
) -> Option<Fit> {
    let mut decoder = DbcDecoder::from_mapping(mapping);
    let (mut n, mut gyro, mut accel) = (0u64, Vector3::zeros(), Vector3::zeros());
    for f in frames {
        if let Some(s) = decoder.push(f) {
            n += 1;
            gyro += s.gyro;
            accel += s.accel;
        }
    }
    decoder.finish();
    (n >= FOUND_SAMPLES).then(|| Fit {
        signals,
        rate_hz,
        samples: n,
        gyro_rad_s: (gyro / n as f64).norm(),
        accel_m_s2: (accel / n as f64).norm(),
        // Channels still flagged at the end of the listening, as the device's health says.
        flagged: decoder.health().invalid().next().is_some(),
        doubts: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Grade, ImuSpec, Scenario, Simulator};

    const DBC: &str = include_str!("../../../config/imu.dbc");

    /// The example DBC's frames of a still IMU at 200 Hz, and a stranger's identifier.
    fn frames(seconds: f64) -> Vec<CanFrame> {
        let mapping = DbcMapping::new(
            DBC,
            &CanSignals {
                counter: Some("IMU_RATE.COUNTER".into()),
                status: Some("IMU_RATE.STATUS".into()),
                ..CanSignals::default()
            },
            None,
        )
        .unwrap();
        let sim = Simulator::new(
            ImuSpec::grade(Grade::Navigation),
            Scenario::still(45.0, 1.0, 2.0, 30.0),
            200.0,
            3,
        );
        let mut out = Vec::new();
        for (i, s) in sim.take((seconds * 200.0) as usize).enumerate() {
            for f in mapping.encode(&s, i as u64) {
                out.push(f.with_time(i as f64 / 200.0));
            }
            if i % 20 == 0 {
                out.push(CanFrame::new(0x7df, false, &[2, 1, 0], i as f64 / 200.0).unwrap());
            }
        }
        out
    }

    #[test]
    fn the_example_dbc_s_messages_and_mapping_are_found() {
        let (seen, fit) = sniff(DBC, &frames(5.0)).unwrap();
        let names: Vec<_> = seen.iter().map(|s| s.name.clone()).collect();
        assert_eq!(
            names,
            [
                Some("IMU_ACCEL".to_string()),
                Some("IMU_RATE".to_string()),
                None
            ]
        );
        assert!((seen[0].rate_hz.unwrap() - 200.0).abs() < 1.0, "{seen:?}");
        assert!((seen[2].rate_hz.unwrap() - 10.0).abs() < 0.5, "{seen:?}");
        let fit = fit.expect("a mapping");
        let want = CanSignals {
            counter: Some("IMU_RATE.COUNTER".into()),
            status: Some("IMU_RATE.STATUS".into()),
            ..CanSignals::default()
        };
        assert_eq!(fit.signals, want);
        // The DBC has its cycle time: no rate_hz of the probe's.
        assert_eq!(fit.rate_hz, None);
        assert_eq!(fit.samples, 1000);
        assert!(fit.doubts.is_empty(), "{:?}", fit.doubts);
    }

    #[test]
    fn a_status_that_flags_every_sample_is_left_out_and_said() {
        // The status word set on every frame: a device whose bits mean something else.
        let flagged: Vec<CanFrame> = frames(2.0)
            .into_iter()
            .map(|f| {
                if f.id() == 0x180 {
                    let mut data = f.data().to_vec();
                    data[13] = 0x01;
                    CanFrame::new_fd(f.id(), false, 0, &data, f.time_s()).unwrap()
                } else {
                    f
                }
            })
            .collect();
        let (_, fit) = sniff(DBC, &flagged).unwrap();
        let fit = fit.expect("a mapping");
        assert_eq!(fit.signals.status, None);
        assert_eq!(fit.signals.counter.as_deref(), Some("IMU_RATE.COUNTER"));
        assert!(
            fit.doubts
                .iter()
                .any(|d| d.contains("IMU_RATE.STATUS flags")),
            "{:?}",
            fit.doubts
        );
    }

    #[test]
    fn nothing_of_the_dbc_heard_fits_nothing() {
        let stranger: Vec<CanFrame> = (0..50)
            .map(|i| CanFrame::new(0x123, false, &[i as u8], f64::from(i) * 0.01).unwrap())
            .collect();
        let (seen, fit) = sniff(DBC, &stranger).unwrap();
        assert_eq!(seen.len(), 1);
        assert!(seen[0].name.is_none());
        assert!(fit.is_none());
        assert!(sniff("not a dbc", &stranger).is_err());
    }
}
