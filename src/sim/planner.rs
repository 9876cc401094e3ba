//! The motion planner model: how long a program takes on a controller like Grbl.
//!
//! This is the one planner model of swarf. The cycle-time estimator uses it on a whole
//! program ([`estimate`]); the controller emulator drives it incrementally so that emulated
//! motion takes exactly the time the estimator predicts.
//!
//! # The model (Grbl 1.1's planner, in mm and seconds)
//!
//! - Every motion becomes straight *blocks*. Arcs and helices are cut into chords exactly
//!   as Grbl's `mc_arc` does: `floor(½·|sweep|·r / √(tol·(2r − tol)))` segments for the
//!   arc tolerance `tol` (Grbl's `$12`, 0.002 mm by default), the axis coordinate of a
//!   helix shared evenly, the last chord ending exactly on the target.
//! - A block's nominal speed is its feed (capped by `max_feed`) or, for a rapid, the
//!   fastest speed the axes allow; either way limited so that no axis exceeds its maximum
//!   rate: `min_i(max_rate_i / |u_i|)` over the unit direction `u`. Its acceleration is
//!   likewise `min_i(accel_i / |u_i|)`.
//! - At the junction between two blocks the speed is limited by junction deviation `δ`:
//!   with `cos θ = −u₁·u₂` and `sin(θ/2) = √((1 − cos θ)/2)`,
//!   `v² = a_j·δ·sin(θ/2) / (1 − sin(θ/2))`, where `a_j` is the acceleration limit along
//!   `u₂ − u₁`; a straight continuation is unlimited, a full reversal stops. The entry
//!   speed is also at most the nominal speed of both blocks.
//! - Look-ahead is limited to the planner buffer: at most `blocks` blocks are planned at
//!   once (Grbl: 16 in the ring, 15 usable), and the newest block always plans to stop at
//!   its end. The oldest block executes while the buffer is full; its exit speed is the
//!   one planned with the blocks in the buffer at that time (reverse pass from a stop at
//!   the newest block, forward pass from the oldest block's fixed entry speed).
//! - Each block runs a trapezoidal (or triangular) velocity profile: accelerate from the
//!   entry speed, cruise at the nominal speed, decelerate to the exit speed.
//! - Feed and rapid overrides ([`PlannerConfig::feed_override`], `rapid_override`) scale
//!   the nominal speeds as Grbl's `plan_compute_profile_nominal_speed` does (feeds capped
//!   at the rapid rate; jogs exempt from the feed override), and with them the junction
//!   entry limits. [`Planner::set_overrides`] changes them mid-run: the running block is
//!   split at that moment and the buffer re-planned from the current speed; a block that
//!   enters faster than its new nominal speed decelerates to it first.
//! - Dwells (`G4`), tool changes and spindle spin-up are *delays*: the machine comes to a
//!   stop before them (Grbl synchronises the buffer), waits, then starts from rest.
//!   A tool change takes `tool_change_s` (the machine's changer time, or
//!   [`PlannerConfig::manual_tool_change_s`] without a changer); switching the spindle on
//!   takes `spin_up_s`, a speed change while running takes `spin_up_s · |Δrpm| / max_rpm`.
//!
//! # Driving it incrementally (the emulator)
//!
//! ```
//! use swarf::machine::Machine;
//! use swarf::sim::planner::Planner;
//! use swarf::toolpath::Move;
//! use glam::DVec3;
//!
//! let machine = Machine::load("grbl-3018").unwrap();
//! let mut p = Planner::new(&machine);
//! p.set_position(DVec3::ZERO);
//! // Push moves as lines arrive; `tag` is yours (a line number, a sequence number).
//! p.push(&Move::Linear { to: DVec3::new(10.0, 0.0, 0.0), feed: 600.0 }, 1);
//! p.push(&Move::Linear { to: DVec3::new(10.0, 10.0, 0.0), feed: 600.0 }, 2);
//! assert!(p.free_blocks() > 0); // Grbl accepts lines while the buffer has room
//! // Real time: commit every block that is finished by t = 0.5 s ...
//! p.advance_to(0.5);
//! let where_now = p.position_at(0.5); // for status reports
//! // ... or run everything to a stop (end of program, G4 sync).
//! p.flush();
//! let done: Vec<_> = p.drain().collect();
//! assert_eq!(done.len(), 2);
//! assert_eq!(done[1].end, DVec3::new(10.0, 10.0, 0.0));
//! assert!(done[1].end_time > done[0].end_time);
//! # let _ = where_now;
//! ```
//!
//! Blocks leave the planner in order as [`ExecutedBlock`]s (start/end time and point,
//! entry/peak/exit speed, the caller's tag) through [`Planner::drain`]. Pushing when the
//! buffer is full ([`Planner::free_blocks`] is 0) first executes the oldest block, which is
//! what the estimator wants (a sender that keeps the buffer full); an emulator that models
//! a slow serial link should instead wait, calling [`Planner::advance_to`], until a block
//! frees, exactly as Grbl stops reading. When the buffer is empty the machine is idle;
//! [`Planner::push_at`] starts the new block no earlier than the given time.

use crate::machine::Machine;
use crate::toolpath::{expand_cycle, naive_move_time, ArcGeometry, Move, Toolpath};
use glam::DVec3;
use serde::Serialize;
use std::collections::VecDeque;

/// Grbl's default arc tolerance `$12` (mm).
pub const DEFAULT_ARC_TOLERANCE: f64 = 0.002;
/// Planner ring size used when the machine file says nothing (Grbl's 16).
pub const DEFAULT_PLANNER_BLOCKS: usize = 16;
/// Grbl's minimum feed rate (mm/min); slower feeds are raised to it.
pub const MINIMUM_FEED_RATE: f64 = 1.0;

/// The parameters of the planner model, in mm, mm/min (rates) and mm/s² (accelerations).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannerConfig {
    /// Per-axis maximum rates (mm/min).
    pub max_rate: DVec3,
    /// Per-axis accelerations (mm/s²).
    pub acceleration: DVec3,
    /// Highest programmed feed honoured (mm/min).
    pub max_feed: f64,
    /// Junction deviation (mm).
    pub junction_deviation: f64,
    /// Blocks planned at once (usable slots: Grbl's 15 of 16).
    pub blocks: usize,
    /// Chordal tolerance of arc segmentation (mm).
    pub arc_tolerance: f64,
    /// Spindle spin-up time from stop to full speed (s).
    pub spin_up_s: f64,
    /// Spindle top speed (rpm), scales spin-up for speed changes.
    pub max_rpm: f64,
    /// Time of an automatic tool change (s), if the machine has a changer.
    pub tool_change_s: Option<f64>,
    /// Time allowed for a manual tool change (s) when there is no changer.
    pub manual_tool_change_s: f64,
    /// Feed override as a fraction (1.0 = 100 %): scales the nominal speed of feed blocks.
    pub feed_override: f64,
    /// Rapid override as a fraction (1.0 = 100 %): scales the nominal speed of rapids.
    pub rapid_override: f64,
}

impl PlannerConfig {
    /// The model of `machine`: rates, accelerations, junction deviation, spindle and tool
    /// changer from the machine file; the planner size from `machine.serial` (usable
    /// blocks = ring size − 1, as in Grbl), else [`DEFAULT_PLANNER_BLOCKS`] − 1.
    pub fn from_machine(machine: &Machine) -> Self {
        let ring = machine
            .serial
            .map(|s| s.planner_blocks)
            .unwrap_or(DEFAULT_PLANNER_BLOCKS);
        PlannerConfig {
            max_rate: machine.max_rates(),
            acceleration: machine.accelerations(),
            max_feed: machine.max_feed,
            junction_deviation: machine.junction_deviation,
            blocks: ring.saturating_sub(1).max(1),
            arc_tolerance: DEFAULT_ARC_TOLERANCE,
            spin_up_s: machine.spindle.spin_up_s,
            max_rpm: machine.spindle.max_rpm,
            tool_change_s: machine.tool_changer.map(|t| t.change_time_s),
            manual_tool_change_s: 30.0,
            feed_override: 1.0,
            rapid_override: 1.0,
        }
    }
}

/// An override fraction as the planner uses it: finite and not negative, else 100 %.
fn sane_override(x: f64) -> f64 {
    if x.is_finite() && x >= 0.0 {
        x
    } else {
        1.0
    }
}

