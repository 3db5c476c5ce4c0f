//! The statically linked `rl2` (README, "One static binary"): it has no program
//! interpreter (so no shared libc or loader is needed on a node), and `rl2 pf` and
//! `rl2 simulate` print exactly what the ordinary build prints.
//!
//! The binary is built outside `cargo test` (another target and RUSTFLAGS):
//! `.ci/run` builds it with
//! `RUSTFLAGS="-C target-feature=+crt-static" cargo build --profile static-check
//! --target x86_64-unknown-linux-gnu --bin rl2` and passes its path in
//! `RL2_STATIC_BINARY`. Without it the test skips with a note (and fails when
//! `RL2_REQUIRE_STATIC=1`, as in CI).

use std::path::{Path, PathBuf};
use std::process::Command;

fn static_binary() -> Option<PathBuf> {
    match std::env::var_os("RL2_STATIC_BINARY") {
        Some(p) => Some(PathBuf::from(p)),
        None => {
            assert!(
                std::env::var("RL2_REQUIRE_STATIC").as_deref() != Ok("1"),
                "RL2_REQUIRE_STATIC=1 but RL2_STATIC_BINARY is not set"
            );
            eprintln!(
                "note: RL2_STATIC_BINARY is not set; skipping the static binary's checks \
                 (see this file's doc for the build command)"
            );
            None
        }
    }
}

/// The ELF program header types of `path` (64-bit little-endian only).
fn program_header_types(path: &Path) -> Vec<u32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..4], b"\x7fELF", "not an ELF file");
    assert_eq!(bytes[4], 2, "not a 64-bit ELF file");
    assert_eq!(bytes[5], 1, "not little-endian");
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    let phoff = u64::from_le_bytes(bytes[0x20..0x28].try_into().unwrap()) as usize;
    let (phentsize, phnum) = (u16_at(0x36), u16_at(0x38));
    (0..phnum)
        .map(|i| {
            let at = phoff + i * phentsize;
            u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
        })
        .collect()
}

const PT_INTERP: u32 = 3;

fn run(binary: &Path, args: &[&str]) -> String {
    let out = Command::new(binary)
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", binary.display()));
    assert!(
        out.status.success(),
        "{} {args:?}: {}",
        binary.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn the_static_binary_needs_no_loader_and_prints_what_the_ordinary_build_prints() {
    let Some(binary) = static_binary() else {
        return;
    };
    // The ordinary build, for comparison: it does have an interpreter (ld-linux), which
    // shows that the check below can fail.
    let ordinary = PathBuf::from(env!("CARGO_BIN_EXE_rl2"));
    assert!(program_header_types(&ordinary).contains(&PT_INTERP));
    let types = program_header_types(&binary);
    assert!(
        !types.contains(&PT_INTERP),
        "{} asks for a program interpreter: it is dynamically linked",
        binary.display()
    );
    if let Ok(out) = Command::new("ldd").arg(&binary).output() {
        let text = String::from_utf8_lossy(&out.stdout).to_string()
            + &String::from_utf8_lossy(&out.stderr);
        assert!(
            text.contains("statically linked") || text.contains("not a dynamic executable"),
            "ldd: {text}"
        );
    }
    for args in [
        &["pf", "--case", "cases/ieee33/case33bw.m"][..],
        &[
            "simulate",
            "--case",
            "cases/ieee33",
            "--policy",
            "rule",
            "--json",
        ][..],
        &[
            "simulate",
            "--case",
            "cases/ieee69",
            "--policy",
            "idle",
            "--shield",
            "--json",
        ][..],
    ] {
        assert_eq!(run(&binary, args), run(&ordinary, args), "rl2 {args:?}");
    }
}
