//! `rl2 penalty ...` (placeholder until its issue lands).

use super::CliError;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Verify a penalty design.
    Check {},
}

pub fn run(_c: &Command) -> Result<(), CliError> {
    Err(CliError::Usage(
        "`rl2 penalty check` is not built yet".into(),
    ))
}
