//! A simulated Grbl 1.1 controller: the same protocol as the real one, on a pseudo-terminal
//! or an in-memory link, with Grbl's buffer behaviour, states, soft limits, `$` commands,
//! check mode and error numbers, a log of the moves it executed, a virtual clock, and
//! fault injection for tests.
//!
//! [`Grbl`] is the controller with no I/O of its own (feed bytes and the time in, take
//! bytes out); [`runner`] runs it on a link in (scaled) real time. Lines are executed by
//! a [`LineExecutor`] (backed by [`crate::gcode::Interpreter`] in its Grbl dialect) and
//! motion takes the time a [`MotionModel`] says (backed by [`crate::sim::planner`], the
//! one planner model, so emulated motion takes exactly the time the estimator predicts).
//!
//! Architecture invariants: the emulator reads only the protocol types of `control`;
//! every number it reports comes from the interpreter and the planner, never a parallel
//! model of its own.

pub mod backend;
pub mod gcode_exec;
pub mod grbl;
pub mod runner;
pub mod surface;

pub use backend::PlannerMotion;
pub use gcode_exec::GcodeExecutor;
pub use grbl::{EmulatorConfig, ExecutedMove, FaultKind, FaultPlan, Grbl};
pub use runner::{build, spawn, spawn_in_memory, spawn_pty, EmulatorHandle};
pub use surface::{Block, ProbeWorld, Setter, Surface};

use crate::sim::ExecutedBlock;
use crate::toolpath::Move;
use glam::DVec3;

/// What the emulator needs from a G-code interpreter. Canon is in the interpreter's frame
/// (work coordinates of G54); [`LineExecutor::frame_origin`] places it in the machine.
pub trait LineExecutor: Send {
    /// Interprets one line (already stripped of blanks and comments); its canon, or
    /// Grbl's error number.
    fn execute(&mut self, line: &str) -> Result<Vec<Move>, u8>;
    /// The body of `$G`'s `[GC:…]`.
    fn parser_state(&self) -> String;
    /// Back to the power-on modal state after a reset, with the tool at `position`
    /// (canon frame); coordinate systems are kept (they live in EEPROM).
    fn reset(&mut self, position: DVec3);
    /// The target of a `$J=` jog (its words after `=`), without touching modal state (the
    /// caller moves the position with [`LineExecutor::set_position`] once it accepts it).
    fn jog(&mut self, words: &str) -> Result<Move, u8>;
    /// Machine coordinates of the canon frame's origin.
    fn frame_origin(&self) -> DVec3;
    /// The work coordinate offset Grbl reports as `WCO` (active system plus G92).
    fn work_offset(&self) -> DVec3;
    /// The `$#` report lines (without line endings).
    fn offsets_report(&self) -> Vec<String>;
    /// Moves the parser's idea of the tool to `position` (canon frame), as Grbl syncs it
    /// after a probe cycle.
    fn set_position(&mut self, position: DVec3);
}

/// What the emulator needs from a planner model: Grbl's block buffer with timing.
pub trait MotionModel: Send {
    /// Empties the buffer, the tool at `position` (machine coordinates).
    fn reset(&mut self, position: DVec3);
    /// Usable blocks.
    fn capacity(&self) -> usize;
    /// Blocks planned and not yet executed.
    fn planned(&self) -> usize;
    /// Blocks Grbl's `Bf:` counts at `t` while motion runs: the planned ones not yet
    /// wholly prepared into the stepper's segment buffer (see
    /// [`crate::sim::planner::Planner::unprepared_at`]).
    fn unprepared_at(&self, t: f64) -> usize {
        let _ = t;
        self.planned()
    }
    /// Blocks `mv` will take from the current end point.
    fn blocks_needed(&self, mv: &Move) -> usize;
    /// Plans `mv` (machine coordinates); when idle it starts no earlier than `now`.
    fn push_at(&mut self, mv: &Move, tag: u64, now: f64);
    /// Plans a jog's straight move, which the feed override does not scale (Grbl's
    /// `jog_execute`).
    fn push_jog_at(&mut self, mv: &Move, tag: u64, now: f64);
    /// Commits every block that ends by `t`.
    fn advance_to(&mut self, t: f64);
    /// Takes the committed blocks, oldest first.
    fn drain_into(&mut self, out: &mut Vec<ExecutedBlock>);
    /// Tool position at `t` under the current plan.
    fn position_at(&self, t: f64) -> DVec3;
    /// Tool speed (mm/s) at `t` under the current plan.
    fn speed_at(&self, t: f64) -> f64;
    /// Feed hold at `t`: decelerate to rest along the path; the time motion stops and the
    /// tag of a block split at the stop point.
    fn hold(&mut self, t: f64) -> (f64, Option<u64>);
    /// Feed and rapid overrides (percent) from `now` on: the buffer is re-planned.
    fn set_overrides(&mut self, now: f64, feed_pct: u16, rapid_pct: u16);
}

#[cfg(test)]
mod tests;
