//! What validation says before the file and position are known: the failing key and why, and
//! the checks of numbers that every table uses.

/// A validation failure before the file and position are attached.
pub(super) struct Invalid {
    /// The dotted key.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

/// An [`Invalid`] of `key`.
pub(super) fn invalid(key: impl Into<String>, message: impl Into<String>) -> Invalid {
    Invalid {
        key: key.into(),
        message: message.into(),
    }
}

/// `v` is finite and within `lo ..= hi` (`unit` names what it counts, for the message; a `lo`
/// of [`f64::MIN_POSITIVE`] means "greater than 0", an infinite end no bound there).
pub(super) fn within(key: &str, v: f64, (lo, hi): (f64, f64), unit: &str) -> Result<f64, Invalid> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        return Ok(v);
    }
    if lo == f64::NEG_INFINITY && hi == f64::INFINITY {
        return Err(invalid(
            key,
            format!("must be a finite number, not {}", show(v)),
        ));
    }
    let range = if hi == f64::INFINITY {
        format!("{} or more", show(lo))
    } else if lo == 0.0 {
        format!("0 or more, at most {hi} {unit}")
    } else if lo == f64::MIN_POSITIVE {
        format!("greater than 0, at most {hi} {unit}")
    } else if lo > 0.0 && (v.is_nan() || v <= 0.0) {
        format!("greater than 0: between {lo} and {hi} {unit}")
    } else {
        format!("between {lo} and {hi} {unit}")
    };
    Err(invalid(key, format!("must be {range}, not {}", show(v))))
}

/// `n` with its digits in groups of three, as INTERFACE.md writes numbers: `65 536`.
pub(super) fn grouped(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, d) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(d);
    }
    out
}

/// A number as a message shows it: plainly where that is short, else with an exponent (`1e300`,
/// not three hundred digits).
pub(super) fn show(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}
