//! Simulation: the cycle-time planner model, and (in progress) the dexel material-removal
//! simulation with verification against the part.
//!
//! `sim` reads canon ([`crate::toolpath`]), tools ([`crate::tool`]) and machines
//! ([`crate::machine`]); it never reads G-code text.

pub mod planner;

pub use planner::{estimate, ExecutedBlock, Planner, PlannerConfig, TimeEstimate};