/// What a timeline entry is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum BlockKind {
    /// A G0 block (or the rapid part of a cycle).
    Rapid,
    /// A feed block (lines, arc chords, the feed part of a cycle).
    Feed,
    /// A G4 dwell.
    Dwell,
    /// A tool change.
    ToolChange,
    /// Waiting for the spindle to reach speed.
    SpindleSpinUp,
}

/// One block as executed: the timeline the machine follows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExecutedBlock {
    /// The caller's tag given to [`Planner::push`].
    pub tag: u64,
    pub kind: BlockKind,
    /// Start and end time (s since the planner was made).
    pub start_time: f64,
    pub end_time: f64,
    /// Start and end point (mm; equal for delays).
    pub start: DVec3,
    pub end: DVec3,
    /// Speeds (mm/s) at entry, of the cruise (the speed the first ramp reaches: the top of
    /// the profile, unless the block entered faster than its nominal speed after an
    /// override lowered it, in which case the first ramp decelerates to it) and at exit.
    pub entry_speed: f64,
    pub peak_speed: f64,
    pub exit_speed: f64,
    /// Acceleration used (mm/s²).
    pub acceleration: f64,
}

impl ExecutedBlock {
    /// Duration (s).
    pub fn duration(&self) -> f64 {
        self.end_time - self.start_time
    }
    /// Position at time `t` (clamped to the block), following the velocity profile.
    pub fn position_at(&self, t: f64) -> DVec3 {
        let len = self.start.distance(self.end);
        if len <= 0.0 {
            return self.end;
        }
        let s = self.profile(len).distance(t - self.start_time);
        self.start + (self.end - self.start) * (s / len).clamp(0.0, 1.0)
    }

    /// Speed along the path (mm/s) at time `t` (clamped to the block); 0 for delays.
    pub fn speed_at(&self, t: f64) -> f64 {
        let len = self.start.distance(self.end);
        if len <= 0.0 {
            return 0.0;
        }
        self.profile(len).speed(t - self.start_time)
    }

    fn profile(&self, len: f64) -> Phases {
        Phases::new(
            self.entry_speed,
            self.peak_speed,
            self.exit_speed,
            self.acceleration,
            len,
        )
    }
}

/// The whole-program estimate.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TimeEstimate {
    /// Planner-model time (s), everything included.
    pub time_s: f64,
    /// Length / feed plus rapids at the slowest axis rate plus dwells (s).
    pub naive_time_s: f64,
    /// Time in motion (s).
    pub motion_s: f64,
    /// Time in dwells (s).
    pub dwell_s: f64,
    /// Time in tool changes (s).
    pub tool_change_s: f64,
    /// Time waiting for the spindle (s).
    pub spindle_s: f64,
    /// Planner blocks executed (arcs count their chords).
    pub blocks: usize,
    /// Tool changes counted.
    pub tool_changes: usize,
    /// Planner time per section (s), in section order.
    pub section_time_s: Vec<f64>,
}

#[derive(Debug, Clone)]
struct Block {
    tag: u64,
    kind: BlockKind,
    start: DVec3,
    end: DVec3,
    length: f64,
    /// Programmed speed (mm/s): the feed, or for a rapid the axis-limited rapid rate.
    programmed: f64,
    /// Fastest speed the axes allow along the block (mm/s), Grbl's `rapid_rate`.
    rapid_rate: f64,
    /// Whether the feed override applies (not to jogs: Grbl's `PL_COND_FLAG_NO_FEED_OVERRIDE`).
    feed_override: bool,
    /// Nominal speed (mm/s) under the current overrides.
    nominal: f64,
    /// Acceleration (mm/s²).
    accel: f64,
    /// Junction speed limit² at the block's start (0 when it starts from rest).
    junction_sq: f64,
    max_entry_sq: f64,
    entry_sq: f64,
    /// Delay (s) for dwells, tool changes and spin-up; 0 for motion.
    delay: f64,
}

impl Block {
    fn is_delay(&self) -> bool {
        !matches!(self.kind, BlockKind::Rapid | BlockKind::Feed)
    }
}

/// The planner: a bounded look-ahead buffer of blocks and the executed timeline.
#[derive(Debug, Clone)]
pub struct Planner {
    cfg: PlannerConfig,
    blocks: VecDeque<Block>,
    /// End of the last pushed motion (where the next block starts).
    position: DVec3,
    /// Time at which the oldest block in the buffer starts (or the machine went idle).
    clock: f64,
    /// Unit vector and nominal speed of the last pushed motion block, for junctions;
    /// `None` after a stop.
    prev: Option<(DVec3, f64)>,
    spindle_rpm: f64,
    executed: VecDeque<ExecutedBlock>,
}

/// Largest scalar `v` such that `v·|u_i| ≤ limit_i` on every axis `u` moves along.
fn limit_by_axes(limit: DVec3, u: DVec3) -> f64 {
    let mut v = f64::INFINITY;
    for i in 0..3 {
        let c = u[i].abs();
        if c > 1e-12 {
            v = v.min(limit[i] / c);
        }
    }
    v
}

/// The phases of a velocity profile v0 → vp → v1 at acceleration `a` over `len`: a first
/// ramp to the cruise speed `vp` (up, or down when the block enters faster than `vp`), a
/// cruise, a final deceleration to `v1`.
#[derive(Debug, Clone, Copy)]
struct Phases {
    v0: f64,
    vp: f64,
    v1: f64,
    a: f64,
    len: f64,
    /// Duration and length of the first ramp.
    t1: f64,
    d1: f64,
    /// Duration and length of the cruise.
    t2: f64,
    d2: f64,
    /// Duration of the final deceleration.
    t3: f64,
}

impl Phases {
    fn new(v0: f64, vp: f64, v1: f64, a: f64, len: f64) -> Self {
        let t1 = (vp - v0).abs() / a;
        let d1 = 0.5 * (v0 + vp) * t1;
        let d3 = (0.5 * (vp + v1) * (vp - v1).max(0.0) / a).min(len - d1);
        let d2 = (len - d1 - d3).max(0.0);
        let t2 = if vp > 0.0 { d2 / vp } else { 0.0 };
        let t3 = (vp - v1).max(0.0) / a;
        Phases {
            v0,
            vp,
            v1,
            a,
            len,
            t1,
            d1,
            t2,
            d2,
            t3,
        }
    }

    /// Distance covered at time `tau` into the profile.
    fn distance(&self, tau: f64) -> f64 {
        let Phases { v0, vp, a, len, .. } = *self;
        if tau <= 0.0 {
            return 0.0;
        }
        if tau < self.t1 {
            return if v0 <= vp {
                v0 * tau + 0.5 * a * tau * tau
            } else {
                (v0 * tau - 0.5 * a * tau * tau).min(len)
            };
        }
        if tau < self.t1 + self.t2 {
            return self.d1 + vp * (tau - self.t1);
        }
        let t = tau - self.t1 - self.t2;
        if t >= self.t3 {
            return len;
        }
        (self.d1 + self.d2 + vp * t - 0.5 * a * t * t).min(len)
    }

    /// Speed at time `tau` into the profile.
    fn speed(&self, tau: f64) -> f64 {
        let Phases { v0, vp, v1, a, .. } = *self;
        if tau <= 0.0 {
            return v0;
        }
        if tau < self.t1 {
            return if v0 <= vp { v0 + a * tau } else { v0 - a * tau };
        }
        if tau < self.t1 + self.t2 {
            return vp;
        }
        let t = tau - self.t1 - self.t2;
        if t >= self.t3 {
            return v1;
        }
        (vp - a * t).max(v1)
    }

    /// The cruise speed of the profile's part up to `tau` (as [`ExecutedBlock::peak_speed`]).
    fn cruise_until(&self, tau: f64) -> f64 {
        if tau < self.t1 {
            self.speed(tau)
        } else {
            self.vp
        }
    }
}

