//! The command line of rl2: one file per subcommand, each with its clap `Args` and a
//! `run` that calls the library. Errors come back typed from the library layers and are
//! printed once, here, with a non-zero exit status.

use std::fmt;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod baseline;
mod demonstrations;
mod dispatch;
mod files;
pub mod penalty;
pub mod pf;
pub mod reproduce;
pub mod run;
pub mod simulate;
mod summary;
pub mod test;
pub mod train;

/// rl2: safe reinforcement learning for active distribution networks, with penalty
/// functions designed and refined by a language model (the RL2 mechanism).
#[derive(Debug, Parser)]
#[command(name = "rl2", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Solve the AC power flow of a MATPOWER case and print voltages, losses and P0/Q0.
    Pf(pf::Args),
    /// Run one day of the energy-management environment under a fixed policy.
    Simulate(simulate::Args),
    /// Check penalty designs: parse, compile and verify the formulas.
    #[command(subcommand)]
    Penalty(penalty::Command),
    /// Train a SAC agent on a scenario with a given penalty design.
    Train(train::Args),
    /// Test a trained policy on a named day.
    Test(test::Args),
    /// The main job: the multi-round RL2 loop (design → train → test → refine).
    Run(run::Args),
    /// Export, solve and check the DistFlow MISOCP baseline of a day.
    Baseline(baseline::Args),
    /// Regenerate the paper's Table III and training-curve figures.
    Reproduce(reproduce::Args),
}

/// An error that ends a command: the message a user reads, and the exit status.
#[derive(Debug)]
pub enum CliError {
    /// An error from one of the library layers (grid, env, penalty, ...), with its own
    /// message naming the file, line or field at fault.
    Layer(Box<dyn std::error::Error + Send + Sync>),
    /// The command ran but its verdict is negative (a penalty design failed
    /// verification, a solver found no optimum): the report was already printed.
    Verdict(String),
    /// Arguments that clap could not reject on its own.
    Usage(String),
}

impl<E: std::error::Error + Send + Sync + 'static> From<E> for CliError {
    fn from(e: E) -> Self {
        CliError::Layer(Box::new(e))
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Layer(e) => {
                // Some layers put the cause in their message and also return it as the
                // source; print each cause once.
                let mut text = e.to_string();
                let mut source = e.source();
                while let Some(s) = source {
                    let cause = s.to_string();
                    if !text.contains(&cause) {
                        text.push_str(": ");
                        text.push_str(&cause);
                    }
                    source = s.source();
                }
                f.write_str(&text)
            }
            CliError::Verdict(m) | CliError::Usage(m) => f.write_str(m),
        }
    }
}

/// An error whose message already names the file, field and cause: printed as is.
#[derive(Debug)]
pub(crate) struct Failure(pub String);

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Failure {}

pub(crate) fn fail(msg: impl Into<String>) -> CliError {
    CliError::Layer(Box::new(Failure(msg.into())))
}

/// `SacError` (and `NnError`) messages include their cause already; printing them flat
/// keeps `CliError`'s source chain from repeating it.
pub(crate) fn flat(e: impl std::error::Error) -> CliError {
    fail(e.to_string())
}

impl CliError {
    fn exit_code(&self) -> u8 {
        match self {
            CliError::Layer(_) => 1,
            CliError::Verdict(_) => 1,
            CliError::Usage(_) => 2,
        }
    }
}

/// Runs the command line; `main.rs` calls only this.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Pf(a) => pf::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Penalty(c) => penalty::run(c),
        Command::Train(a) => train::run(a),
        Command::Test(a) => test::run(a),
        Command::Run(a) => run::run(a),
        Command::Baseline(a) => baseline::run(a),
        Command::Reproduce(a) => reproduce::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::CliError;
    use std::fmt;

    #[derive(Debug)]
    struct Outer(std::io::Error, bool);
    impl fmt::Display for Outer {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            if self.1 {
                write!(f, "cannot read x.json: {}", self.0)
            } else {
                write!(f, "cannot read x.json")
            }
        }
    }
    impl std::error::Error for Outer {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn each_cause_is_printed_once() {
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let with = CliError::from(Outer(io(), true)).to_string();
        assert_eq!(with, "cannot read x.json: no such file");
        let without = CliError::from(Outer(io(), false)).to_string();
        assert_eq!(without, "cannot read x.json: no such file");
    }
}
