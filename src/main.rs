//! The `rl2` binary: parses the command line and hands over to the library.

use std::process::ExitCode;

fn main() -> ExitCode {
    rl2::cli::main()
}
