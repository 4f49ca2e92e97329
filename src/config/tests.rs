//! Unit tests of the config: the per-kind `[source]`, captures, and the effective config.

use super::keys::NUMBERS;
use super::raw::RawSource;
use super::source::KEYS;
use super::words::{self, WORDS};
use super::*;
use crate::frame::SerialProtocol;
use crate::frame::dbc::CanSignals;
use crate::frame::kvh::KvhSettings;
use std::path::Path;

/// The repository's example DBC, absolute.
fn imu_dbc() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/config/imu.dbc").to_owned()
}

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::parse(text, Path::new("/nonexistent/test.toml"))
}

/// The one-line error of an invalid config.
fn error(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("valid, but should not be:\n{text}"),
        Err(e) => e.to_string(),
    }
}

/// A config of each kind, with every key its kind reads written.
fn one_of_each_kind() -> Vec<String> {
    let dbc = imu_dbc();
    // Any file that opens will do as a capture: validation only opens it.
    let capture = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    vec![
        "[source]\nkind = \"serial\"\ndevice = \"/dev/ttyUSB0\"\nbaud = 115200\nprotocol = \"stim300\"\n"
            .to_owned(),
        format!(
            "[source]\nkind = \"can\"\ninterface = \"vcan0\"\ndbc = \"{dbc}\"\nrate_hz = 200.0\n\
             [source.can_signals]\n"
        ),
        format!(
            "[source]\nkind = \"replay\"\nfile = \"{capture}\"\nspeed = 0.0\nprotocol = \"text\"\n"
        ),
        format!(
            "[source]\nkind = \"replay\"\nfile = \"{capture}\"\nprotocol = \"candump\"\n\
             dbc = \"{dbc}\"\n[source.can_signals]\n"
        ),
        "[source]\nkind = \"simulator\"\nlatitude_deg = -33.9\nroll_deg = 0.1\npitch_deg = -2.3\n\
         heading_deg = 359.9\ngrade = \"mems\"\nrate_hz = 250.0\nspeed = 0.0\nseed = 7\n"
            .to_owned(),
        format!(
            "[source]\nkind = \"simulator\"\nprotocol = \"candump\"\ndbc = \"{dbc}\"\n\
             [source.can_signals]\n"
        ),
    ]
}

/// A `[source]` that writes every key: every kind's, and every protocol section with its
/// optional signals set.
fn every_source_key() -> RawSource {
    RawSource {
        kind: Some(SourceKind::Simulator),
        protocol: Some(Protocol::Kvh1750),
        device: Some("/dev/ttyUSB0".into()),
        baud: Some(9600),
        interface: Some("can0".into()),
        dbc: Some("imu.dbc".into()),
        file: Some("capture".into()),
        speed: Some(1.0),
        latitude_deg: Some(0.0),
        roll_deg: Some(0.0),
        pitch_deg: Some(0.0),
        heading_deg: Some(0.0),
        grade: Some(crate::sim::Grade::Mems),
        rate_hz: Some(100.0),
        seed: Some(1),
        gyro_turn_on_bias_deg_h: Some(0.0),
        accel_turn_on_bias_m_s2: Some(0.0),
        kvh1750: Some(KvhSettings::default()),
        stim300: Some(Default::default()),
        text: Some(Default::default()),
        can_signals: Some(CanSignals {
            counter: Some("M.C".into()),
            status: Some("M.S".into()),
            ..CanSignals::default()
        }),
    }
}

#[test]
fn every_source_key_says_who_reads_it() {
    let every = every_source_key();
    let written = toml::Table::try_from(&every).unwrap();
    let mut fields: Vec<&str> = written.keys().map(String::as_str).collect();
    let mut keys: Vec<&str> = KEYS.iter().map(|(k, _)| *k).collect();
    fields.sort();
    keys.sort();
    assert_eq!(fields, keys);
}

