//! Remaining time of a program being streamed, from the one planner model
//! ([`crate::sim::planner`], the cycle-time estimate's and the emulator's): the planned
//! time at the end of every source line, so that the time left once line `n` has certainly
//! run is the total minus the time at the end of `n`.
//!
//! Feed and rapid overrides change the plan (they scale the blocks' nominal speeds and so
//! the junction limits), not just the clock: at an override other than 100 % the whole
//! program is planned again at that override, once per override pair (kept for the next
//! ask), so the figure is the planner's own at that override rather than a scaled guess.

use crate::machine::Machine;
use crate::sim::planner::{plan_blocks, PlannerConfig};
use crate::toolpath::Toolpath;
use glam::DVec3;
use std::collections::HashMap;

/// Planned time at the end of each source line of a program, at one pair of overrides.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LineTimes {
    /// Source lines that take time, ascending.
    lines: Vec<usize>,
    /// Planner time (s) at the end of each of `lines`, non-decreasing.
    ends: Vec<f64>,
    /// Planner time of the whole program (s).
    total: f64,
}

impl LineTimes {
    /// Plans `toolpath` with `cfg` from `start` (`None`: its first motion target) and
    /// records when the last block of each source line ends. Canon without source lines
    /// (not read from G-code) counts as line 0.
    pub fn plan(toolpath: &Toolpath, cfg: &PlannerConfig, start: Option<DVec3>) -> LineTimes {
        let start = start
            .or_else(|| toolpath.first_position())
            .unwrap_or(DVec3::ZERO);
        let mut ends: Vec<(usize, f64)> = Vec::new();
        let line_of = |section: usize, i: usize| {
            let lines = &toolpath.sections[section].source_lines;
            u64::from(lines.get(i).copied().unwrap_or(0))
        };
        let total = plan_blocks(toolpath, cfg, start, line_of, |b| {
            let line = b.tag as usize;
            match ends.last_mut() {
                Some((l, t)) if *l == line => *t = t.max(b.end_time),
                _ => ends.push((line, b.end_time)),
            }
        });
        // Source lines run in order; keep the table sorted and its times monotone even if
        // a program's canon came out of order.
        ends.sort_by_key(|&(l, _)| l);
        let mut lines = Vec::with_capacity(ends.len());
        let mut times = Vec::with_capacity(ends.len());
        let mut latest = 0.0_f64;
        for (l, t) in ends {
            latest = latest.max(t);
            if lines.last() == Some(&l) {
                *times.last_mut().expect("same length") = latest;
            } else {
                lines.push(l);
                times.push(latest);
            }
        }
        LineTimes {
            lines,
            ends: times,
            total,
        }
    }

    /// Planned time of the whole program (s).
    pub fn total(&self) -> f64 {
        self.total
    }

    /// Planned time (s) at the end of source line `line`: the end of the last line at or
    /// before it that takes time (0 before the first).
    pub fn time_at_end_of(&self, line: usize) -> f64 {
        match self.lines.partition_point(|&l| l <= line) {
            0 => 0.0,
            n => self.ends[n - 1],
        }
    }

    /// Time left (s) once source line `last_done` has run (`None`: nothing has run yet).
    pub fn remaining_after(&self, last_done: Option<usize>) -> f64 {
        let done = last_done.map_or(0.0, |l| self.time_at_end_of(l));
        (self.total - done).max(0.0)
    }
}

/// Overrides in percent, as the controller reports them (`Ov:` feed, rapid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct OverridePct {
    pub feed: u16,
    pub rapid: u16,
}

impl Default for OverridePct {
    fn default() -> Self {
        OverridePct {
            feed: 100,
            rapid: 100,
        }
    }
}

/// The remaining-time estimate of one stream.
#[derive(Debug, Clone)]
pub struct StreamEta {
    toolpath: Toolpath,
    cfg: PlannerConfig,
    start: Option<DVec3>,
    /// Line tables by override pair; 100 % is planned at once.
    tables: HashMap<OverridePct, LineTimes>,
}

impl StreamEta {
    /// The estimate of `toolpath` (the pre-flight check's canon of the program) on
    /// `machine`.
    pub fn new(toolpath: Toolpath, machine: &Machine) -> StreamEta {
        StreamEta::with_config(toolpath, PlannerConfig::from_machine(machine), None)
    }

    /// The estimate with explicit planner parameters, from `start` (`None`: the first
    /// motion target). The config's own overrides are replaced by the live ones.
    pub fn with_config(toolpath: Toolpath, cfg: PlannerConfig, start: Option<DVec3>) -> StreamEta {
        let mut eta = StreamEta {
            toolpath,
            cfg,
            start,
            tables: HashMap::new(),
        };
        eta.table(OverridePct::default());
        eta
    }

