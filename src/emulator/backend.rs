//! The emulator's motion seam backed by the one planner model ([`crate::sim::planner`]).

use super::MotionModel;
use crate::machine::Machine;
use crate::sim::planner::{Planner, PlannerConfig};
use crate::sim::ExecutedBlock;
use crate::toolpath::{ArcGeometry, Move};
use glam::DVec3;

/// Segments Grbl 1.1h's stepper prepares ahead (`config.h`: `SEGMENT_BUFFER_SIZE` 6, a
/// ring that holds one fewer).
pub const PREPARED_SEGMENTS: usize = 5;
/// Longest prepared segment (s): `stepper.c`'s `DT_SEGMENT`, one acceleration tick at
/// `ACCELERATION_TICKS_PER_SECOND` 100.
pub const SEGMENT_SECONDS: f64 = 0.01;

/// [`MotionModel`] on [`crate::sim::planner::Planner`].
pub struct PlannerMotion {
    cfg: PlannerConfig,
    planner: Planner,
}

impl PlannerMotion {
    /// The planner model of `machine`.
    pub fn new(machine: &Machine) -> Self {
        let cfg = PlannerConfig::from_machine(machine);
        PlannerMotion {
            planner: Planner::with_config(cfg.clone()),
            cfg,
        }
    }

    /// Feed and rapid overrides in percent (Grbl's `Ov:` values) from `now` on: the block
    /// running at `now` is split there and everything still planned is re-planned with the
    /// new nominal speeds ([`Planner::set_overrides`]).
    pub fn set_overrides(&mut self, now: f64, feed_pct: u16, rapid_pct: u16) {
        self.planner.set_overrides(
            now,
            f64::from(feed_pct) / 100.0,
            f64::from(rapid_pct) / 100.0,
        );
    }
}

impl MotionModel for PlannerMotion {
    fn reset(&mut self, position: DVec3) {
        let clock = self.planner.clock();
        self.planner = Planner::with_config(self.cfg.clone());
        self.planner.set_position(position);
        // A fresh planner starts at time 0; the next push_at moves it to "now".
        let _ = clock;
    }
    fn capacity(&self) -> usize {
        self.planner.config().blocks
    }
    fn planned(&self) -> usize {
        self.planner.len()
    }
    fn unprepared_at(&self, t: f64) -> usize {
        self.planner
            .unprepared_at(t, PREPARED_SEGMENTS, SEGMENT_SECONDS)
    }
    fn blocks_needed(&self, mv: &Move) -> usize {
        match mv {
            Move::Arc {
                to,
                center,
                plane,
                dir,
                extra_turns,
                ..
            } => {
                let g = ArcGeometry::new(
                    self.planner.position(),
                    *to,
                    *center,
                    *plane,
                    *dir,
                    *extra_turns,
                );
                self.planner.arc_segments(&g)
            }
            Move::Cycle(_) => self.capacity(),
            _ => 1,
        }
    }
    fn push_at(&mut self, mv: &Move, tag: u64, now: f64) {
        self.planner.push_at(mv, tag, now);
    }
    fn push_jog_at(&mut self, mv: &Move, tag: u64, now: f64) {
        match mv {
            Move::Linear { to, feed } => self.planner.push_jog_at(*to, *feed, tag, now),
            other => self.planner.push_at(other, tag, now),
        }
    }
    fn advance_to(&mut self, t: f64) {
        self.planner.advance_to(t);
    }
    fn drain_into(&mut self, out: &mut Vec<ExecutedBlock>) {
        out.extend(self.planner.drain());
    }
    fn position_at(&self, t: f64) -> DVec3 {
        self.planner.position_at(t)
    }
    fn speed_at(&self, t: f64) -> f64 {
        self.planner.speed_at(t)
    }
    fn hold(&mut self, t: f64) -> (f64, Option<u64>) {
        self.planner.hold(t)
    }
    fn set_overrides(&mut self, now: f64, feed_pct: u16, rapid_pct: u16) {
        PlannerMotion::set_overrides(self, now, feed_pct, rapid_pct);
    }
}
