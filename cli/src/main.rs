//! `aim`: the one user-facing binary. Parsing and logging here; each command's
//! logic lives in the crate it belongs to.

mod bench;
mod certs;
mod children;
mod cli;
mod ctl;
mod demo;
mod eval;
mod fleet;
mod fuzz;
#[cfg(feature = "observe")]
mod observe;
mod planners;
#[cfg(feature = "learned")]
mod predictor;
mod procfs;
mod services;
mod soak;
#[cfg(feature = "learned")]
mod train;

fn main() -> std::process::ExitCode {
    cli::init_logging();
    match cli::run(<cli::Cli as clap::Parser>::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
