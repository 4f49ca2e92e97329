//! INTERFACE.md §2 is the config's contract; this holds the code to it, in process, through
//! `gyrolat::config::Config::parse` (hundreds of cases: a `gyrolatd --check-config` each would
//! take minutes).
//!
//! Every key of §2's tables is read as the document writes it: its type, default, readers and
//! range, in the notation of §2's general rules (`a … b`, `> a`, `≤ b`, `and`, `or`,
//! `3 × block_s`). Then:
//!
//! - every number is set just inside and just outside each bound of its range, and to values
//!   far from any (0, ±1, ±1e300, the i64 limits, `nan`, `inf`): the code takes exactly what the
//!   range allows, and a refusal names the dotted key. So a bound the code has and the document
//!   does not write fails here, as does one the document writes and the code does not keep.
//! - every string key that lists its values takes each of them and refuses one it does not list.
//! - every default the document writes is the effective config's, and the keys of §2 are those
//!   of the effective configs of every kind and protocol, both ways.

use crate::common::markdown;
use crate::common::table::{dotted_keys, get, set};

use gyrolat::config::{Config, ConfigError};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use toml::{Table, Value};

/// One key of a §2 table.
#[derive(Debug)]
struct Key {
    /// Its table, e.g. `source.kvh1750`.
    table: String,
    /// The key.
    name: String,
    /// The type column: `float`, `integer`, `string`, `path`, `boolean`, `3 floats`, ….
    ty: String,
    /// The default as a TOML value, where the default column writes one.
    default: Option<Value>,
    /// Whether the default column says `unset` (an optional key with no default).
    unset: bool,
    /// The "read by" column of `[source]`; empty elsewhere.
    read_by: String,
    /// The last column, "meaning" or "meaning and range".
    meaning: markdown::Cell,
}

impl Key {
    fn dotted(&self) -> String {
        format!("{}.{}", self.table, self.name)
    }

    fn numeric(&self) -> bool {
        self.ty == "float" || self.ty == "integer"
    }

    /// The range its meaning writes, if it writes one.
    fn range(&self) -> Option<Range> {
        let ranges: Vec<Range> = self.meaning.code.iter().filter_map(|s| range(s)).collect();
        assert!(
            ranges.len() <= 1,
            "{}: more than one range in {:?}",
            self.dotted(),
            self.meaning.text
        );
        ranges.into_iter().next()
    }
}

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Where the configs under test claim to be: the shipped configs' folder, so that the relative
/// `dbc = "imu.dbc"` and `file = "demo.toml"` of the bases are files that exist.
fn config_path() -> PathBuf {
    Path::new(ROOT).join("config/contract-test.toml")
}

/// Every key of INTERFACE.md §2's tables.
fn keys() -> Vec<Key> {
    let text = std::fs::read_to_string(Path::new(ROOT).join("docs/INTERFACE.md")).unwrap();
    let mut out = Vec::new();
    for t in markdown::tables(&text) {
        let table = t
            .subsection
            .strip_prefix("`[")
            .and_then(|s| s.strip_suffix("]`"));
        let (true, Some(table)) = (t.section.starts_with("2. "), table) else {
            continue;
        };
        let column = |name: &str| {
            t.column(name)
                .unwrap_or_else(|| panic!("[{table}]: no {name:?} column"))
        };
        assert_eq!(t.header[0].text, "key", "[{table}]: the first column");
        let (ty, default, read_by) = (column("type"), column("default"), t.column("read by"));
        let meaning = t.header.len() - 1;
        assert!(
            t.header[meaning].text.starts_with("meaning"),
            "[{table}]: the last column is {:?}",
            t.header[meaning].text
        );
        for row in &t.rows {
            let names = &row[0].code;
            assert!(!names.is_empty(), "[{table}]: a row names no key");
            for (i, name) in names.iter().enumerate() {
                let default = &row[default];
                out.push(Key {
                    table: table.to_owned(),
                    name: name.clone(),
                    ty: row[ty].text.clone(),
                    default: default_value(default, i, names.len()),
                    unset: default.text == "unset",
                    read_by: read_by.map(|c| row[c].text.clone()).unwrap_or_default(),
                    meaning: row[meaning].clone(),
                });
            }
        }
    }
    assert!(out.len() > 60, "only {} keys in §2", out.len());
    out
}

