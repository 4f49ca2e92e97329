//! A config as a TOML table, by dotted key (`averaging.block_s`): what the config tests set,
//! read and walk.

use toml::{Table, Value};

/// Sets `dotted` to `value`, making the tables on the way.
pub fn set(t: &mut Table, dotted: &str, value: Value) {
    let mut parts: Vec<&str> = dotted.split('.').collect();
    let last = parts.pop().unwrap();
    let mut t = t;
    for p in parts {
        t = t
            .entry(p)
            .or_insert_with(|| Value::Table(Table::new()))
            .as_table_mut()
            .unwrap();
    }
    t.insert(last.to_owned(), value);
}

/// The value at `dotted`, if it is there.
pub fn get<'a>(t: &'a Table, dotted: &str) -> Option<&'a Value> {
    let (path, last) = dotted.rsplit_once('.')?;
    let mut t = t;
    for p in path.split('.') {
        t = t.get(p)?.as_table()?;
    }
    t.get(last)
}

/// The dotted keys of `t`'s values that `keep` takes, tables opened, in the table's order.
pub fn dotted_keys(t: &Table, keep: &dyn Fn(&Value) -> bool) -> Vec<String> {
    fn walk(t: &Table, prefix: &str, keep: &dyn Fn(&Value) -> bool, out: &mut Vec<String>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                Value::Table(sub) => walk(sub, &path, keep, out),
                v if keep(v) => out.push(path),
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    walk(t, "", keep, &mut out);
    out
}
