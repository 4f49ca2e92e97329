//! What several subcommands take: a config with its capture (`replay`, `allan`), and a
//! triple of numbers (`solve`, `simulate`).

use super::error::CliError;

/// The config and the capture a tool reads (`replay`, `allan`), flattened into its arguments.
#[derive(clap::Args, Debug)]
pub(crate) struct CaptureArgs {
    /// A gyrolatd config: its protocol settings and calibration are used (by `replay`, its
    /// averaging too).
    #[arg(long)]
    pub config: std::path::PathBuf,
    /// The capture (default: the config's replay `file`).
    #[arg(long)]
    pub file: Option<std::path::PathBuf>,
}

impl CaptureArgs {
    /// The config, and `--file` or else the config's replay `file`. `Err` exits 78 for an
    /// invalid config, 2 for no capture.
    pub(crate) fn load(
        &self,
        tool: &'static str,
    ) -> Result<(crate::config::Config, std::path::PathBuf), CliError> {
        use crate::config::{Config, SourceConfig};
        let config = Config::load(&self.config)
            .map_err(|e| CliError::failed(tool, format!("invalid config: {e}"), 78))?;
        let file = match (&self.file, &config.source) {
            (Some(f), _) => f.clone(),
            (None, SourceConfig::Replay { file, .. }) => file.clone(),
            (None, _) => {
                return Err(CliError::failed(
                    tool,
                    "the config has no replay file: give --file",
                    2,
                ));
            }
        };
        Ok((config, file))
    }
}

/// Parses `X,Y,Z` (commas and/or spaces) into three numbers.
pub(crate) fn parse_triple(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|p| !p.is_empty())
        .collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z (three numbers), got {s:?}"));
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{p:?} is not a finite number"))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triples() {
        assert_eq!(parse_triple("1,2,3").unwrap(), [1.0, 2.0, 3.0]);
        assert_eq!(parse_triple(" -1.5 , 2e-3 4").unwrap(), [-1.5, 0.002, 4.0]);
        assert!(parse_triple("1,2").is_err());
        assert!(parse_triple("1,2,x").is_err());
        assert!(parse_triple("1,2,nan").is_err());
    }
}
