//! What the device-settings tables of every protocol share: the error that names a config key,
//! and the checks serde cannot make.

/// An error in a device-settings value, naming the config key (relative to its
/// `[source.<protocol>]` table).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct SettingsError {
    /// The key, e.g. `rate_hz`.
    pub key: &'static str,
    /// What is wrong with it.
    pub message: String,
}

/// The highest sample rate a device setting may say, samples per second: ten times the
/// fastest unit these protocols serve (a 10 kHz KVH), and a period of 10 µs, which the decoders'
/// µs clocks still resolve.
pub const MAX_RATE_HZ: f64 = 100_000.0;

/// Checks a sample rate setting: finite, positive, at most [`MAX_RATE_HZ`].
pub(crate) fn check_rate(key: &'static str, rate_hz: f64) -> Result<(), SettingsError> {
    if rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ {
        Ok(())
    } else {
        Err(SettingsError {
            key,
            message: format!(
                "must be a positive number of samples per second, at most {MAX_RATE_HZ}, not {rate_hz}"
            ),
        })
    }
}

/// The latest time a capture's timestamp may say, seconds: Unix time in the year 2286. Past it
/// (or before 0) a timestamp is no clock's, and its line or frame is counted bad: pacing a
/// replay by it would wait for ever.
pub(crate) const MAX_TIME_S: f64 = 1e10;