    /// The line table at `ov`, planned on first use.
    pub fn table(&mut self, ov: OverridePct) -> &LineTimes {
        let (toolpath, start) = (&self.toolpath, self.start);
        let base = &self.cfg;
        self.tables.entry(ov).or_insert_with(|| {
            let mut cfg = base.clone();
            cfg.feed_override = f64::from(ov.feed) / 100.0;
            cfg.rapid_override = f64::from(ov.rapid) / 100.0;
            LineTimes::plan(toolpath, &cfg, start)
        })
    }

    /// Planned time of the whole program at 100 % (s).
    pub fn total(&mut self) -> f64 {
        self.table(OverridePct::default()).total()
    }

    /// Time left (s) at overrides `ov` once source line `last_done` has run.
    pub fn remaining(&mut self, last_done: Option<usize>, ov: OverridePct) -> f64 {
        self.table(ov).remaining_after(last_done)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gcode::{interpret, Dialect, Options};

    /// Rates high enough not to limit, 100 mm/s² on every axis, 15 blocks.
    fn cfg() -> PlannerConfig {
        PlannerConfig {
            max_rate: DVec3::splat(6000.0),
            acceleration: DVec3::splat(100.0),
            max_feed: 6000.0,
            junction_deviation: 0.01,
            blocks: 15,
            arc_tolerance: 0.002,
            spin_up_s: 2.0,
            max_rpm: 10000.0,
            tool_change_s: None,
            manual_tool_change_s: 30.0,
            feed_override: 1.0,
            rapid_override: 1.0,
        }
    }

    fn canon(text: &str) -> Toolpath {
        interpret(text, &Options::new(Dialect::Grbl))
            .unwrap()
            .toolpath
    }

    /// 100 mm at 3000 mm/min (50 mm/s), rest to rest at 100 mm/s²: 0.5 s up, 0.5 s down
    /// over 12.5 mm each, 75 mm at 50 mm/s = 1.5 s: 2.5 s.
    const LINE_S: f64 = 2.5;
    const PROGRAM: &str = "G21 G90 G94\nG1 X100 F3000\nG4 P1\n(back)\nG1 X0\n";

    #[test]
    fn each_line_ends_when_the_planner_says() {
        let t = LineTimes::plan(&canon(PROGRAM), &cfg(), Some(DVec3::ZERO));
        // The dwell stops the machine, so each line is a full trapezoid.
        assert!((t.total() - (2.0 * LINE_S + 1.0)).abs() < 1e-9, "{t:?}");
        assert_eq!(t.time_at_end_of(1), 0.0);
        assert!((t.time_at_end_of(2) - LINE_S).abs() < 1e-9);
        assert!((t.time_at_end_of(3) - (LINE_S + 1.0)).abs() < 1e-9);
        // The comment line takes no time: its end is the dwell's.
        assert_eq!(t.time_at_end_of(4), t.time_at_end_of(3));
        assert!((t.remaining_after(None) - t.total()).abs() < 1e-12);
        assert!((t.remaining_after(Some(3)) - LINE_S).abs() < 1e-9);
        assert_eq!(t.remaining_after(Some(5)), 0.0);
        assert_eq!(t.remaining_after(Some(99)), 0.0);
    }

    #[test]
    fn a_feed_override_replans_at_the_slower_speed() {
        let mut eta = StreamEta::with_config(canon(PROGRAM), cfg(), Some(DVec3::ZERO));
        let half = OverridePct {
            feed: 50,
            rapid: 100,
        };
        // At 25 mm/s: 0.25 s and 3.125 mm each end, 93.75 mm at 25 mm/s = 3.75 s: 4.25 s
        // per line — not twice 2.5 s, since the ramps get shorter too.
        let slow_line = 0.25 + 0.25 + 3.75;
        let left = eta.remaining(Some(2), half);
        assert!((left - (1.0 + slow_line)).abs() < 1e-9, "{left}");
        assert!((eta.total() - (2.0 * LINE_S + 1.0)).abs() < 1e-9);
        // A rapid override leaves feed moves alone.
        let rapid = OverridePct {
            feed: 100,
            rapid: 25,
        };
        assert!((eta.remaining(Some(2), rapid) - (1.0 + LINE_S)).abs() < 1e-9);
    }

    #[test]
    fn look_ahead_carries_speed_through_collinear_lines() {
        // Two collinear 50 mm lines plan as one 100 mm line: the first ends at speed.
        let t = LineTimes::plan(&canon("G1 X50 F3000\nG1 X100\n"), &cfg(), Some(DVec3::ZERO));
        assert!((t.total() - LINE_S).abs() < 1e-9, "{t:?}");
        // 0.5 s to 12.5 mm, then 37.5 mm at 50 mm/s.
        assert!((t.time_at_end_of(1) - (0.5 + 0.75)).abs() < 1e-9, "{t:?}");
    }
}