/// The default column as a TOML value: the whole cell (`1.0`, `"kvh1750"`, `0x77`, `false`), or
/// what stands before a bracket (`0.00980665 (1 mg)`); a row of several keys with as many code
/// spans gives each its own. `None` for words (`required`, `identity`, `unset`).
fn default_value(cell: &markdown::Cell, index: usize, keys: usize) -> Option<Value> {
    let text = if keys > 1 && cell.code.len() == keys {
        cell.code[index].clone()
    } else {
        cell.text.replace('`', "")
    };
    let value = |s: &str| {
        toml::from_str::<Table>(&format!("v = {s}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
    };
    value(&text).or_else(|| value(text.split(" (").next()?))
}

/// A bound: a number, or a multiple of another key of the same table (`3 × block_s`).
#[derive(Clone, Debug)]
enum Term {
    Number(f64),
    Times(f64, String),
}

/// One condition of a range.
#[derive(Clone, Debug)]
enum Cond {
    /// `a … b`, both included.
    Between(Term, Term),
    /// `> a`.
    Above(Term),
    /// `≥ a`.
    AtLeast(Term),
    /// `< b`.
    Below(Term),
    /// `≤ b`.
    AtMost(Term),
    /// `a`: exactly this.
    Is(Term),
}

/// Alternatives (`or`, commas), each a list of conditions that must all hold (`and`).
type Range = Vec<Vec<Cond>>;

/// A number as the document writes it: `−1000`, `0.001`, `4 294 967 295` (groups of three
/// digits after spaces). Nothing else: a word or an exponent is no range.
fn number(s: &str) -> Option<f64> {
    let s = s.trim().replace('−', "-");
    let mut groups = s.split(' ');
    let first = groups.next()?;
    let mut digits = first.to_owned();
    for g in groups {
        if g.len() != 3 || !g.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        digits += g;
    }
    let body = digits.strip_prefix('-').unwrap_or(&digits);
    if body.is_empty() || !body.bytes().all(|b| b.is_ascii_digit() || b == b'.') {
        return None;
    }
    digits.parse().ok()
}

fn term(s: &str) -> Option<Term> {
    match s.split_once(" × ") {
        Some((factor, key)) => {
            let key = key.trim();
            let is_key =
                !key.is_empty() && key.bytes().all(|b| b.is_ascii_lowercase() || b == b'_');
            is_key.then_some(())?;
            Some(Term::Times(number(factor)?, key.to_owned()))
        }
        None => Some(Term::Number(number(s)?)),
    }
}

/// How a comparison's bound becomes its condition.
type Comparison = fn(Term) -> Cond;

fn cond(s: &str) -> Option<Cond> {
    let s = s.trim();
    let ops: [(&str, Comparison); 4] = [
        ("> ", Cond::Above),
        ("≥ ", Cond::AtLeast),
        ("< ", Cond::Below),
        ("≤ ", Cond::AtMost),
    ];
    for (op, make) in ops {
        if let Some(rest) = s.strip_prefix(op) {
            return Some(make(term(rest)?));
        }
    }
    match s.split_once(" … ") {
        Some((lo, hi)) => Some(Cond::Between(term(lo)?, term(hi)?)),
        None => Some(Cond::Is(term(s)?)),
    }
}

/// A code span as a range, if it is one.
fn range(span: &str) -> Option<Range> {
    span.split(" or ")
        .flat_map(|alt| alt.split(", "))
        .map(|alt| alt.split(" and ").map(cond).collect::<Option<Vec<_>>>())
        .collect()
}

/// A term's value, with `key` the value of another key of the same table.
fn value_of(t: &Term, key: &dyn Fn(&str) -> f64) -> f64 {
    match t {
        Term::Number(n) => *n,
        Term::Times(k, name) => k * key(name),
    }
}

fn holds(c: &Cond, v: f64, key: &dyn Fn(&str) -> f64) -> bool {
    let at = |t: &Term| value_of(t, key);
    match c {
        Cond::Between(lo, hi) => at(lo) <= v && v <= at(hi),
        Cond::Above(b) => v > at(b),
        Cond::AtLeast(b) => v >= at(b),
        Cond::Below(b) => v < at(b),
        Cond::AtMost(b) => v <= at(b),
        Cond::Is(b) => v == at(b),
    }
}

/// Whether the document allows `v`: a finite number within the range (any finite number where
/// there is none).
fn allows(range: Option<&Range>, v: f64, key: &dyn Fn(&str) -> f64) -> bool {
    v.is_finite() && range.is_none_or(|r| r.iter().any(|alt| alt.iter().all(|c| holds(c, v, key))))
}

/// The terms of a condition.
fn terms(c: &Cond) -> Vec<&Term> {
    match c {
        Cond::Between(lo, hi) => vec![lo, hi],
        Cond::Above(b) | Cond::AtLeast(b) | Cond::Below(b) | Cond::AtMost(b) | Cond::Is(b) => {
            vec![b]
        }
    }
}

/// The values just inside a condition's bounds.
fn inside(c: &Cond, integer: bool, key: &dyn Fn(&str) -> f64) -> Vec<f64> {
    let at = |t: &Term| value_of(t, key);
    match c {
        Cond::Between(lo, hi) => vec![at(lo), at(hi)],
        Cond::AtLeast(b) | Cond::AtMost(b) | Cond::Is(b) => vec![at(b)],
        Cond::Above(b) => vec![step(at(b), integer, 1.0)],
        Cond::Below(b) => vec![step(at(b), integer, -1.0)],
    }
}

/// The next number up (`sign` 1) or down (−1) from a bound, as the tests probe it: for an
/// `integer` key a whole step; beside 0 the smallest normal magnitudes, since the code's "greater
/// than 0" is `f64::MIN_POSITIVE` and no one writes a subnormal; elsewhere the next
/// representable number.
fn step(b: f64, integer: bool, sign: f64) -> f64 {
    if integer {
        b + sign
    } else if b == 0.0 {
        sign * 1e-300
    } else if sign > 0.0 {
        b.next_up()
    } else {
        b.next_down()
    }
}

/// A config with a source of `kind` (speaking `protocol`, if given) and nothing else: every
/// other key at its default.
fn base(kind: &str, protocol: Option<&str>) -> Table {
    let source = match kind {
        "serial" => "kind = \"serial\"\ndevice = \"/dev/ttyUSB0\"\n",
        "can" => "kind = \"can\"\ninterface = \"can0\"\ndbc = \"imu.dbc\"\ncan_signals = {}\n",
        "replay" => "kind = \"replay\"\nfile = \"demo.toml\"\n",
        "simulator" => "kind = \"simulator\"\n",
        other => panic!("no base for kind {other:?}"),
    };
    let mut source: Table = source.parse().unwrap();
    if let Some(p) = protocol {
        source.insert("protocol".into(), Value::String(p.into()));
    }
    Table::from_iter([("source".to_owned(), Value::Table(source))])
}

/// The base a key is read in: for `[source]`, the first kind its "read by" column names; for a
/// protocol's section, a simulator speaking it; for `[source.can_signals]`, a CAN source; for
/// every other table, the simulator.
fn base_for(key: &Key) -> Table {
    match key.table.as_str() {
        "source" => {
            let kind = key
                .read_by
                .split(|c: char| !c.is_ascii_alphabetic())
                .find_map(|w| match w {
                    "all" => Some("simulator"),
                    "serial" | "can" | "replay" | "simulator" => Some(w),
                    _ => None,
                })
                .unwrap_or_else(|| panic!("{}: read by {:?}", key.dotted(), key.read_by));
            base(kind, None)
        }
        "source.kvh1750" => base("simulator", Some("kvh1750")),
        "source.stim300" => base("simulator", Some("stim300")),
        "source.text" => base("simulator", Some("text")),
        "source.can_signals" => base("can", None),
        _ => base("simulator", None),
    }
}

/// What the other keys are set to while `dotted` is probed, one list per context. Where another
/// key's rule would bind first (the window's blocks), it is set so that each bound of the
/// probed key's own range binds in some context; the cross-key rules themselves are in the
/// bad-config fixtures.
fn contexts(dotted: &str) -> Vec<Vec<(&'static str, Value)>> {
    match dotted {
        // With a sliding window of 300 s, a block over 100 s or under 3 ms breaks the window's
        // own rules; since the last reset, there is no window to break.
        "averaging.block_s" => vec![vec![("averaging.window_s", Value::Float(0.0))]],
        // 1 s blocks: the 100 000 blocks bind before the week; 10 s blocks: the week binds.
        // A window under min_duration_s's 30 s default is refused by that key, not this one.
        "averaging.window_s" => vec![
            vec![("averaging.min_duration_s", Value::Float(0.0))],
            vec![
                ("averaging.min_duration_s", Value::Float(0.0)),
                ("averaging.block_s", Value::Float(10.0)),
            ],
        ],
        // Not longer than a non-zero window: with none, the week binds.
        "averaging.min_duration_s" => vec![vec![("averaging.window_s", Value::Float(0.0))]],
        _ => vec![vec![]],
    }
}

fn parse(t: &Table) -> Result<Config, ConfigError> {
    Config::parse(&toml::to_string(t).unwrap(), &config_path())
}

/// The effective config of a valid `t`, as a table.
fn effective(t: &Table) -> Table {
    let config = parse(t).unwrap_or_else(|e| panic!("the test's own config is invalid: {e}"));
    config.effective_toml().parse().unwrap()
}

fn as_f64(v: &Value) -> Option<f64> {
    match v {
        Value::Integer(i) => Some(*i as f64),
        Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// The values a numeric key is set to: far from any bound, and just inside, at and just outside
/// each bound. A float key also takes integers (§2: "an integer where a float is expected is
/// accepted"); an integer key never takes a float.
fn probes(integer: bool, bounds: &[f64]) -> Vec<Value> {
    if integer {
        let mut v: Vec<i64> = vec![i64::MIN, -1, 0, 1, i64::MAX];
        for &b in bounds.iter().filter(|b| b.abs() < 9e18) {
            let b = b as i64;
            v.extend([b - 1, b, b + 1]);
        }
        let mut out: Vec<Value> = v.into_iter().map(Value::Integer).collect();
        out.extend(bounds.iter().map(|b| Value::Float(*b)));
        out
    } else {
        let mut v = vec![-1e300, -1.0, -1e-300, 0.0, 1e-300, 1.0, 1e300];
        v.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
        for &b in bounds {
            v.extend([step(b, false, -1.0), b, step(b, false, 1.0)]);
        }
        let whole = v
            .iter()
            .filter(|x| x.fract() == 0.0 && x.abs() < 1e15)
            .map(|x| Value::Integer(*x as i64))
            .collect::<Vec<_>>();
        let mut out: Vec<Value> = v.into_iter().map(Value::Float).collect();
        out.extend(whole);
        out
    }
    .into_iter()
    .fold(Vec::new(), |mut seen: Vec<Value>, v| {
        if !seen.iter().any(|s| show(s) == show(&v)) {
            seen.push(v);
        }
        seen
    })
}

/// A probe as the failures show it: short, and telling an integer from a float.
fn show(v: &Value) -> String {
    match v {
        Value::Float(f) if f.is_finite() && *f != 0.0 && !(1e-4..1e15).contains(&f.abs()) => {
            format!("{f:e} (float)")
        }
        Value::Float(f) => format!("{f:?} (float)"),
        other => other.to_string(),
    }
}

#[test]
fn every_number_is_taken_exactly_within_the_range_interface_md_writes() {
    let mut failures = Vec::new();
    let mut probed = 0;
    for key in keys().iter().filter(|k| k.numeric()) {
        let dotted = key.dotted();
        let integer = key.ty == "integer";
        let range = key.range();
        // For each condition of the range, whether a value just inside its bounds is allowed
        // in some context: otherwise the contexts never let that bound bind, and this test
        // would not see it drift.
        let mut reached: Vec<Vec<bool>> = range
            .iter()
            .flatten()
            .map(|alt| vec![false; alt.len()])
            .collect();
        for context in contexts(&dotted) {
            let mut base = base_for(key);
            for (k, v) in &context {
                set(&mut base, k, v.clone());
            }
            let eff = effective(&base);
            let other = |name: &str| {
                let other = format!("{}.{name}", key.table);
                get(&eff, &other)
                    .and_then(as_f64)
                    .unwrap_or_else(|| panic!("{dotted}: {other} is not a number"))
            };
            let mut bounds = Vec::new();
            for (i, alt) in range.iter().flatten().enumerate() {
                for (j, c) in alt.iter().enumerate() {
                    bounds.extend(terms(c).into_iter().map(|t| value_of(t, &other)));
                    reached[i][j] |= inside(c, integer, &other)
                        .iter()
                        .any(|v| allows(range.as_ref(), *v, &other));
                }
            }
            let at = context
                .iter()
                .map(|(k, v)| format!("{k} = {v}"))
                .collect::<Vec<_>>()
                .join(", ");
            let at = if at.is_empty() {
                at
            } else {
                format!(" (with {at})")
            };
            for value in probes(integer, &bounds) {
                let mut t = base.clone();
                set(&mut t, &dotted, value.clone());
                // An integer key takes no float, whatever its value.
                let expected = match value {
                    Value::Float(_) if integer => false,
                    _ => allows(range.as_ref(), as_f64(&value).unwrap(), &other),
                };
                let result = parse(&t);
                probed += 1;
                let value = show(&value);
                match (expected, result) {
                    (true, Ok(_)) => {}
                    (true, Err(e)) => failures.push(format!(
                        "{dotted} = {value}{at}: the document allows it, the code refuses: {e}"
                    )),
                    (false, Ok(_)) => failures.push(format!(
                        "{dotted} = {value}{at}: the document refuses it, the code accepts"
                    )),
                    (false, Err(e)) if e.key.as_deref() != Some(dotted.as_str()) => {
                        failures.push(format!("{dotted} = {value}{at}: refused, not by name: {e}"))
                    }
                    (false, Err(_)) => {}
                }
            }
        }
        for (i, alt) in range.iter().flatten().enumerate() {
            for (j, c) in alt.iter().enumerate() {
                if !reached[i][j] {
                    failures.push(format!(
                        "{dotted}: no context lets {c:?} bind; give it one in contexts()"
                    ));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "INTERFACE.md §2 and the code disagree:\n{}",
        failures.join("\n")
    );
    assert!(probed > 500, "only {probed} values probed");
}

/// The quoted values a string key's meaning lists (`"auto"`, `"single"`), where it lists two or
/// more: an enumeration, or examples of a format.
fn listed(key: &Key) -> Vec<String> {
    let quoted: Vec<String> = key
        .meaning
        .code
        .iter()
        .filter_map(|s| s.strip_prefix('"')?.strip_suffix('"').map(str::to_owned))
        .collect();
    if quoted.len() >= 2 {
        quoted
    } else {
        Vec::new()
    }
}

#[test]
fn every_listed_string_is_taken_and_an_unlisted_one_refused_by_name() {
    let mut failures = Vec::new();
    let mut checked = 0;
    // `kind` chooses which other keys a source needs, so it has its own tests and fixtures.
    for key in keys()
        .iter()
        .filter(|k| k.ty == "string" && k.dotted() != "source.kind")
    {
        let dotted = key.dotted();
        let values = listed(key);
        for v in &values {
            let mut t = base_for(key);
            // The cell says a replay or a simulator may also speak candump, with a DBC.
            if dotted == "source.protocol" && v == "candump" {
                t = base("replay", None);
                set(&mut t, "source.dbc", Value::String("imu.dbc".into()));
                set(&mut t, "source.can_signals", Value::Table(Table::new()));
            }
            set(&mut t, &dotted, Value::String(v.clone()));
            if let Err(e) = parse(&t) {
                failures.push(format!("{dotted} = {v:?}: listed, but refused: {e}"));
            }
            checked += 1;
        }
        if !values.is_empty() {
            let mut t = base_for(key);
            set(&mut t, &dotted, Value::String("no such value".into()));
            match parse(&t) {
                Ok(_) => failures.push(format!("{dotted}: an unlisted value is accepted")),
                Err(e) if e.key.as_deref() != Some(dotted.as_str()) => failures.push(format!(
                    "{dotted}: an unlisted value refused, not by name: {e}"
                )),
                Err(e) => {
                    // An enumeration refuses with the values it has (serde: "expected one of
                    // `a`, `b`"): they are the listed ones, so none is missing from the document.
                    if let Some((_, expected)) = e.message.split_once("expected one of ") {
                        let code: BTreeSet<&str> = expected.split('`').skip(1).step_by(2).collect();
                        let doc: BTreeSet<&str> = values.iter().map(String::as_str).collect();
                        if code != doc {
                            failures.push(format!(
                                "{dotted}: the document lists {doc:?}, the code has {code:?}"
                            ));
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 20, "only {checked} listed values");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Two values equal as TOML means them: numbers by value, whatever their type.
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b))
        }
        _ => match (as_f64(a), as_f64(b)) {
            (Some(x), Some(y)) => x == y,
            _ => a == b,
        },
    }
}

#[test]
fn every_default_interface_md_writes_is_the_effective_config_s() {
    let mut failures = Vec::new();
    let mut checked = 0;
    for key in keys() {
        let Some(default) = &key.default else {
            continue;
        };
        let eff = effective(&base_for(&key));
        match get(&eff, &key.dotted()) {
            Some(v) if same(v, default) => {}
            other => failures.push(format!(
                "{}: the document's default is {default}, the effective config has {other:?}",
                key.dotted()
            )),
        }
        checked += 1;
    }
    assert!(checked > 50, "only {checked} defaults checked");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_keys_of_interface_md_are_the_keys_of_the_code() {
    // Every kind, and every protocol's section; a CAN source with its optional signals set,
    // so that they are printed.
    let mut bases = vec![
        base("serial", None),
        base("replay", Some("text")),
        base("simulator", Some("stim300")),
    ];
    let mut can = base("can", None);
    set(
        &mut can,
        "source.can_signals.counter",
        Value::String("IMU_RATE.COUNTER".into()),
    );
    set(
        &mut can,
        "source.can_signals.status",
        Value::String("IMU_RATE.STATUS".into()),
    );
    bases.push(can);
    let mut code = BTreeSet::new();
    for b in &bases {
        code.extend(dotted_keys(&effective(b), &|_| true));
    }
    let keys = keys();
    let documented: BTreeSet<String> = keys.iter().map(Key::dotted).collect();
    let undocumented: Vec<&String> = code.difference(&documented).collect();
    assert!(
        undocumented.is_empty(),
        "keys of the code that INTERFACE.md §2 has no row for: {undocumented:?}"
    );
    let missing: Vec<String> = keys
        .iter()
        .filter(|k| !k.unset && !code.contains(&k.dotted()))
        .map(Key::dotted)
        .collect();
    assert!(
        missing.is_empty(),
        "keys of INTERFACE.md §2 that no effective config has: {missing:?}"
    );
}

#[test]
fn the_range_notation_reads_as_section_2_says() {
    let r = range("0 or 3 × block_s … 604 800 and ≤ 100 000 × block_s").unwrap();
    assert_eq!(r.len(), 2);
    assert_eq!(r[1].len(), 2);
    let block = |_: &str| 1.0;
    for (v, ok) in [
        (0.0, true),
        (2.9, false),
        (3.0, true),
        (1e5, true),
        (100_001.0, false),
    ] {
        assert_eq!(allows(Some(&r), v, &block), ok, "{v}");
    }
    let r = range("5, 10, 30 or 80").unwrap();
    assert_eq!(r.len(), 4);
    assert!(allows(Some(&r), 30.0, &block) && !allows(Some(&r), 31.0, &block));
    assert_eq!(number("4 294 967 295"), Some(4_294_967_295.0));
    assert_eq!(number("−1000"), Some(-1000.0));
    for not_a_range in [
        "block_s",
        "0x77",
        "1e6",
        "\"auto\"",
        "10 00",
        "0777 or more",
    ] {
        assert!(range(not_a_range).is_none(), "{not_a_range}");
    }
}