/// A block's profile from entry speed `v0` towards the planned exit speed `v1`: its cruise
/// speed (see [`ExecutedBlock::peak_speed`]), duration and actual exit speed.
///
/// Entered at or below `nominal` the block accelerates, cruises and decelerates to `v1`
/// (a triangle when too short). Entered above it (an override lowered the nominal speed
/// mid-block) it decelerates to `nominal` at its acceleration first, as Grbl's stepper
/// does (`st_prep_buffer`, `RAMP_DECEL_OVERRIDE`). When `v1` is out of reach even
/// decelerating all along (Grbl's deceleration-only override case), the block decelerates
/// throughout and leaves faster than planned; the next block then starts at that speed
/// (Grbl's `PREP_FLAG_DECEL_OVERRIDE`).
fn trapezoid(v0: f64, v1: f64, nominal: f64, a: f64, len: f64) -> (f64, f64, f64) {
    if len <= 0.0 {
        return (v0.max(v1), 0.0, v1);
    }
    let reachable_sq = v0 * v0 - 2.0 * a * len;
    // Rounding in the planner passes leaves v1 out of reach by a few ulps of v0²: ignored.
    if reachable_sq > v1 * v1 + 1e-9 * v0 * v0 {
        let exit = reachable_sq.sqrt();
        return (v0, (v0 - exit) / a, exit);
    }
    if v0 > nominal {
        let vp = nominal.max(v1);
        let d1 = (v0 * v0 - vp * vp) / (2.0 * a);
        let d3 = (vp * vp - v1 * v1) / (2.0 * a);
        let cruise = (len - d1 - d3).max(0.0);
        let t = (v0 - vp) / a + cruise / vp + (vp - v1) / a;
        return (vp, t, v1);
    }
    let da = (nominal * nominal - v0 * v0) / (2.0 * a);
    let dd = (nominal * nominal - v1 * v1) / (2.0 * a);
    if da + dd <= len {
        let t = (nominal - v0) / a + (nominal - v1) / a + (len - da - dd) / nominal;
        (nominal, t, v1)
    } else {
        let vp = ((2.0 * a * len + v0 * v0 + v1 * v1) * 0.5)
            .sqrt()
            .max(v0)
            .max(v1);
        (vp, (vp - v0) / a + (vp - v1) / a, v1)
    }
}

impl Planner {
    /// A planner for `machine` (see [`PlannerConfig::from_machine`]), at the origin, time 0.
    pub fn new(machine: &Machine) -> Self {
        Self::with_config(PlannerConfig::from_machine(machine))
    }

    /// A planner with explicit parameters.
    pub fn with_config(mut cfg: PlannerConfig) -> Self {
        cfg.blocks = cfg.blocks.max(1);
        cfg.feed_override = sane_override(cfg.feed_override);
        cfg.rapid_override = sane_override(cfg.rapid_override);
        Planner {
            cfg,
            blocks: VecDeque::new(),
            position: DVec3::ZERO,
            clock: 0.0,
            prev: None,
            spindle_rpm: 0.0,
            executed: VecDeque::new(),
        }
    }

    /// The parameters in use.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// Sets where the machine is (for the next block's start). Does not move anything.
    pub fn set_position(&mut self, p: DVec3) {
        self.position = p;
        self.prev = None;
    }

    /// The end point of the last pushed motion.
    pub fn position(&self) -> DVec3 {
        self.position
    }

    /// Blocks currently planned.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// True when nothing is planned (the machine is idle once its clock has passed).
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// Free planner slots (Grbl's `Bf` first field).
    pub fn free_blocks(&self) -> usize {
        self.cfg.blocks.saturating_sub(self.blocks.len())
    }

    /// Time at which the oldest planned block starts; when the buffer is empty, the time
    /// the last block ended.
    pub fn clock(&self) -> f64 {
        self.clock
    }

    /// Time at which everything planned so far would end if nothing more came.
    pub fn finish_time(&self) -> f64 {
        let mut p = self.clone();
        p.flush();
        p.clock
    }

    /// Pushes one canon move (arcs become chords, cycles their expansion, state changes
    /// delays or nothing); blocks forced out by a full buffer go to the timeline.
    pub fn push(&mut self, mv: &Move, tag: u64) {
        match mv {
            Move::Rapid { to } => self.push_line(*to, None, tag),
            Move::Linear { to, feed } => self.push_line(*to, Some(*feed), tag),
            Move::Arc {
                to,
                center,
                plane,
                dir,
                extra_turns,
                feed,
            } => {
                let g = ArcGeometry::new(self.position, *to, *center, *plane, *dir, *extra_turns);
                let n = self.arc_segments(&g);
                for i in 1..n {
                    self.push_line(g.point_at(i as f64 / n as f64), Some(*feed), tag);
                }
                self.push_line(*to, Some(*feed), tag);
            }
            Move::Probe { to, feed, .. } => self.push_line(*to, Some(*feed), tag),
            Move::Cycle(c) => {
                let moves = expand_cycle(c, self.position);
                for m in &moves {
                    self.push(m, tag);
                }
            }
            Move::Dwell { seconds } => self.push_delay(BlockKind::Dwell, seconds.max(0.0), tag),
            Move::ToolChange { .. } => {
                let t = self
                    .cfg
                    .tool_change_s
                    .unwrap_or(self.cfg.manual_tool_change_s);
                self.push_delay(BlockKind::ToolChange, t, tag);
            }
            Move::Spindle { rpm, dir } => {
                let new = if dir.is_some() { rpm.max(0.0) } else { 0.0 };
                let old = self.spindle_rpm;
                self.spindle_rpm = new;
                if new > 0.0 {
                    let t = if old <= 0.0 {
                        self.cfg.spin_up_s
                    } else if self.cfg.max_rpm > 0.0 {
                        self.cfg.spin_up_s * ((new - old).abs() / self.cfg.max_rpm).min(1.0)
                    } else {
                        0.0
                    };
                    if t > 0.0 {
                        self.push_delay(BlockKind::SpindleSpinUp, t, tag);
                    }
                }
            }
            Move::Coolant(_) | Move::Stop { .. } | Move::Comment(_) => {}
        }
    }

    /// Like [`Planner::push`], but if the machine is idle (buffer empty) the new block
    /// starts no earlier than `now`: for real-time use.
    pub fn push_at(&mut self, mv: &Move, tag: u64, now: f64) {
        self.start_no_earlier_than(now);
        self.push(mv, tag);
    }

    /// Like [`Planner::push_at`] for a `$J=` jog to `to` at `feed` mm/min: Grbl's
    /// `jog_execute` plans it with `PL_COND_FLAG_NO_FEED_OVERRIDE`, so no override changes
    /// its speed (it is a feed move, so the rapid override does not either).
    pub fn push_jog_at(&mut self, to: DVec3, feed: f64, tag: u64, now: f64) {
        self.start_no_earlier_than(now);
        self.push_motion(to, Some(feed), tag, false);
    }

    /// When idle (buffer empty), the next block starts no earlier than `now`.
    fn start_no_earlier_than(&mut self, now: f64) {
        if self.blocks.is_empty() && now > self.clock {
            self.clock = now;
        }
    }

    /// Number of chords Grbl cuts an arc into.
    pub fn arc_segments(&self, g: &ArcGeometry) -> usize {
        let r = g.radius.max(g.end_radius);
        let tol = self.cfg.arc_tolerance;
        if !(r > 0.0 && tol > 0.0) {
            return 1;
        }
        let denom = (tol * (2.0 * r - tol)).max(1e-18).sqrt();
        ((0.5 * g.sweep.abs() * r / denom).floor() as usize).clamp(1, 10_000_000)
    }

    /// Pushes a straight move to `to` at `feed` mm/min (`None`: rapid).
    pub fn push_line(&mut self, to: DVec3, feed: Option<f64>, tag: u64) {
        self.push_motion(to, feed, tag, true);
    }

    /// [`Planner::push_line`], the feed override applying or not (`feed_override`).
    fn push_motion(&mut self, to: DVec3, feed: Option<f64>, tag: u64, feed_override: bool) {
        let start = self.position;
        let d = to - start;
        let length = d.length();
        self.position = to;
        if length.is_nan() || length <= 1e-9 || !length.is_finite() {
            return;
        }
        let u = d / length;
        let rapid_rate = limit_by_axes(self.cfg.max_rate / 60.0, u);
        let (kind, programmed) = match feed {
            None => (BlockKind::Rapid, rapid_rate),
            Some(f) => {
                let f = f.clamp(MINIMUM_FEED_RATE, self.cfg.max_feed.max(MINIMUM_FEED_RATE));
                (BlockKind::Feed, f / 60.0)
            }
        };
        let nominal = self.nominal_speed(kind, programmed, rapid_rate, feed_override);
        let accel = limit_by_axes(self.cfg.acceleration, u);
        let (junction_sq, max_entry_sq) = match self.prev {
            Some((pu, pn)) if !self.blocks.is_empty() => {
                let junction = self.junction_speed_sq(pu, u);
                (junction, junction.min(nominal * nominal).min(pn * pn))
            }
            _ => (0.0, 0.0),
        };
        self.prev = Some((u, nominal));
        self.enqueue(Block {
            tag,
            kind,
            start,
            end: to,
            length,
            programmed,
            rapid_rate,
            feed_override,
            nominal,
            accel,
            junction_sq,
            max_entry_sq,
            entry_sq: 0.0,
            delay: 0.0,
        });
    }

