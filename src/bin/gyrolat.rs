//! `gyrolat`: watch the daemon, solve and budget by hand, simulate an IMU (INTERFACE.md §4).

fn main() -> std::process::ExitCode {
    gyrolat::cli::main()
}
