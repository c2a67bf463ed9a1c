//! The service over loopback, its limits, the CLI, the OpenAPI
//! contract and the dashboard in a real browser.
//!
//! One test binary per area (link time is most of a clean build's test cost);
//! each module is one former test file.

mod browser;
mod cli;
mod openapi_contract;
mod optimise_service;
mod service_api;
mod service_bounded;
mod service_cancel;
mod service_edge;
mod service_load;
mod service_postgres;
mod service_preview;
mod service_restart;
mod service_studies;
mod service_validation;
mod store_both;
mod support;