    /// A block's nominal speed under the current overrides, as Grbl's
    /// `plan_compute_profile_nominal_speed`: a rapid runs at its rapid rate × the rapid
    /// override; a feed at its feed × the feed override (unless `feed_override` is false),
    /// never above the rapid rate; and never below [`MINIMUM_FEED_RATE`].
    fn nominal_speed(
        &self,
        kind: BlockKind,
        programmed: f64,
        rapid_rate: f64,
        feed_override: bool,
    ) -> f64 {
        let v = match kind {
            BlockKind::Rapid => programmed * self.cfg.rapid_override,
            _ if feed_override => (programmed * self.cfg.feed_override).min(rapid_rate),
            _ => programmed.min(rapid_rate),
        };
        v.max(MINIMUM_FEED_RATE / 60.0)
    }

    /// Changes the feed and rapid overrides (fractions, 1.0 = 100 %) at time `now`.
    ///
    /// As Grbl does on an override change (`plan_update_velocity_profile_parameters`, then
    /// `plan_cycle_reinitialize`): blocks that end by `now` are executed first; the block
    /// running at `now` is split there, its part already run going to the timeline (ending
    /// at `now`, position and speed continuous) and its rest starting at the current speed
    /// (Grbl's `st_update_plan_block_parameters`); then every block in the buffer gets its
    /// nominal speed and junction entry limit recomputed, and the plan is redone from the
    /// running block. Blocks already in the timeline are not touched. Values that are not
    /// finite or negative count as 100 %; Grbl's own ranges (feed 10–200 %, rapid 25, 50,
    /// 100 %) are the caller's to enforce.
    pub fn set_overrides(&mut self, now: f64, feed: f64, rapid: f64) {
        self.advance_to(now);
        self.split_front_at(now);
        self.cfg.feed_override = sane_override(feed);
        self.cfg.rapid_override = sane_override(rapid);
        let mut prev_nominal = f64::INFINITY;
        for i in 0..self.blocks.len() {
            let b = &self.blocks[i];
            if b.is_delay() {
                continue;
            }
            let nominal = self.nominal_speed(b.kind, b.programmed, b.rapid_rate, b.feed_override);
            let b = &mut self.blocks[i];
            b.nominal = nominal;
            b.max_entry_sq = b
                .junction_sq
                .min(nominal * nominal)
                .min(prev_nominal * prev_nominal);
            prev_nominal = nominal;
        }
        if let (Some((u, _)), Some(last)) = (self.prev, self.blocks.back()) {
            self.prev = Some((u, last.nominal));
        }
    }

    /// Feed hold at `now` (Grbl's `st_update_plan_block_parameters` with
    /// `STEP_CONTROL_EXECUTE_HOLD`): from the speed it has now the tool decelerates at once,
    /// at each block's acceleration along the path, and comes to rest as soon as it can;
    /// the rest of the path stays in the buffer and starts from rest. Returns the time the
    /// motion stops and the tag of the block split at the stop point, if one was.
    pub fn hold(&mut self, now: f64) -> (f64, Option<u64>) {
        self.advance_to(now);
        self.split_front_at(now);
        let Some(front) = self.blocks.front() else {
            return (now.max(self.clock), None);
        };
        if front.is_delay() {
            return (now.max(self.clock), None);
        }
        let mut v_sq = front.entry_sq;
        let mut split = None;
        for i in 0..self.blocks.len() {
            let b = &self.blocks[i];
            if b.is_delay() {
                break;
            }
            let need = v_sq / (2.0 * b.accel);
            if need < b.length - 1e-9 {
                // Stop inside this block: split it there, the rest starts from rest.
                let mut rest = b.clone();
                let u = (b.end - b.start) / b.length;
                let stop = b.start + u * need;
                rest.start = stop;
                rest.length = b.length - need;
                rest.junction_sq = 0.0;
                rest.max_entry_sq = 0.0;
                rest.entry_sq = 0.0;
                let first = &mut self.blocks[i];
                first.end = stop;
                first.length = need;
                split = Some(first.tag);
                self.blocks.insert(i + 1, rest);
                // Everything up to the stop is planned to end at rest there.
                let mut p = self.clone();
                p.executed.clear();
                for _ in 0..=i {
                    p.commit_front();
                }
                return (p.clock, split);
            }
            v_sq = (v_sq - 2.0 * b.accel * b.length).max(0.0);
        }
        // The plan already ends at rest before any delay: the hold completes with it.
        let mut p = self.clone();
        p.executed.clear();
        while p.blocks.front().is_some_and(|b| !b.is_delay()) {
            p.commit_front();
        }
        (p.clock, split)
    }

    /// Splits the block running at `now` (if a motion block is): the part already run goes
    /// to the timeline, the rest stays first in the buffer with the speed at `now` as its
    /// fixed entry speed.
    fn split_front_at(&mut self, now: f64) {
        if now <= self.clock {
            return;
        }
        let Some((exit_sq, dt, peak)) = self.front_profile() else {
            return;
        };
        let tau = now - self.clock;
        let b = self.blocks.front().expect("front exists");
        if b.is_delay() || tau >= dt {
            return;
        }
        let profile = Phases::new(b.entry_sq.sqrt(), peak, exit_sq.sqrt(), b.accel, b.length);
        let s = profile.distance(tau);
        let v = profile.speed(tau);
        let here = b.start + (b.end - b.start) * (s / b.length).clamp(0.0, 1.0);
        let rest = here.distance(b.end);
        if rest <= 0.0 {
            return;
        }
        self.executed.push_back(ExecutedBlock {
            tag: b.tag,
            kind: b.kind,
            start_time: self.clock,
            end_time: now,
            start: b.start,
            end: here,
            entry_speed: profile.v0,
            peak_speed: profile.cruise_until(tau),
            exit_speed: v,
            acceleration: b.accel,
        });
        let b = self.blocks.front_mut().expect("front exists");
        b.start = here;
        b.length = rest;
        b.entry_sq = v * v;
        self.clock = now;
    }

    fn junction_speed_sq(&self, prev_u: DVec3, u: DVec3) -> f64 {
        let cos_theta = -prev_u.dot(u);
        if cos_theta > 0.999_999 {
            return 0.0; // reversal
        }
        if cos_theta < -0.999_999 {
            return f64::INFINITY; // straight on
        }
        let ju = (u - prev_u).normalize_or_zero();
        let ja = limit_by_axes(self.cfg.acceleration, ju);
        let sin_half = (0.5 * (1.0 - cos_theta)).sqrt();
        (ja * self.cfg.junction_deviation * sin_half / (1.0 - sin_half)).max(0.0)
    }

    fn push_delay(&mut self, kind: BlockKind, seconds: f64, tag: u64) {
        self.prev = None;
        self.enqueue(Block {
            tag,
            kind,
            start: self.position,
            end: self.position,
            length: 0.0,
            programmed: 0.0,
            rapid_rate: 0.0,
            feed_override: false,
            nominal: 0.0,
            accel: 1.0,
            junction_sq: 0.0,
            max_entry_sq: 0.0,
            entry_sq: 0.0,
            delay: seconds,
        });
    }

    fn enqueue(&mut self, b: Block) {
        while self.blocks.len() >= self.cfg.blocks {
            self.commit_front();
        }
        self.blocks.push_back(b);
    }

    /// Reverse pass from a stop at the newest block, forward pass from the oldest block's
    /// fixed entry speed.
    fn recalculate(&mut self) {
        let n = self.blocks.len();
        if n == 0 {
            return;
        }
        let mut next_entry_sq = 0.0;
        for i in (1..n).rev() {
            let b = &mut self.blocks[i];
            b.entry_sq = b.max_entry_sq.min(next_entry_sq + 2.0 * b.accel * b.length);
            next_entry_sq = b.entry_sq;
        }
        for i in 1..n {
            let (p_entry, p_acc, p_len) = {
                let p = &self.blocks[i - 1];
                (p.entry_sq, p.accel, p.length)
            };
            let b = &mut self.blocks[i];
            if b.is_delay() {
                b.entry_sq = 0.0;
            } else {
                b.entry_sq = b.entry_sq.min(p_entry + 2.0 * p_acc * p_len);
            }
        }
    }

