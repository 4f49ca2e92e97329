//! How a subcommand fails: a value that carries what to say and the exit code (INTERFACE.md
//! §4), said once by `src/bin/gyrolat.rs`, and the writer everything printed on stdout goes
//! through, whose failures are such values.

use std::fmt;
use std::io::{self, Write};

/// A subcommand's failure. Its `Display` is the line said on stderr, `gyrolat TOOL: …`;
/// [`CliError::code`] is the exit code. A broken pipe (see [`CliError::is_broken_pipe`]) is
/// not a failure: the reader of the output has what it wanted.
#[derive(Debug, thiserror::Error)]
pub(crate) enum CliError {
    /// The subcommand cannot do what it was asked: an invalid argument or config, an
    /// unreadable capture, no converged report in time.
    #[error("gyrolat {tool}: {message}")]
    Failed {
        /// The subcommand, as typed.
        tool: &'static str,
        /// What went wrong, in a sentence.
        message: String,
        /// The exit code.
        code: u8,
    },
    /// Writing the subcommand's output failed.
    #[error("gyrolat {tool}: {what}: {source}")]
    Write {
        /// The subcommand, as typed.
        tool: &'static str,
        /// What was being written (`writing stdout`).
        what: &'static str,
        /// The exit code.
        code: u8,
        /// The write's error.
        source: io::Error,
    },
}

impl CliError {
    /// A [`CliError::Failed`].
    pub(crate) fn failed(tool: &'static str, message: impl Into<String>, code: u8) -> CliError {
        CliError::Failed {
            tool,
            message: message.into(),
            code,
        }
    }

    /// The process's exit code.
    pub(crate) fn code(&self) -> u8 {
        match self {
            CliError::Failed { code, .. } | CliError::Write { code, .. } => *code,
        }
    }

    /// Whether the output's reader went away (a pipe to `head` that has read enough). The tool
    /// then exits 0 and says nothing: SIGPIPE is ignored (Rust's runtime does so, and it must
    /// stay so for `watch`'s socket), so a closed pipe shows as this error instead.
    pub(crate) fn is_broken_pipe(&self) -> bool {
        matches!(self, CliError::Write { source, .. } if source.kind() == io::ErrorKind::BrokenPipe)
    }
}

/// The process's stdout for one subcommand: what it prints goes through here, so that a write
/// that fails is a [`CliError`] naming the subcommand (exit 1) rather than `println!`'s panic.
/// `write!` and `writeln!` work on it and return `Result<(), CliError>`.
pub(crate) struct Stdout {
    tool: &'static str,
    out: io::StdoutLock<'static>,
}

impl Stdout {
    /// Locks stdout for `tool`'s output.
    pub(crate) fn new(tool: &'static str) -> Stdout {
        Stdout {
            tool,
            out: io::stdout().lock(),
        }
    }

    /// What `write!` calls.
    pub(crate) fn write_fmt(&mut self, args: fmt::Arguments<'_>) -> Result<(), CliError> {
        self.out.write_fmt(args).map_err(|e| self.error(e))
    }

    /// Hands everything written so far on: stdout is only line-buffered, and an error of the
    /// last write must be seen before the subcommand says it succeeded.
    pub(crate) fn flush(&mut self) -> Result<(), CliError> {
        self.out.flush().map_err(|e| self.error(e))
    }

    fn error(&self, source: io::Error) -> CliError {
        CliError::Write {
            tool: self.tool,
            what: "writing stdout",
            code: 1,
            source,
        }
    }
}

/// Writes `text` on stderr as it is (the callers write their `gyrolat TOOL: ` and newline), for
/// what is not a failure (progress, waiting). A stderr that cannot be written to is no reason
/// to stop, nor to panic as `eprintln!` would.
pub(crate) fn note(text: impl fmt::Display) {
    let _ = write!(io::stderr(), "{text}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_broken_pipe_is_told_apart_and_codes_are_kept() {
        let pipe = |kind| CliError::Write {
            tool: "replay",
            what: "writing stdout",
            code: 1,
            source: io::Error::from(kind),
        };
        assert!(pipe(io::ErrorKind::BrokenPipe).is_broken_pipe());
        let full = pipe(io::ErrorKind::StorageFull);
        assert!(!full.is_broken_pipe());
        assert_eq!(full.code(), 1);
        assert!(
            full.to_string()
                .starts_with("gyrolat replay: writing stdout: ")
        );
        let e = CliError::failed("allan", "invalid config: x", 78);
        assert_eq!(
            (e.to_string().as_str(), e.code()),
            ("gyrolat allan: invalid config: x", 78)
        );
        assert!(!e.is_broken_pipe());
    }
}
