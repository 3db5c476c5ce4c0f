//! The `rl2` binary: parses the command line and hands over to the library.

use std::process::ExitCode;

fn main() -> ExitCode {
    restore_default_sigpipe();
    rl2::cli::main()
}

/// `rl2 test --json | head -c 100` must end quietly, as `cat` does, not panic with
/// "failed printing to stdout: Broken pipe". Rust ignores SIGPIPE, so every `println!`
/// to a closed pipe would panic; restoring the default action lets the kernel end the
/// process at the first such write. No result is lost: every result file is written
/// to a temporary file and renamed (`atomic`), so a kill leaves the old file or the new.
#[cfg(unix)]
fn restore_default_sigpipe() {
    // POSIX signal(2); SIGPIPE is 13 and SIG_DFL is 0 on Linux, the BSDs and macOS.
    unsafe extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    // SAFETY: called first in main, before any thread starts; it only resets one
    // signal's disposition to the default.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_default_sigpipe() {}
