//! swarf: a CAM and NC machine-control workstation.
//!
//! The pipeline is one straight line: a model file becomes a [`geom::Mesh`]; CAM
//! strategies turn it into the canonical toolpath ([`toolpath::Toolpath`]); posts write it
//! as G-code; the G-code interpreter reads any program back into canon; the simulator and
//! the sender consume canon and G-code. See `ARCHITECTURE.md`.

pub mod cam;
pub mod cli;
pub mod control;
pub mod emulator;
pub mod error;
pub mod feeds;
pub mod gcode;
pub mod geom;
#[cfg(feature = "gui")]
pub mod gui;
pub mod job;
pub mod machine;
pub mod plan;
pub mod post;
pub mod progress;
pub mod sim;
pub mod tool;
pub mod toolpath;

pub use error::{Error, ErrorKind, Result};
