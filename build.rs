//! Link the `catapult` binary as a position-dependent executable (`-no-pie`) on
//! Linux/glibc. A PIE binary of this size carries ~27 000 relative relocations that the
//! dynamic loader applies at every start, about an eighth of a short `catapult run`
//! process's CPU (docs/performance.md, "Fourth session"); without PIE the linker resolves
//! them and 219 remain. The flag is the binary's only (not the library, tests or
//! benches), and a build script rather than `rustflags` so that a build with its own
//! `RUSTFLAGS` (the Dockerfile's) links the same way. The price: the executable's own
//! image is not address-randomised (shared libraries, stack and heap still are).

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let env = std::env::var("CARGO_CFG_TARGET_ENV").unwrap_or_default();
    if os == "linux" && env == "gnu" {
        println!("cargo:rustc-link-arg-bins=-no-pie");
    }
}