    /// The oldest block's (exit speed², duration, peak speed) under the current plan; the
    /// exit speed is the planned one unless the block cannot slow down to it (see
    /// [`trapezoid`]).
    fn front_profile(&mut self) -> Option<(f64, f64, f64)> {
        self.recalculate();
        let b = self.blocks.front()?;
        let exit_sq = self.blocks.get(1).map(|n| n.entry_sq).unwrap_or(0.0);
        if b.is_delay() {
            return Some((0.0, b.delay, 0.0));
        }
        let (peak, dt, exit) = trapezoid(
            b.entry_sq.sqrt(),
            exit_sq.sqrt(),
            b.nominal,
            b.accel,
            b.length,
        );
        let exit_sq = if exit > exit_sq.sqrt() {
            exit * exit
        } else {
            exit_sq
        };
        Some((exit_sq, dt, peak))
    }

    /// The oldest block as it runs from the clock under the current plan.
    fn front_executed(&self, exit_sq: f64, dt: f64, peak: f64) -> Option<ExecutedBlock> {
        let b = self.blocks.front()?;
        Some(ExecutedBlock {
            tag: b.tag,
            kind: b.kind,
            start_time: self.clock,
            end_time: self.clock + dt,
            start: b.start,
            end: b.end,
            entry_speed: b.entry_sq.sqrt(),
            peak_speed: peak,
            exit_speed: exit_sq.sqrt(),
            acceleration: b.accel,
        })
    }

    fn commit_front(&mut self) {
        let Some((exit_sq, dt, peak)) = self.front_profile() else {
            return;
        };
        let done = self
            .front_executed(exit_sq, dt, peak)
            .expect("front exists");
        self.blocks.pop_front();
        self.clock = done.end_time;
        self.executed.push_back(done);
        if let Some(n) = self.blocks.front_mut() {
            n.entry_sq = exit_sq; // fixed from now on
        }
    }

    /// Executes every planned block, the last one ending at rest.
    pub fn flush(&mut self) {
        while !self.blocks.is_empty() {
            self.commit_front();
        }
        self.prev = None;
    }

    /// Executes the blocks that, under the current plan, end by time `t`.
    pub fn advance_to(&mut self, t: f64) {
        while let Some((_, dt, _)) = self.front_profile() {
            if self.clock + dt > t {
                break;
            }
            self.commit_front();
        }
        if self.blocks.is_empty() {
            self.prev = None;
        }
    }

    /// Blocks Grbl's `Bf:` still counts at `t` while the machine runs: its stepper prepares
    /// each block ahead of execution into a small segment buffer (`stepper.c`,
    /// `st_prep_buffer`: segments of at most `segment_s` seconds, each ending at its
    /// block's end, `segments` of them at most), and `plan_discard_current_block` drops a
    /// block from the planner once all its segments are prepared, not once they have run.
    /// So the blocks counted here are the planned ones minus those whose remaining motion
    /// fits the segment buffer; up to `segments` blocks more may still be moving. A dwell
    /// or stop ends the look-ahead (Grbl runs no segment past one).
    pub fn unprepared_at(&self, t: f64, segments: usize, segment_s: f64) -> usize {
        let mut p = self.clone();
        p.executed.clear();
        let mut budget = segments;
        while let Some((_, dt, _)) = p.front_profile() {
            let end = p.clock + dt;
            if end > t {
                if p.blocks.front().is_some_and(Block::is_delay) || budget == 0 {
                    break;
                }
                let left = end - p.clock.max(t);
                let needed = ((left / segment_s.max(1e-6)).ceil() as usize).max(1);
                if needed > budget {
                    break;
                }
                budget -= needed;
            }
            p.commit_front();
        }
        p.blocks.len()
    }

    /// Where the tool is at time `t` under the current plan (the executing block is
    /// interpolated along its profile; past the plan, the last point).
    pub fn position_at(&self, t: f64) -> DVec3 {
        match self.block_at(t) {
            Some(b) => b.position_at(t),
            None => self.position,
        }
    }

    /// The tool's speed along the path (mm/s) at time `t` under the current plan (0 past
    /// the plan and in delays).
    pub fn speed_at(&self, t: f64) -> f64 {
        self.block_at(t).map_or(0.0, |b| b.speed_at(t))
    }

    /// The planned block running at `t` (or the next to run), as it would execute.
    fn block_at(&self, t: f64) -> Option<ExecutedBlock> {
        let mut p = self.clone();
        p.executed.clear();
        loop {
            let (exit_sq, dt, peak) = p.front_profile()?;
            if p.clock + dt > t {
                return p.front_executed(exit_sq, dt, peak);
            }
            p.commit_front();
        }
    }

    /// Takes the executed blocks, oldest first.
    pub fn drain(&mut self) -> impl Iterator<Item = ExecutedBlock> + '_ {
        self.executed.drain(..)
    }
}

/// Estimates the run time of `toolpath` on `machine`, starting at the first motion target
/// (see [`estimate_with`]).
pub fn estimate(toolpath: &Toolpath, machine: &Machine) -> TimeEstimate {
    estimate_with(toolpath, &PlannerConfig::from_machine(machine), None)
}

/// Plans `toolpath` with `cfg` from `start`, each move tagged `tag(section, index)`, and
/// hands every executed block to `on_block` in order; returns the planner's clock at the
/// end (the program's time, s).
pub fn plan_blocks(
    toolpath: &Toolpath,
    cfg: &PlannerConfig,
    start: DVec3,
    tag: impl Fn(usize, usize) -> u64,
    mut on_block: impl FnMut(ExecutedBlock),
) -> f64 {
    let mut p = Planner::with_config(cfg.clone());
    p.set_position(start);
    for (si, s) in toolpath.sections.iter().enumerate() {
        for (i, m) in s.moves.iter().enumerate() {
            p.push(m, tag(si, i));
            p.drain().for_each(&mut on_block);
        }
    }
    p.flush();
    p.drain().for_each(&mut on_block);
    p.clock()
}

impl TimeEstimate {
    /// Counts one executed block, tagged with its section.
    fn account(&mut self, b: &ExecutedBlock) {
        let dt = b.duration();
        match b.kind {
            BlockKind::Rapid | BlockKind::Feed => {
                self.motion_s += dt;
                self.blocks += 1;
            }
            BlockKind::Dwell => self.dwell_s += dt,
            BlockKind::ToolChange => {
                self.tool_change_s += dt;
                self.tool_changes += 1;
            }
            BlockKind::SpindleSpinUp => self.spindle_s += dt,
        }
        if let Some(s) = self.section_time_s.get_mut(b.tag as usize) {
            *s += dt;
        }
    }
}

/// The time estimate of canon fed move by move (a program streamed from a file), equal to
/// [`estimate_with`] of the same moves; sections are counted as the G-code interpreter
/// splits them, a new one at each tool change.
#[derive(Debug, Clone)]
pub struct Estimator {
    planner: Planner,
    est: TimeEstimate,
    rapid_rate: f64,
    position: DVec3,
    section_moves: usize,
}

impl Estimator {
    /// An estimator with `cfg`, the tool at `start`.
    pub fn new(cfg: &PlannerConfig, start: DVec3) -> Self {
        let mut planner = Planner::with_config(cfg.clone());
        planner.set_position(start);
        Estimator {
            planner,
            est: TimeEstimate {
                section_time_s: vec![0.0],
                ..Default::default()
            },
            rapid_rate: cfg.max_rate.x.min(cfg.max_rate.y).min(cfg.max_rate.z),
            position: start,
            section_moves: 0,
        }
    }

    /// Plans the next move.
    pub fn push(&mut self, mv: &Move) {
        if matches!(mv, Move::ToolChange { .. }) && self.section_moves > 0 {
            self.est.section_time_s.push(0.0);
            self.section_moves = 0;
        }
        self.section_moves += 1;
        self.est.naive_time_s += naive_move_time(self.position, mv, self.rapid_rate);
        if let Some(t) = mv.target() {
            self.position = t;
        }
        let tag = self.est.section_time_s.len() as u64 - 1;
        self.planner.push(mv, tag);
        for b in self.planner.drain() {
            self.est.account(&b);
        }
    }

