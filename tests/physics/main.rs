//! Physics oracles of both gas models: analytic solutions, conservation, the
//! independent implementation of the lumped model, agreement between the models.
//!
//! One test binary per area (link time is most of a clean build's test cost);
//! each module is one former test file.

mod axisym_conservation;
mod axisym_ideal_gun;
mod axisym_lumped_agreement;
mod axisym_riemann;
mod field_driver;
mod lumped_oracles;
mod oracle_cases;
