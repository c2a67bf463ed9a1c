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
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let env = std::env::var("CARGO_CFG_TARGET_ENV").unwrap_or_default();
    let wanted = std::env::var("CATAPULT_NO_PIE").is_ok_and(|v| v == "1");
    if wanted && os == "linux" && env == "gnu" {
        println!("cargo:rustc-link-arg-bins=-no-pie");
    }
}