#[test]
fn a_key_of_another_kind_names_the_key_and_both_kinds() {
    let dbc = imu_dbc();
    for (text, expected) in [
        (
            "[source]\nkind = \"simulator\"\ndevice = \"/dev/ttyUSB0\"\n".to_owned(),
            "test.toml:3:1: source.device: a key of kind = \"serial\", but this source is kind = \"simulator\"",
        ),
        (
            "[source]\nkind = \"serial\"\ndevice = \"/dev/ttyUSB0\"\nseed = 3\n".to_owned(),
            "test.toml:4:1: source.seed: a key of kind = \"simulator\", but this source is kind = \"serial\"",
        ),
        (
            format!(
                "[source]\nkind = \"can\"\ninterface = \"can0\"\ndbc = \"{dbc}\"\nprotocol = \"text\"\n\
                 [source.can_signals]\n"
            ),
            "test.toml:5:1: source.protocol: a key of kind = \"serial\", \"replay\" or \"simulator\", \
             but this source is kind = \"can\"",
        ),
        (
            "[source]\nkind = \"simulator\"\nrate_hz = 100.0\ndbc = \"x.dbc\"\n".to_owned(),
            "test.toml:4:1: source.dbc: a key of kind = \"can\", or of protocol = \"candump\", \
             but this source is kind = \"simulator\" with protocol = \"kvh1750\"",
        ),
        (
            "[source]\nkind = \"serial\"\ndevice = \"/dev/ttyUSB0\"\nrate_hz = 100.0\n".to_owned(),
            "test.toml:4:1: source.rate_hz: a key of kind = \"can\" or \"simulator\", or of protocol = \
             \"candump\", but this source is kind = \"serial\" with protocol = \"kvh1750\"",
        ),
        // An inline table is read the same way; the position is the key's.
        (
            "source = { kind = \"replay\", file = \"c.bin\", baud = 9600 }\n".to_owned(),
            "test.toml:1:45: source.baud: a key of kind = \"serial\", but this source is kind = \"replay\"",
        ),
    ] {
        let e = error(&text);
        assert!(e.ends_with(expected), "{e}\nexpected …{expected}");
    }
}

#[test]
fn kind_missing_comes_before_the_keys_it_would_judge() {
    let e = error("[source]\ndevice = \"/dev/ttyUSB0\"\nlatitude_deg = 1.0\n");
    assert!(e.contains("source.kind: missing"), "{e}");
}

#[test]
fn every_kind_reads_the_protocol_sections_and_ignores_unused_ones() {
    // An unused section is not checked (a rate of 0 is invalid when used) nor printed.
    let c = parse(
        "[source]\nkind = \"serial\"\ndevice = \"/dev/ttyUSB0\"\n\
         [source.stim300]\nrate_hz = 0.0\n[source.text]\n[source.can_signals]\n",
    )
    .unwrap();
    let printed: toml::Table = toml::from_str(c.effective_toml()).unwrap();
    let source = printed["source"].as_table().unwrap();
    let mut keys: Vec<&str> = source.keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(keys, ["baud", "device", "kind", "kvh1750", "protocol"]);
    // The section in use is checked, for the simulator's captures too.
    let e = error(
        "[source]\nkind = \"simulator\"\nprotocol = \"stim300\"\n[source.stim300]\nrate_hz = 0.0\n",
    );
    assert!(e.contains("source.stim300.rate_hz"), "{e}");
}

#[test]
fn the_capture_follows_the_source() {
    let c = parse("[source]\nkind = \"simulator\"\n").unwrap();
    assert_eq!(
        c.capture(),
        ReplayInput::Serial(SerialProtocol::Kvh1750(KvhSettings::default()))
    );
    let c = parse(&format!(
        "[source]\nkind = \"can\"\ninterface = \"can0\"\ndbc = \"{}\"\n[source.can_signals]\n",
        imu_dbc()
    ))
    .unwrap();
    match c.capture() {
        ReplayInput::Candump(can) => {
            assert_eq!(can.signals, CanSignals::default());
            assert_eq!(can.dbc_path, Path::new(&imu_dbc()));
        }
        other => panic!("{other:?}"),
    }
    // A simulator whose captures are candump logs needs the DBC like any candump reader.
    let e = error("[source]\nkind = \"simulator\"\nprotocol = \"candump\"\n");
    assert!(e.contains("source.dbc: missing"), "{e}");
}

