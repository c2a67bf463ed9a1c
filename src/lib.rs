//! Pneumatic UAV catapult with a pneumatic end-of-stroke damper: the coupled solver
//! (lumped and axisymmetric gas models), optimisation studies, and the service.

pub mod case;
pub mod dashboard;
pub mod http;
pub mod optimise;
pub mod service;
pub mod solver;
pub mod store;
