//! Link the `catapult` binary's relative relocations packed (`-z pack-relative-relocs`,
//! DT_RELR) on Linux/glibc: the binary stays position-independent (its image is still
//! address-randomised), but its ~27 700 relative relocations take 5 KB instead of 655 KB,
//! which the dynamic loader reads at every start (docs/performance.md, "Sixth session":
//! loader cycles 393 k → 234 k, page faults 266 → 219 a process). It needs glibc ≥ 2.36
//! where the binary runs (the Dockerfile's bookworm has 2.36) and GNU ld ≥ 2.38 or lld
//! ≥ 15 where it is linked; `CATAPULT_RELR=0` leaves it out.
//!
//! Optionally link the `catapult` binary as a position-dependent executable (`-no-pie`)
//! on Linux/glibc, when built with `CATAPULT_NO_PIE=1`. A PIE binary of this size carries
//! ~27 000 relative relocations that the dynamic loader applies at every start, about an
//! eighth of a short `catapult run` process's CPU (docs/performance.md, "Fourth
//! session"); without PIE the linker resolves them and 219 remain. The price is that the
//! executable's own image is not address-randomised, a hardening loss for `catapult
//! serve` facing a network, so the default build stays PIE; a batch machine that runs
//! `catapult run` in shell loops may opt in. The flag is the binary's only (not the
//! library, tests or benches), and a build script rather than `rustflags` so that a build
//! with its own `RUSTFLAGS` (the Dockerfile's) links the same way.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    // `sqlx::migrate!` embeds the migrations; a proc macro cannot tell cargo it read them.
    println!("cargo:rerun-if-changed=migrations");
    println!("cargo:rerun-if-env-changed=CATAPULT_NO_PIE");
    println!("cargo:rerun-if-env-changed=CATAPULT_RELR");
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let env = std::env::var("CARGO_CFG_TARGET_ENV").unwrap_or_default();
    if os != "linux" || env != "gnu" {
        return;
    }
    if std::env::var("CATAPULT_NO_PIE").is_ok_and(|v| v == "1") {
        // A position-dependent binary has almost no relative relocations left to pack.
        println!("cargo:rustc-link-arg-bins=-no-pie");
    } else if std::env::var("CATAPULT_RELR").map_or(true, |v| v != "0") {
        println!("cargo:rustc-link-arg-bins=-Wl,-z,pack-relative-relocs");
    }
}
