//! `gyrolatd`: reads an IMU, estimates latitude, publishes it on a Unix socket (INTERFACE.md §1).

fn main() -> std::process::ExitCode {
    gyrolat::daemon::main()
}
