//! `rl2 test` (placeholder until its issue lands).

use super::CliError;

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: &Args) -> Result<(), CliError> {
    Err(CliError::Usage("`rl2 test` is not built yet".into()))
}
