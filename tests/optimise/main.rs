//! The optimiser: analytic problems, studies on the solver, robust designs, the CLI.
//!
//! One test binary per area (link time is most of a clean build's test cost);
//! each module is one former test file.

mod common;
mod optimise_analytic;
mod optimise_cli;
mod optimise_robust;
mod optimise_study;
