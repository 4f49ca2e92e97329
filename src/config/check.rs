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

/// `v` is a finite number.
pub(super) fn finite(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, format!("must be a finite number, not {v}")))
    }
}

/// `v` is finite and above 0.
pub(super) fn positive(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("must be greater than 0, not {v}")))
    }
}

/// `v` is finite and 0 or more.
pub(super) fn non_negative(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("must be 0 or more, not {v}")))
    }
}