#[test]
fn the_effective_config_validates_again_to_itself() {
    for text in one_of_each_kind() {
        let first = parse(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
        let printed = first.effective_toml();
        assert!(!printed.starts_with('#'), "{printed}");
        let again = parse(printed).unwrap_or_else(|e| panic!("{e}\n{printed}"));
        assert_eq!(again.effective_toml(), printed);
        assert_eq!(again.source, first.source, "{printed}");
        assert_eq!(again.calibration, first.calibration);
        assert_eq!(again.estimator, first.estimator);
        assert_eq!(again.publish, first.publish);
    }
}

#[test]
fn the_effective_config_has_the_files_numbers() {
    let c = parse(
        "[source]\nkind = \"simulator\"\nroll_deg = 0.1\n[sensor]\ngyro_arw_deg_rt_h = 0.012\n\
         [convergence]\ntarget_sigma_deg = 0.3\n",
    )
    .unwrap();
    let printed = c.effective_toml();
    // Each as its line has it, before the comment of the number table's keys.
    for line in [
        "roll_deg = 0.1  # ",
        "gyro_arw_deg_rt_h = 0.012  # gyro angle random walk; °/√h, 0 … 100\n",
        "target_sigma_deg = 0.3  # ",
        "rate_hz = 1000.0  # ",
        "latitude_deg = 50.45  # ",
    ] {
        assert!(printed.contains(line), "{line:?} not in\n{printed}");
    }
}

#[test]
fn a_dbc_changed_under_the_same_path_changes_the_source() {
    let dir = tempfile::tempdir().unwrap();
    let dbc = dir.path().join("imu.dbc");
    let original = std::fs::read_to_string(imu_dbc()).unwrap();
    std::fs::write(&dbc, &original).unwrap();
    let text = format!(
        "[source]\nkind = \"can\"\ninterface = \"can0\"\ndbc = \"{}\"\n[source.can_signals]\n",
        dbc.display()
    );
    let before = parse(&text).unwrap();
    assert_eq!(parse(&text).unwrap().source, before.source);
    let edited = original.replacen("IMU, 1\"", "IMU, 2\"", 1);
    assert_ne!(edited, original, "the VERSION line moved");
    std::fs::write(&dbc, edited).unwrap();
    let after = parse(&text).unwrap();
    assert_ne!(after.source, before.source);
}

#[test]
fn gpsd_is_loopback_unless_remote_is_allowed() {
    let with = |gnss: &str| format!("[source]\nkind = \"simulator\"\n[gnss]\n{gnss}\n");
    for ok in [
        "127.0.0.1:2947",
        "localhost:2947",
        "[::1]:2947",
        "127.0.0.53:1",
    ] {
        let c = parse(&with(&format!("gpsd = \"{ok}\""))).unwrap();
        assert_eq!(c.gnss.unwrap().gpsd, ok);
    }
    assert!(parse(&with("")).unwrap().gnss.is_none());
    let remote = "gpsd = \"192.0.2.7:2947\"";
    assert!(error(&with(remote)).contains("gnss.gpsd"));
    assert!(parse(&with(&format!("{remote}\nallow_remote = true"))).is_ok());
    for bad in [
        "127.0.0.1",
        "127.0.0.1:0",
        "127.0.0.1:99999",
        ":2947",
        "gps host:2947",
        "::1:2947",
        "[gpsd]:2947",
    ] {
        let e = error(&with(&format!("gpsd = \"{bad}\"\nallow_remote = true")));
        assert!(e.contains("gnss.gpsd"), "{bad}: {e}");
    }
}

#[test]
fn the_daemons_defaults_are_the_estimators() {
    // The file's defaults of the estimator's keys are the core's, brought back to the file's
    // units (`keys.rs`): a config that writes none of them is `EstimatorConfig::default()`
    // again, no conversion's last bit lost.
    let c = parse("[source]\nkind = \"simulator\"\n").expect("a minimal config");
    assert_eq!(c.estimator, crate::estimator::EstimatorConfig::default());
}

/// A number as INTERFACE.md writes it: `−1000`, `0.001`, `3600`, `86 400`, `1 048 576` (groups
/// of three digits from five digits on).
fn doc_number(v: f64) -> String {
    let digits = format!("{}", v.abs());
    let (int, frac) = digits.split_once('.').unwrap_or((&digits, ""));
    let mut grouped = int.to_owned();
    if int.len() >= 5 {
        grouped.clear();
        for (i, c) in int.chars().enumerate() {
            if i > 0 && (int.len() - i) % 3 == 0 {
                grouped.push(' ');
            }
            grouped.push(c);
        }
    }
    let sign = if v < 0.0 { "−" } else { "" };
    let frac = if frac.is_empty() {
        String::new()
    } else {
        format!(".{frac}")
    };
    format!("{sign}{grouped}{frac}")
}

/// INTERFACE.md §2's table rows, each with the name of the table it documents (`source`,
/// `source.kvh1750`, …) and its cells: key(s), type, default, meaning (`[source]`'s "read by"
/// column left out).
fn section_2_rows() -> Vec<(String, Vec<String>)> {
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/INTERFACE.md")).unwrap();
    let section = doc
        .split("\n## 2. ")
        .nth(1)
        .unwrap()
        .split("\n## 3. ")
        .next()
        .unwrap();
    let mut rows = Vec::new();
    let mut table = String::new();
    for line in section.lines() {
        // A subsection that is not a table's (`### The textfile's metrics`) has no keys.
        if let Some(heading) = line.strip_prefix("### ") {
            let name = heading
                .strip_prefix("`[")
                .and_then(|l| l.strip_suffix("]`"));
            table = name.unwrap_or_default().to_owned();
            continue;
        }
        let Some(line) = line.strip_prefix("| `") else {
            continue;
        };
        let mut cells: Vec<String> = line.split(" | ").map(str::to_owned).collect();
        if table == "source" && cells.len() > 3 {
            cells.remove(3);
        }
        if !table.is_empty() && cells.len() >= 4 {
            rows.push((table.clone(), cells));
        }
    }
    rows
}

/// Whether `table`'s numbers are the number table's: the protocol sections' are the core's
/// settings', and `[calibration]` holds vectors and matrices.
fn numbers_table(table: &str) -> bool {
    !table.starts_with("source.") && table != "calibration"
}

/// `cells`' keys (a row of several keys gives each), with the default cell of each (its own
/// where the cell lists one per key).
fn keys_of(table: &str, cells: &[String]) -> Vec<(String, String)> {
    let keys: Vec<&str> = cells[0].split(", ").map(|k| k.trim_matches('`')).collect();
    let defaults: Vec<&str> = cells[2].split(", ").collect();
    keys.iter()
        .enumerate()
        .map(|(i, key)| {
            let default = if defaults.len() == keys.len() {
                defaults[i]
            } else {
                &cells[2]
            };
            (format!("{table}.{key}"), default.to_owned())
        })
        .collect()
}

/// INTERFACE.md §2's float rows of the tables the number table covers: `(dotted key, default
/// cell, meaning-and-range cell)`.
fn documented_numbers() -> Vec<(String, String, String)> {
    let mut rows = Vec::new();
    for (table, cells) in section_2_rows() {
        if numbers_table(&table) && cells[1] == "float" {
            for (key, _) in keys_of(&table, &cells) {
                rows.push((key, cells[2].clone(), cells[3].clone()));
            }
        }
    }
    rows
}

/// The number table and INTERFACE.md §2, both ways: every number of the table has its row, with
/// the same default and the ends of its range; every float row of those tables is in the table.
#[test]
fn the_number_table_is_interface_md_s() {
    let rows = documented_numbers();
    assert!(rows.len() >= 20, "{} rows: {rows:?}", rows.len());
    for n in NUMBERS.all() {
        let Some((_, default, meaning)) = rows.iter().find(|(k, _, _)| k == n.key) else {
            panic!("{}: no row in INTERFACE.md §2", n.key);
        };
        // The first number of the cell (`1.0`; `0.00980665 (1 mg)`; `simulator: 1000; …`).
        let written = default
            .split([' ', ';'])
            .find_map(|w| w.parse::<f64>().ok())
            .unwrap_or_else(|| panic!("{}: no default in {default:?}", n.key));
        assert_eq!(
            written, n.default,
            "{}: INTERFACE.md's default {default}",
            n.key
        );
        let (lo, hi) = n.range;
        let lo = match lo {
            f64::MIN_POSITIVE => Some("> 0".to_owned()),
            f64::NEG_INFINITY => None,
            lo => Some(doc_number(lo)),
        };
        let hi = (hi != f64::INFINITY).then(|| doc_number(hi));
        for end in [lo, hi].into_iter().flatten() {
            assert!(
                meaning.contains(&end),
                "{}: {end:?} not in {meaning:?}",
                n.key
            );
        }
        if n.range == (f64::NEG_INFINITY, f64::INFINITY) {
            assert!(
                meaning.contains("any finite number"),
                "{}: {meaning:?}",
                n.key
            );
        }
        let word = match n.unit {
            "s" => "seconds",
            "°" => "degrees",
            "m" => "metres",
            "Hz" => "per second",
            // `speed`: the document says what it multiplies.
            "×" => "pace",
            unit => unit,
        };
        assert!(
            meaning.contains(word),
            "{}: {word:?} not in {meaning:?}",
            n.key
        );
    }
    for (key, _, _) in &rows {
        assert!(
            NUMBERS.get(key).is_some(),
            "{key}: in INTERFACE.md §2, not in the table"
        );
    }
}

/// The number table and the raw tables, both ways: each number is a key the file has, and each
/// number the raw tables have (`[calibration]`'s vectors and the protocol sections aside) is in
/// the table. The simulator reads every `[source]` number.
#[test]
fn the_number_table_is_the_raw_tables() {
    let c = parse("[source]\nkind = \"simulator\"\n").unwrap();
    let printed: toml::Table = toml::from_str(c.effective_toml()).unwrap();
    let mut floats = Vec::new();
    for (table, v) in &printed {
        if table == "calibration" {
            continue;
        }
        for (key, v) in v.as_table().unwrap() {
            if v.is_float() {
                floats.push(format!("{table}.{key}"));
            }
        }
    }
    let mut table: Vec<&str> = NUMBERS.all().iter().map(|n| n.key).collect();
    table.sort();
    assert_eq!(floats, table, "the raw tables' numbers, and the table's");
}

/// INTERFACE.md §2's rows of the keys the word table covers (every row but the number table's
/// floats): `(dotted key, type cell, default cell, meaning-and-range cell)`.
fn documented_words() -> Vec<(String, String, String, String)> {
    let mut rows = Vec::new();
    for (table, cells) in section_2_rows() {
        if !(numbers_table(&table) && cells[1] == "float") {
            for (key, default) in keys_of(&table, &cells) {
                rows.push((key, cells[1].clone(), default, cells[3].clone()));
            }
        }
    }
    rows
}

/// A default cell as a TOML value: `None` for a key with none (`required …`, `unset`).
fn documented_default(cell: &str) -> Option<toml::Value> {
    if cell.starts_with("required") || cell == "unset" {
        return None;
    }
    if cell == "identity" {
        return toml::Value::try_from(words::IDENTITY).ok();
    }
    let text = format!("v = {}", cell.trim_matches('`'));
    let table: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{cell:?}: {e}"));
    table.get("v").cloned()
}

/// The word table and INTERFACE.md §2, both ways: every word has its row, of its type and
/// default, and what the table says it may be is the row's (each quoted choice, each range);
/// every row that is not the number table's is a word.
#[test]
fn the_word_table_is_interface_md_s() {
    let rows = documented_words();
    assert!(rows.len() >= 40, "{} rows: {rows:?}", rows.len());
    for w in WORDS.all() {
        let Some((_, ty, default, meaning)) = rows.iter().find(|(k, ..)| k == w.key) else {
            panic!("{}: no row in INTERFACE.md §2", w.key);
        };
        let quoted = w.values.split('"').skip(1).step_by(2);
        let ranges = w.values.split([';', ',']).filter(|v| v.contains('…'));
        for said in quoted
            .map(|q| format!("\"{q}\""))
            .chain(ranges.map(|r| r.trim().to_owned()))
        {
            assert!(
                meaning.contains(&said),
                "{}: {said:?} not in {meaning:?}",
                w.key
            );
        }
        assert_eq!(ty, w.ty.doc(), "{}: INTERFACE.md's type", w.key);
        assert_eq!(
            documented_default(default),
            w.default,
            "{}: INTERFACE.md's default {default}",
            w.key
        );
    }
    for (key, ..) in &rows {
        assert!(
            WORDS.get(key).is_some(),
            "{key}: in INTERFACE.md §2, in neither table"
        );
    }
}

/// The two tables together are every key of the raw tables, each once: a file that writes
/// every key (every kind's, every protocol section's) has exactly their keys.
#[test]
fn the_two_tables_are_every_key_of_the_file() {
    let every = raw::RawConfig {
        source: every_source_key(),
        ..raw::RawConfig::default()
    };
    let file = toml::Value::try_from(&every).unwrap();
    let mut keys = Vec::new();
    let mut todo = vec![(String::new(), &file)];
    while let Some((at, v)) = todo.pop() {
        match v.as_table() {
            Some(t) => todo.extend(t.iter().map(|(k, v)| {
                (
                    if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    },
                    v,
                )
            })),
            None => keys.push(at),
        }
    }
    keys.sort();
    let mut table: Vec<&str> = NUMBERS.all().iter().map(|n| n.key).collect();
    table.extend(WORDS.all().iter().map(|w| w.key));
    table.sort();
    assert_eq!(keys, table, "the file's keys, and the two tables'");
}