    /// The estimate of everything pushed.
    pub fn finish(mut self) -> TimeEstimate {
        self.planner.flush();
        for b in self.planner.drain() {
            self.est.account(&b);
        }
        self.est.time_s = self.planner.clock();
        self.est
    }
}

/// Estimates the run time with explicit planner parameters, from `start` (`None`: the
/// first motion target). The naive time uses the slowest axis rate for rapids.
pub fn estimate_with(
    toolpath: &Toolpath,
    cfg: &PlannerConfig,
    start: Option<DVec3>,
) -> TimeEstimate {
    let start = start
        .or_else(|| toolpath.first_position())
        .unwrap_or(DVec3::ZERO);
    let mut est = TimeEstimate {
        section_time_s: vec![0.0; toolpath.sections.len()],
        ..Default::default()
    };
    est.time_s = plan_blocks(
        toolpath,
        cfg,
        start,
        |section, _| section as u64,
        |b| est.account(&b),
    );
    let rapid = cfg.max_rate.x.min(cfg.max_rate.y).min(cfg.max_rate.z);
    est.naive_time_s = toolpath.naive_time(Some(start), rapid);
    est
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toolpath::{ArcDir, Plane, Section};

    fn cfg() -> PlannerConfig {
        PlannerConfig {
            max_rate: DVec3::new(6000.0, 6000.0, 6000.0),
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

    fn program(moves: Vec<Move>) -> Toolpath {
        let mut s = Section::new("t");
        s.moves = moves;
        Toolpath {
            name: "t".into(),
            sections: vec![s],
        }
    }

    #[test]
    fn single_line_trapezoid_matches_closed_form() {
        // 100 mm at 3000 mm/min = 50 mm/s, a = 100: accel 0.5 s over 12.5 mm each end.
        let tp = program(vec![Move::Linear {
            to: DVec3::new(100.0, 0.0, 0.0),
            feed: 3000.0,
        }]);
        let e = estimate_with(&tp, &cfg(), Some(DVec3::ZERO));
        let expect = 0.5 + 0.5 + 75.0 / 50.0;
        assert!((e.time_s - expect).abs() < 1e-9, "{}", e.time_s);
        assert!((e.naive_time_s - 2.0).abs() < 1e-9);
    }

    #[test]
    fn bf_leaves_out_blocks_whose_segments_are_all_prepared() {
        // stepper.c: a block leaves the planner once the segment buffer (5 segments of at
        // most 10 ms, each ending at its block's end) holds the rest of it.
        // Reversals stop at each junction: 4 mm triangles of 0.4 s (a = 100).
        let mut p = Planner::with_config(cfg());
        for (i, x) in [4.0, 0.0, 4.0].into_iter().enumerate() {
            let to = DVec3::new(x, 0.0, 0.0);
            p.push(&Move::Linear { to, feed: 3000.0 }, i as u64);
        }
        assert_eq!(p.unprepared_at(0.0, 5, 0.01), 3);
        // 2 ms left of the first: one segment holds it, the second needs 40.
        assert_eq!(p.unprepared_at(0.398, 5, 0.01), 2);
        assert_eq!(p.unprepared_at(0.799, 5, 0.01), 1);
        assert_eq!(p.unprepared_at(1.1955, 5, 0.01), 0);
        // Moves of 0.002 mm take 2·√(0.002/100) = 8.9 ms: one segment each, so five of
        // eight are prepared (and gone from Bf) before any has run.
        let mut p = Planner::with_config(cfg());
        for i in 0..8 {
            let x = if i % 2 == 0 { 0.002 } else { 0.0 };
            let to = DVec3::new(x, 0.0, 0.0);
            p.push(&Move::Linear { to, feed: 3000.0 }, i);
        }
        assert_eq!(p.len(), 8);
        assert_eq!(p.unprepared_at(0.0, 5, 0.01), 3);
        assert_eq!(p.unprepared_at(0.0, 2, 0.01), 6);
    }

    #[test]
    fn short_line_is_a_triangle() {
        // 4 mm, a = 100, from rest to rest: peak sqrt(a·L) = 20 mm/s, t = 2·0.2 s.
        let tp = program(vec![Move::Linear {
            to: DVec3::new(4.0, 0.0, 0.0),
            feed: 3000.0,
        }]);
        let e = estimate_with(&tp, &cfg(), Some(DVec3::ZERO));
        assert!((e.time_s - 0.4).abs() < 1e-9, "{}", e.time_s);
    }

    #[test]
    fn collinear_split_equals_one_line_when_lookahead_suffices() {
        let one = program(vec![Move::Linear {
            to: DVec3::new(100.0, 0.0, 0.0),
            feed: 3000.0,
        }]);
        let ten = program(
            (1..=10)
                .map(|i| Move::Linear {
                    to: DVec3::new(10.0 * i as f64, 0.0, 0.0),
                    feed: 3000.0,
                })
                .collect(),
        );
        let a = estimate_with(&one, &cfg(), Some(DVec3::ZERO)).time_s;
        let b = estimate_with(&ten, &cfg(), Some(DVec3::ZERO)).time_s;
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }

    #[test]
    fn small_buffer_slows_many_short_moves() {
        // 1000 collinear 0.1 mm moves: with 15 blocks of look-ahead the machine may only go
        // as fast as it can stop within 1.5 mm: v = sqrt(2·a·1.5) ≈ 17.3 mm/s < 50.
        let tp = program(
            (1..=1000)
                .map(|i| Move::Linear {
                    to: DVec3::new(0.1 * i as f64, 0.0, 0.0),
                    feed: 3000.0,
                })
                .collect(),
        );
        let e = estimate_with(&tp, &cfg(), Some(DVec3::ZERO));
        let vmax = (2.0 * 100.0 * 1.5f64).sqrt();
        assert!(e.time_s > 100.0 / vmax * 0.95, "{}", e.time_s);
        let mut big = cfg();
        big.blocks = 2000;
        let f = estimate_with(&tp, &big, Some(DVec3::ZERO));
        assert!((f.time_s - 2.5).abs() < 1e-6, "{}", f.time_s);
    }

    #[test]
    fn right_angle_corner_uses_junction_deviation() {
        let tp = program(vec![
            Move::Linear {
                to: DVec3::new(100.0, 0.0, 0.0),
                feed: 3000.0,
            },
            Move::Linear {
                to: DVec3::new(100.0, 100.0, 0.0),
                feed: 3000.0,
            },
        ]);
        let mut p = Planner::with_config(cfg());
        for (i, m) in tp.sections[0].moves.iter().enumerate() {
            p.push(m, i as u64);
        }
        p.flush();
        let b: Vec<_> = p.drain().collect();
        // 90°: sin(θ/2) = √½; junction acceleration along (−1, 1)/√2 is 100·√2.
        let s = 0.5f64.sqrt();
        let v = (100.0 * 2f64.sqrt() * 0.01 * s / (1.0 - s)).sqrt();
        assert!((b[0].exit_speed - v).abs() < 1e-9, "{}", b[0].exit_speed);
        assert!((b[1].entry_speed - v).abs() < 1e-9);
        assert_eq!(b[1].start, b[0].end);
        assert!((b[1].start_time - b[0].end_time).abs() < 1e-12);
    }

    #[test]
    fn reversal_stops() {
        let tp = program(vec![
            Move::Linear {
                to: DVec3::new(10.0, 0.0, 0.0),
                feed: 3000.0,
            },
            Move::Linear {
                to: DVec3::ZERO,
                feed: 3000.0,
            },
        ]);
        let e = estimate_with(&tp, &cfg(), Some(DVec3::ZERO));
        // Two separate rest-to-rest 10 mm triangles: peak √(a·L), time 2·peak/a each.
        let one = 2.0 * (100.0f64 * 10.0).sqrt() / 100.0;
        assert!((e.time_s - 2.0 * one).abs() < 1e-9, "{}", e.time_s);
    }

    #[test]
    fn rapid_uses_axis_limits() {
        let mut c = cfg();
        c.max_rate = DVec3::new(6000.0, 3000.0, 600.0);
        c.acceleration = DVec3::splat(1e9);
        let tp = program(vec![Move::Rapid {
            to: DVec3::new(100.0, 100.0, 0.0),
        }]);
        let e = estimate_with(&tp, &c, Some(DVec3::ZERO));
        // Y limits: 50 mm/s along Y, so 100·√2 mm at 50·√2 mm/s = 2 s.
        assert!((e.time_s - 2.0).abs() < 1e-3, "{}", e.time_s);
    }

    #[test]
    fn delays_add_up() {
        let tp = program(vec![
            Move::ToolChange { number: 1 },
            Move::Spindle {
                rpm: 5000.0,
                dir: Some(crate::toolpath::SpindleDir::Cw),
            },
            Move::Dwell { seconds: 1.5 },
            Move::Spindle {
                rpm: 10000.0,
                dir: Some(crate::toolpath::SpindleDir::Cw),
            },
        ]);
        let e = estimate_with(&tp, &cfg(), Some(DVec3::ZERO));
        assert!((e.time_s - (30.0 + 2.0 + 1.5 + 1.0)).abs() < 1e-9);
        assert_eq!(e.tool_changes, 1);
        assert!((e.spindle_s - 3.0).abs() < 1e-12);
    }

    #[test]
    fn arcs_are_segmented_like_grbl() {
        let p = Planner::with_config(cfg());
        let g = ArcGeometry::new(
            DVec3::new(10.0, 0.0, 0.0),
            DVec3::new(10.0, 0.0, 0.0),
            DVec3::ZERO,
            Plane::XY,
            ArcDir::Ccw,
            0,
        );
        // floor(0.5·2π·10 / √(0.002·19.998)) = floor(31.4159 / 0.19999) = 157.
        assert_eq!(p.arc_segments(&g), 157);
        let tp = program(vec![Move::Arc {
            to: DVec3::new(10.0, 0.0, -1.0),
            center: DVec3::ZERO,
            plane: Plane::XY,
            dir: ArcDir::Ccw,
            extra_turns: 0,
            feed: 600.0,
        }]);
        let e = estimate_with(&tp, &cfg(), Some(DVec3::new(10.0, 0.0, 0.0)));
        assert_eq!(e.blocks, 157);
        // Chords are short and the angle small, so it runs near feed: 62.84 mm at 10 mm/s.
        assert!(
            e.time_s > std::f64::consts::TAU && e.time_s < 6.6,
            "{}",
            e.time_s
        );
    }

    #[test]
    fn realtime_advance_matches_flush_timeline() {
        let moves: Vec<Move> = (0..40)
            .map(|i| Move::Linear {
                to: DVec3::new(
                    (i as f64 * 0.7).sin() * 20.0,
                    (i as f64 * 0.3).cos() * 20.0,
                    0.0,
                ),
                feed: 2000.0,
            })
            .collect();
        let mut a = Planner::with_config(cfg());
        let mut b = Planner::with_config(cfg());
        for (i, m) in moves.iter().enumerate() {
            a.push(m, i as u64);
            b.push(m, i as u64);
        }
        a.flush();
        let ta = a.clock();
        let mut t = 0.0;
        while !b.is_empty() {
            t += 0.05;
            let p = b.position_at(t);
            assert!(p.is_finite());
            b.advance_to(t);
        }
        assert!((b.clock() - ta).abs() < 1e-9);
        let ea: Vec<_> = a.drain().collect();
        let eb: Vec<_> = b.drain().collect();
        assert_eq!(ea.len(), eb.len());
        for (x, y) in ea.iter().zip(&eb) {
            assert!((x.end_time - y.end_time).abs() < 1e-9);
            assert!(x.position_at(x.end_time).distance(x.end) < 1e-9);
            let mid = 0.5 * (x.start_time + x.end_time);
            let pm = x.position_at(mid);
            assert!(pm.distance(x.start) + pm.distance(x.end) <= x.start.distance(x.end) + 1e-9);
        }
    }

    fn with_overrides(feed: f64, rapid: f64) -> PlannerConfig {
        PlannerConfig {
            feed_override: feed,
            rapid_override: rapid,
            ..cfg()
        }
    }

    fn line(x: f64, y: f64, feed: f64) -> Move {
        Move::Linear {
            to: DVec3::new(x, y, 0.0),
            feed,
        }
    }

    fn rapid(x: f64, y: f64) -> Move {
        Move::Rapid {
            to: DVec3::new(x, y, 0.0),
        }
    }

    fn time(moves: Vec<Move>, c: &PlannerConfig) -> f64 {
        estimate_with(&program(moves), c, Some(DVec3::ZERO)).time_s
    }

    fn run(moves: &[Move], c: PlannerConfig) -> Planner {
        let mut p = Planner::with_config(c);
        for (i, m) in moves.iter().enumerate() {
            p.push(m, i as u64);
        }
        p
    }

    #[test]
    fn feed_override_half_gives_trapezoid_at_half_cruise() {
        // Grbl plan_compute_profile_nominal_speed: nominal = programmed × f_override.
        // 100 mm at 3000 mm/min × 50 % = 25 mm/s, a = 100: ramps of 0.25 s over 3.125 mm.
        let t = time(vec![line(100.0, 0.0, 3000.0)], &with_overrides(0.5, 1.0));
        let expect = 0.25 + 0.25 + (100.0 - 6.25) / 25.0;
        assert!((t - expect).abs() < 1e-9, "{t} vs {expect}");
    }

    #[test]
    fn feed_override_leaves_rapids_alone() {
        // Grbl: a PL_COND_FLAG_RAPID_MOTION block takes r_override, never f_override.
        // 200 mm at 100 mm/s, a = 100: ramps of 1 s over 50 mm, 1 s of cruise.
        let moves = vec![rapid(200.0, 0.0)];
        for f in [0.1, 0.5, 2.0] {
            let t = time(moves.clone(), &with_overrides(f, 1.0));
            assert!((t - 3.0).abs() < 1e-9, "{f}: {t}");
        }
    }

    #[test]
    fn rapid_override_scales_rapids_only() {
        // Grbl: rapid nominal = rapid_rate × r_override (25 %, 50 %, 100 %).
        let rapids = vec![rapid(200.0, 0.0)];
        let half = time(rapids.clone(), &with_overrides(1.0, 0.5));
        assert!((half - (0.5 + 0.5 + 175.0 / 50.0)).abs() < 1e-9, "{half}");
        let quarter = time(rapids, &with_overrides(1.0, 0.25));
        assert!(
            (quarter - (0.25 + 0.25 + 193.75 / 25.0)).abs() < 1e-9,
            "{quarter}"
        );
        let feed = vec![line(100.0, 0.0, 3000.0)];
        let a = time(feed.clone(), &cfg());
        let b = time(feed, &with_overrides(1.0, 0.25));
        assert_eq!(a, b);
    }

    #[test]
    fn overridden_feed_is_clamped_like_grbl() {
        // plan_compute_profile_nominal_speed: never above the block's rapid rate, never
        // below MINIMUM_FEED_RATE.
        let fast = run(&[line(100.0, 0.0, 5000.0)], with_overrides(2.0, 1.0));
        let slow = run(&[line(1.0, 0.0, 60.0)], with_overrides(0.001, 1.0));
        for (mut p, v) in [(fast, 100.0), (slow, MINIMUM_FEED_RATE / 60.0)] {
            p.flush();
            let b: Vec<_> = p.drain().collect();
            assert!((b[0].peak_speed - v).abs() < 1e-12, "{}", b[0].peak_speed);
        }
    }

    #[test]
    fn junction_entry_uses_overridden_nominal_speeds() {
        // plan_compute_profile_parameters: max entry = min(junction limit, this and the
        // previous block's nominal speed). A 90° corner with δ = 10 mm allows ~58 mm/s,
        // so the nominal speeds decide: 50 mm/s at 100 %, 25 mm/s at 50 %.
        let mut c = cfg();
        c.junction_deviation = 10.0;
        let moves = [line(100.0, 0.0, 3000.0), line(100.0, 100.0, 3000.0)];
        for (f, v) in [(1.0, 50.0), (0.5, 25.0)] {
            let mut p = run(
                &moves,
                PlannerConfig {
                    feed_override: f,
                    ..c.clone()
                },
            );
            p.flush();
            let b: Vec<_> = p.drain().collect();
            assert!(
                (b[1].entry_speed - v).abs() < 1e-9,
                "{f}: {}",
                b[1].entry_speed
            );
        }
        // A rapid into a collinear feed: the previous nominal is the overridden rapid's.
        let moves = [rapid(100.0, 0.0), line(200.0, 0.0, 3000.0)];
        for (r, v) in [(1.0, 50.0), (0.25, 25.0)] {
            let mut p = run(&moves, with_overrides(1.0, r));
            p.flush();
            let b: Vec<_> = p.drain().collect();
            assert!(
                (b[1].entry_speed - v).abs() < 1e-9,
                "{r}: {}",
                b[1].entry_speed
            );
        }
    }

    #[test]
    fn short_segments_at_half_feed() {
        // 1000 collinear 0.1 mm moves. At 600 mm/min the 1.5 mm of look-ahead is enough
        // (stopping from 10 mm/s takes 0.5 mm), so this is one 100 mm line: at 10 mm/s
        // 0.2 s of ramps over 1 mm; at 50 % (5 mm/s) 0.1 s over 0.25 mm.
        let seg = |feed: f64| -> Vec<Move> {
            (1..=1000)
                .map(|i| line(0.1 * i as f64, 0.0, feed))
                .collect()
        };
        let full = time(seg(600.0), &cfg());
        let half = time(seg(600.0), &with_overrides(0.5, 1.0));
        assert!((full - (0.2 + 99.0 / 10.0)).abs() < 1e-6, "{full}");
        assert!((half - (0.1 + 99.75 / 5.0)).abs() < 1e-6, "{half}");
        // At 3000 mm/min the look-ahead caps the speed at √(2·100·1.5) ≈ 17.3 mm/s, below
        // both 50 and 25 mm/s: the planner's amount is nothing at all, not a doubling.
        let full = time(seg(3000.0), &cfg());
        let half = time(seg(3000.0), &with_overrides(0.5, 1.0));
        assert!(full > 100.0 / 300f64.sqrt(), "{full}");
        assert!((full - half).abs() < 1e-9, "{full} vs {half}");
    }

    #[test]
    fn set_overrides_mid_block_decelerates_to_the_new_cruise() {
        // 200 mm at 50 mm/s, a = 100: at 1.5 s the tool cruises at x = 12.5 + 50 = 62.5.
        // Feed to 50 % there: decelerate 50 → 25 mm/s (0.25 s, 9.375 mm), cruise, stop
        // from 25 mm/s (0.25 s, 3.125 mm): 1.5 + 0.25 + 125 / 25 + 0.25 = 7 s.
        let mut p = run(&[line(200.0, 0.0, 3000.0)], cfg());
        let eps = 1e-7;
        let before = p.position_at(1.5 - eps);
        let v_before = p.speed_at(1.5 - eps);
        p.set_overrides(1.5, 0.5, 1.0);
        let after = p.position_at(1.5 + eps);
        assert!(before.distance(after) < 1e-5, "{before} {after}");
        assert!((v_before - p.speed_at(1.5 + eps)).abs() < 1e-4);
        assert!((p.speed_at(1.5 + 0.25 + 1.0) - 25.0).abs() < 1e-9);
        p.flush();
        let b: Vec<_> = p.drain().collect();
        assert_eq!(b.len(), 2);
        assert_eq!((b[0].tag, b[1].tag), (0, 0));
        assert!((b[0].end.x - 62.5).abs() < 1e-9 && b[0].end == b[1].start);
        assert!((b[0].end_time - 1.5).abs() < 1e-12 && b[0].end_time == b[1].start_time);
        assert!((b[0].exit_speed - 50.0).abs() < 1e-9 && b[1].entry_speed == b[0].exit_speed);
        assert!((b[0].position_at(1.0).x - (12.5 + 25.0)).abs() < 1e-9);
        assert!((b[1].end_time - 7.0).abs() < 1e-9, "{}", b[1].end_time);
    }

    #[test]
    fn override_cut_near_block_end_carries_the_speed_into_the_next_block() {
        // Two collinear 100 mm lines at 100 mm/s, a = 100: 1 mm before the junction
        // (t = 1 + 49/100 s) the feed drops to 10 %. Slowing 100 → 10 mm/s takes 49.5 mm,
        // more than is left, so the block decelerates throughout and the next one enters
        // at √(100² − 2·100·1) and keeps decelerating (Grbl's PREP_FLAG_DECEL_OVERRIDE).
        // From then: 0.9 s of deceleration, 101 − 49.5 − 0.5 mm at 10 mm/s, 0.1 s to stop.
        let moves = [line(100.0, 0.0, 6000.0), line(200.0, 0.0, 6000.0)];
        let mut p = run(&moves, cfg());
        let now = 1.49;
        assert!((p.position_at(now).x - 99.0).abs() < 1e-9);
        p.set_overrides(now, 0.1, 1.0);
        p.flush();
        let b: Vec<_> = p.drain().collect();
        assert_eq!(b.len(), 3);
        let carried = (100.0f64 * 100.0 - 200.0).sqrt();
        assert!(
            (b[1].exit_speed - carried).abs() < 1e-9,
            "{}",
            b[1].exit_speed
        );
        assert_eq!(b[2].entry_speed, b[1].exit_speed);
        assert!((b[2].peak_speed - 10.0).abs() < 1e-12);
        let expect = now + 0.9 + 51.0 / 10.0 + 0.1;
        assert!(
            (p.clock() - expect).abs() < 1e-9,
            "{} vs {expect}",
            p.clock()
        );
    }

    #[test]
    fn override_back_to_full_restores_the_plan() {
        let moves: Vec<Move> = (0..30)
            .map(|i| {
                let a = i as f64 * 0.9;
                if i % 7 == 3 {
                    rapid(30.0 * a.cos(), 30.0 * a.sin())
                } else {
                    line(20.0 * a.cos(), 25.0 * a.sin(), 1500.0 + 100.0 * i as f64)
                }
            })
            .collect();
        let mut a = run(&moves, cfg());
        let mut b = run(&moves, cfg());
        let now = 2.345;
        a.advance_to(now);
        b.set_overrides(now, 0.5, 0.25);
        b.set_overrides(now, 1.0, 1.0);
        assert!((a.finish_time() - b.finish_time()).abs() < 1e-9);
        let mut t = now;
        while t < a.finish_time() {
            assert!(a.position_at(t).distance(b.position_at(t)) < 1e-9, "{t}");
            t += 0.037;
        }
    }

    #[test]
    fn jogs_ignore_the_feed_override() {
        // Grbl jog.c: jog_execute sets PL_COND_FLAG_NO_FEED_OVERRIDE. 100 mm at 50 mm/s.
        for (f, r) in [(0.5, 0.25), (2.0, 1.0)] {
            let mut p = Planner::with_config(with_overrides(f, r));
            p.push_jog_at(DVec3::new(100.0, 0.0, 0.0), 3000.0, 0, 1.0);
            p.set_overrides(1.5, f * 0.5, r);
            p.flush();
            assert!(
                (p.clock() - (1.0 + 0.5 + 0.5 + 75.0 / 50.0)).abs() < 1e-9,
                "{f}"
            );
        }
    }

    #[test]
    fn profile_entering_above_nominal() {
        // v0 = 40 > nominal 20, a = 10, 100 mm to a stop: 2 s down to 20 (60 mm), 20 mm
        // of cruise (1 s), 2 s to stop (20 mm).
        let (vp, t, exit) = trapezoid(40.0, 0.0, 20.0, 10.0, 100.0);
        assert_eq!((vp, exit), (20.0, 0.0));
        assert!((t - 5.0).abs() < 1e-12);
        let ph = Phases::new(40.0, vp, exit, 10.0, 100.0);
        assert!((ph.distance(1.0) - 35.0).abs() < 1e-12);
        assert!((ph.speed(1.0) - 30.0).abs() < 1e-12);
        assert!((ph.distance(2.5) - 70.0).abs() < 1e-12);
        assert!((ph.distance(4.0) - 95.0).abs() < 1e-12);
        assert_eq!(ph.distance(5.0), 100.0);
        // Too short to reach the exit speed: decelerate throughout, leave faster.
        let (vp, t, exit) = trapezoid(40.0, 0.0, 20.0, 10.0, 35.0);
        assert_eq!(vp, 40.0);
        assert!((exit - 30.0).abs() < 1e-12 && (t - 1.0).abs() < 1e-12);
    }
}
