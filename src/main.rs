//! The `reassembly` command (src/command/), built with the `cli` feature (a default one).
//! Without it the binary still builds, so that tools which install every binary of a package
//! (cargo-ament-build skips one whose required features were not asked for by name) find it,
//! and it says what it lacks.

#[cfg(feature = "cli")]
mod command;

#[cfg(feature = "cli")]
fn main() -> std::process::ExitCode {
    command::main()
}

#[cfg(not(feature = "cli"))]
fn main() -> std::process::ExitCode {
    eprintln!("error: reassembly was built without its `cli` feature (the command line)");
    std::process::ExitCode::from(2)
}
