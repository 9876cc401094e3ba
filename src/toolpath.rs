//! The canonical toolpath ("canon"): the one neutral vocabulary of motions and machine-state
//! changes that every producer (CAM strategies, the G-code interpreter) writes and every
//! consumer (posts, simulator, time estimator, sender) reads.
//!
//! Millimetres, absolute, work coordinates, feeds in mm/min. Every motion carries its full
//! target point; the position before the first motion is given by the consumer (the
//! `start` arguments below), as the machine's position is not part of the program.

use crate::geom::{Aabb3, DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Plane of an arc: the arc is circular in the plane, linear along the plane's normal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum Plane {
    /// G17: circle in X/Y, helix along Z.
    #[default]
    XY,
    /// G18: circle in Z/X, helix along Y.
    XZ,
    /// G19: circle in Y/Z, helix along X.
    YZ,
}

impl Plane {
    /// Splits a point into (in-plane coordinates (u, v), axis coordinate). The (u, v)
    /// order makes counter-clockwise the G3 sense seen from the positive axis:
    /// XY → (x, y), XZ → (z, x), YZ → (y, z).
    #[inline]
    pub fn split(self, p: DVec3) -> (DVec2, f64) {
        match self {
            Plane::XY => (DVec2::new(p.x, p.y), p.z),
            Plane::XZ => (DVec2::new(p.z, p.x), p.y),
            Plane::YZ => (DVec2::new(p.y, p.z), p.x),
        }
    }
    /// Inverse of [`Plane::split`].
    #[inline]
    pub fn join(self, uv: DVec2, w: f64) -> DVec3 {
        match self {
            Plane::XY => DVec3::new(uv.x, uv.y, w),
            Plane::XZ => DVec3::new(uv.y, w, uv.x),
            Plane::YZ => DVec3::new(w, uv.x, uv.y),
        }
    }
}

/// Direction of an arc seen from the positive end of the plane's normal axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ArcDir {
    /// G2.
    Cw,
    /// G3.
    Ccw,
}

/// Spindle rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum SpindleDir {
    /// M3.
    Cw,
    /// M4.
    Ccw,
}

/// Coolant state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Coolant {
    /// M9.
    Off,
    /// M7.
    Mist,
    /// M8.
    Flood,
    /// M7 and M8.
    MistAndFlood,
}

/// What a drilling cycle does between the retract plane and the bottom.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum CycleKind {
    /// G81: feed to the bottom, rapid out.
    Simple,
    /// G82: feed to the bottom, dwell (seconds), rapid out.
    Dwell { seconds: f64 },
    /// G83: peck by `peck` mm, rapid out to the retract plane after each peck, then rapid
    /// back down to `clearance` mm above the depth reached (the controller's setting:
    /// LinuxCNC 0.010 in, Fanuc parameter 5115) and feed on.
    Peck { peck: f64, clearance: f64 },
    /// G73: peck by `peck` mm, back off by `retract` mm after each peck to break the chip
    /// and feed on from there.
    ChipBreak { peck: f64, retract: f64 },
}

/// G83's default rapid-down clearance above the depth reached (mm): LinuxCNC's 0.010 in,
/// for canon made by swarf's own CAM (the controller's own setting applies when a post
/// writes G83 natively).
pub const PECK_CLEARANCE: f64 = 0.254;

/// One hole of a drilling cycle, kept as a cycle so posts may emit it natively or expand it.
/// From the current position the tool rapids to (x, y) at `clear_z` (if below it, first
/// straight up), rapids down to `retract_z`, drills to `bottom_z` and ends at `end_z`
/// (the initial level for G98, the retract plane for G99).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DrillCycle {
    pub kind: CycleKind,
    pub at: DVec2,
    /// The level the tool travels at between holes (G98's initial level).
    pub clear_z: f64,
    /// The R plane.
    pub retract_z: f64,
    pub bottom_z: f64,
    /// Where the tool is left after the hole: `clear_z` (G98) or `retract_z` (G99).
    pub end_z: f64,
    /// Drilling feed (mm/min).
    pub feed: f64,
}

/// One element of the canon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Move {
    /// G0 to an absolute point.
    Rapid { to: DVec3 },
    /// G1 to an absolute point at `feed` mm/min.
    Linear { to: DVec3, feed: f64 },
    /// G2/G3 in `plane` around `center` (its coordinate along the plane's axis is ignored),
    /// ending at `to`; the axis coordinate moves linearly (a helix). When start and end
    /// coincide in the plane the arc is a full circle. `extra_turns` full turns are added
    /// (G-code P word minus one).
    Arc {
        to: DVec3,
        center: DVec3,
        plane: Plane,
        dir: ArcDir,
        extra_turns: u32,
        feed: f64,
    },
    /// G4: wait.
    Dwell { seconds: f64 },
    /// Spindle on at `rpm` in `dir`, or off when `dir` is `None`.
    Spindle { rpm: f64, dir: Option<SpindleDir> },
    /// Coolant state.
    Coolant(Coolant),
    /// Change to tool `number` (the tool's length offset applies from here on).
    ToolChange { number: u32 },
    /// M0 (or M1 when optional): program stop.
    Stop { optional: bool },
    /// A comment carried into the program.
    Comment(String),
    /// A drilling cycle at one hole.
    Cycle(DrillCycle),
    /// G38.2–G38.5: move toward `to` at `feed` until the probe input changes. The
    /// controller stops where it does, so what follows starts from a point only the
    /// controller knows; consumers that cannot know it take `to` as the end.
    Probe {
        to: DVec3,
        feed: f64,
        kind: ProbeKind,
    },
}

/// The four straight probing moves of RS274/NGC (G38.2–G38.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ProbeKind {
    /// G38.2: toward the workpiece, an error if it never touches.
    Toward,
    /// G38.3: toward the workpiece, no error without contact.
    TowardNoError,
    /// G38.4: away from the workpiece until contact is lost, an error if it never is.
    Away,
    /// G38.5: away, no error.
    AwayNoError,
}

impl ProbeKind {
    /// From the G-code number times ten (382 … 385).
    pub fn from_code(code: u16) -> Option<ProbeKind> {
        Some(match code {
            382 => ProbeKind::Toward,
            383 => ProbeKind::TowardNoError,
            384 => ProbeKind::Away,
            385 => ProbeKind::AwayNoError,
            _ => return None,
        })
    }
    /// The G-code: `G38.2` … `G38.5`.
    pub fn gcode(self) -> &'static str {
        match self {
            ProbeKind::Toward => "G38.2",
            ProbeKind::TowardNoError => "G38.3",
            ProbeKind::Away => "G38.4",
            ProbeKind::AwayNoError => "G38.5",
        }
    }
    /// True for G38.2/G38.3 (stop on contact), false for G38.4/G38.5 (stop on loss).
    pub fn toward(self) -> bool {
        matches!(self, ProbeKind::Toward | ProbeKind::TowardNoError)
    }
    /// True for G38.2/G38.4, which fail when the input never changes.
    pub fn must_change(self) -> bool {
        matches!(self, ProbeKind::Toward | ProbeKind::Away)
    }
}

impl Move {
    /// The motion target, for moves that move.
    pub fn target(&self) -> Option<DVec3> {
        match self {
            Move::Rapid { to }
            | Move::Linear { to, .. }
            | Move::Arc { to, .. }
            | Move::Probe { to, .. } => Some(*to),
            Move::Cycle(c) => Some(DVec3::new(c.at.x, c.at.y, c.end_z)),
            _ => None,
        }
    }
    /// True for G0 rapids (and the rapid parts of cycles are not counted here).
    pub fn is_rapid(&self) -> bool {
        matches!(self, Move::Rapid { .. })
    }
}

/// Geometry of an arc move from a known start point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArcGeometry {
    pub plane: Plane,
    /// Centre in plane coordinates.
    pub center: DVec2,
    /// Radius at the start.
    pub radius: f64,
    /// Radius at the end (differs from `radius` only for bad input).
    pub end_radius: f64,
    /// Start angle (radians, in plane coordinates).
    pub start_angle: f64,
    /// Signed sweep (radians): positive counter-clockwise, includes extra turns.
    pub sweep: f64,
    /// Axis coordinate at start and end.
    pub axis_start: f64,
    pub axis_end: f64,
}

impl ArcGeometry {
    /// The geometry of an arc from `start` to `to` about `center`.
    pub fn new(
        start: DVec3,
        to: DVec3,
        center: DVec3,
        plane: Plane,
        dir: ArcDir,
        extra_turns: u32,
    ) -> Self {
        let (s, ws) = plane.split(start);
        let (e, we) = plane.split(to);
        let (c, _) = plane.split(center);
        let a0 = (s - c).to_angle();
        let a1 = (e - c).to_angle();
        let radius = s.distance(c);
        let end_radius = e.distance(c);
        let same_point = s.distance(e) <= 1e-9 * radius.max(1.0);
        let mut sweep = match dir {
            ArcDir::Ccw => (a1 - a0).rem_euclid(TAU),
            ArcDir::Cw => -((a0 - a1).rem_euclid(TAU)),
        };
        if same_point || sweep.abs() < 1e-12 {
            sweep = if dir == ArcDir::Ccw { TAU } else { -TAU };
        }
        let turns = extra_turns as f64 * TAU;
        sweep += if dir == ArcDir::Ccw { turns } else { -turns };
        ArcGeometry {
            plane,
            center: c,
            radius,
            end_radius,
            start_angle: a0,
            sweep,
            axis_start: ws,
            axis_end: we,
        }
    }

    /// Point at parameter `t` in [0, 1] (radius interpolated linearly, so the end is exact).
    pub fn point_at(&self, t: f64) -> DVec3 {
        let a = self.start_angle + self.sweep * t;
        let r = self.radius + (self.end_radius - self.radius) * t;
        let uv = self.center + r * DVec2::from_angle(a);
        self.plane
            .join(uv, self.axis_start + (self.axis_end - self.axis_start) * t)
    }

    /// Length of the (helical) path.
    pub fn length(&self) -> f64 {
        let planar = self.sweep.abs() * 0.5 * (self.radius + self.end_radius);
        planar.hypot(self.axis_end - self.axis_start)
    }

    /// Number of chords that keep the sagitta within `tolerance`.
    pub fn segments_for(&self, tolerance: f64) -> usize {
        let r = self.radius.max(self.end_radius);
        if r <= tolerance || tolerance <= 0.0 {
            return (self.sweep.abs() / (TAU / 64.0)).ceil().max(1.0) as usize;
        }
        let max_step = 2.0 * (1.0 - tolerance / r).clamp(-1.0, 1.0).acos();
        (self.sweep.abs() / max_step.max(1e-6))
            .ceil()
            .clamp(1.0, 1.0e6) as usize
    }

    /// Axis-aligned bounds of the arc (exact: start, end and every quadrant point crossed).
    pub fn bounds(&self) -> Aabb3 {
        let mut b = Aabb3::from_points([self.point_at(0.0), self.point_at(1.0)]);
        let (lo, hi) = if self.sweep >= 0.0 {
            (self.start_angle, self.start_angle + self.sweep)
        } else {
            (self.start_angle + self.sweep, self.start_angle)
        };
        let mut k = (lo / std::f64::consts::FRAC_PI_2).ceil();
        while k * std::f64::consts::FRAC_PI_2 <= hi {
            let a = k * std::f64::consts::FRAC_PI_2;
            let t = ((a - self.start_angle) / self.sweep).clamp(0.0, 1.0);
            b.grow(self.point_at(t));
            k += 1.0;
        }
        b
    }
}

/// The moves that one drilling cycle stands for, starting from `start`, as
/// (target, is_rapid, feed, dwell seconds) steps.
pub fn expand_cycle(c: &DrillCycle, start: DVec3) -> Vec<Move> {
    let mut out = Vec::new();
    let xy = |z: f64| DVec3::new(c.at.x, c.at.y, z);
    let mut z = start.z;
    if z < c.clear_z {
        out.push(Move::Rapid {
            to: DVec3::new(start.x, start.y, c.clear_z),
        });
        z = c.clear_z;
    }
    out.push(Move::Rapid { to: xy(z) });
    if (z - c.retract_z).abs() > 1e-12 {
        out.push(Move::Rapid {
            to: xy(c.retract_z),
        });
    }
    match c.kind {
        CycleKind::Simple | CycleKind::Dwell { .. } => {
            out.push(Move::Linear {
                to: xy(c.bottom_z),
                feed: c.feed,
            });
            if let CycleKind::Dwell { seconds } = c.kind {
                out.push(Move::Dwell { seconds });
            }
        }
        CycleKind::Peck { peck, .. } | CycleKind::ChipBreak { peck, .. } => {
            // The depths are R - k·peck, as LinuxCNC's and Fanuc's cycles count them.
            let peck = peck.max(1e-3);
            let mut depth = c.retract_z;
            while depth > c.bottom_z + 1e-9 {
                let next = (depth - peck).max(c.bottom_z);
                // G83: rapid back down to just above the depth reached, then feed on.
                // G73 feeds on from where it backed off.
                if let CycleKind::Peck { clearance, .. } = c.kind {
                    if depth < c.retract_z {
                        out.push(Move::Rapid {
                            to: xy((depth + clearance.max(0.0)).min(c.retract_z)),
                        });
                    }
                }
                out.push(Move::Linear {
                    to: xy(next),
                    feed: c.feed,
                });
                depth = next;
                if depth > c.bottom_z + 1e-9 {
                    match c.kind {
                        CycleKind::Peck { .. } => out.push(Move::Rapid {
                            to: xy(c.retract_z),
                        }),
                        CycleKind::ChipBreak { retract, .. } => out.push(Move::Rapid {
                            to: xy((depth + retract).min(c.retract_z)),
                        }),
                        _ => {}
                    }
                }
            }
        }
    }
    out.push(Move::Rapid { to: xy(c.end_z) });
    out
}

/// One operation's share of the program: its moves and what tool and feeds it uses.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Section {
    /// Operation name ("pocket 1", "profile outside").
    pub name: String,
    /// Tool number used, if the section cuts.
    pub tool: Option<u32>,
    /// A description of the tool ("6 mm flat end mill").
    pub tool_description: Option<String>,
    /// Nominal cutting feed and spindle speed of the section.
    pub feed: Option<f64>,
    pub spindle_rpm: Option<f64>,
    pub moves: Vec<Move>,
    /// Source line of each move when the canon came from a G-code file (empty otherwise,
    /// else the same length as `moves`).
    pub source_lines: Vec<u32>,
    /// The radial engagement (degrees) the section was planned to hold outside its
    /// entries (adaptive clearing), which the simulator's certificate checks it against.
    pub engagement_limit_deg: Option<f64>,
}

impl Section {
    /// An empty section named `name`.
    pub fn new(name: impl Into<String>) -> Self {
        Section {
            name: name.into(),
            ..Default::default()
        }
    }
    /// Appends a move.
    pub fn push(&mut self, m: Move) {
        self.moves.push(m);
    }
    /// Appends a rapid to `to`.
    pub fn rapid(&mut self, to: DVec3) {
        self.moves.push(Move::Rapid { to });
    }
    /// Appends a feed move to `to` at `feed`.
    pub fn linear(&mut self, to: DVec3, feed: f64) {
        self.moves.push(Move::Linear { to, feed });
    }
}

/// Lengths of a program by kind of move (mm).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Lengths {
    pub rapid: f64,
    pub feed: f64,
    /// Total dwell time (s).
    pub dwell_s: f64,
}

/// A whole program of canon.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Toolpath {
    pub name: String,
    pub sections: Vec<Section>,
}

/// A move together with the position it starts from; produced by [`Toolpath::walk`].
#[derive(Debug, Clone, Copy)]
pub struct Step<'a> {
    /// Index of the section and of the move within it.
    pub section: usize,
    pub index: usize,
    pub from: DVec3,
    pub mv: &'a Move,
}

impl Toolpath {
    /// An empty program.
    pub fn new(name: impl Into<String>) -> Self {
        Toolpath {
            name: name.into(),
            sections: Vec::new(),
        }
    }

    /// All moves in order.
    pub fn moves(&self) -> impl Iterator<Item = &Move> {
        self.sections.iter().flat_map(|s| s.moves.iter())
    }

    /// Number of moves.
    pub fn len(&self) -> usize {
        self.sections.iter().map(|s| s.moves.len()).sum()
    }

    /// True when there are no moves.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The first motion target, the natural start when the machine's position is unknown.
    pub fn first_position(&self) -> Option<DVec3> {
        self.moves().find_map(|m| m.target())
    }

    /// Walks the moves with the position each starts from. `start` is where the machine is
    /// before the program (`None`: at the first motion's target, so it adds no length).
    pub fn walk(&self, start: Option<DVec3>) -> Vec<Step<'_>> {
        let mut pos = start
            .or_else(|| self.first_position())
            .unwrap_or(DVec3::ZERO);
        let mut out = Vec::with_capacity(self.len());
        for (si, s) in self.sections.iter().enumerate() {
            for (i, m) in s.moves.iter().enumerate() {
                out.push(Step {
                    section: si,
                    index: i,
                    from: pos,
                    mv: m,
                });
                if let Some(t) = m.target() {
                    pos = t;
                }
            }
        }
        out
    }

    /// Bounds of everything the tool tip passes through (arcs exactly, cycles to the bottom).
    pub fn bounds(&self, start: Option<DVec3>) -> Aabb3 {
        let mut b = Aabb3::EMPTY;
        for st in self.walk(start) {
            if st.mv.target().is_some() {
                b = b.union(&move_bounds(st.from, st.mv));
            }
        }
        b
    }

    /// Lengths by kind of move.
    pub fn lengths(&self, start: Option<DVec3>) -> Lengths {
        let mut l = Lengths::default();
        for st in self.walk(start) {
            add_length(&mut l, st.from, st.mv);
        }
        l
    }

    /// Naive run time (s): feed length / feed, rapids at `rapid_rate` mm/min, dwells.
    pub fn naive_time(&self, start: Option<DVec3>, rapid_rate: f64) -> f64 {
        let mut t = 0.0;
        for st in self.walk(start) {
            t += naive_move_time(st.from, st.mv, rapid_rate);
        }
        t
    }

    /// The tool-tip path as points: lines as their end points, arcs sampled so that no chord
    /// deviates more than `tolerance`, cycles expanded. Each point comes with whether it is
    /// reached by a rapid.
    pub fn sample(&self, start: Option<DVec3>, tolerance: f64) -> Vec<(DVec3, bool)> {
        let mut out = Vec::new();
        for st in self.walk(start) {
            sample_move(st.from, st.mv, tolerance, &mut out);
        }
        out
    }

    /// Tool numbers used, in order of first use.
    pub fn tools_used(&self) -> Vec<u32> {
        let mut v = Vec::new();
        for m in self.moves() {
            if let Move::ToolChange { number } = m {
                if !v.contains(number) {
                    v.push(*number);
                }
            }
        }
        v
    }
}

/// Bounds of what the tool tip passes through in one move from `from` (arcs exactly,
/// cycles to the bottom); empty for moves that do not move.
pub fn move_bounds(from: DVec3, m: &Move) -> Aabb3 {
    match m {
        Move::Rapid { to } | Move::Linear { to, .. } | Move::Probe { to, .. } => {
            Aabb3::from_points([from, *to])
        }
        Move::Arc {
            to,
            center,
            plane,
            dir,
            extra_turns,
            ..
        } => ArcGeometry::new(from, *to, *center, *plane, *dir, *extra_turns).bounds(),
        Move::Cycle(c) => {
            let mut b = Aabb3::from_points([from]);
            for m in expand_cycle(c, from) {
                if let Some(t) = m.target() {
                    b.grow(t);
                }
            }
            b
        }
        _ => Aabb3::EMPTY,
    }
}

/// Lengths of one move from `from`.
pub fn move_lengths(from: DVec3, m: &Move) -> Lengths {
    let mut l = Lengths::default();
    add_length(&mut l, from, m);
    l
}

fn add_length(l: &mut Lengths, from: DVec3, m: &Move) {
    match m {
        Move::Rapid { to } => l.rapid += from.distance(*to),
        Move::Linear { to, .. } | Move::Probe { to, .. } => l.feed += from.distance(*to),
        Move::Arc {
            to,
            center,
            plane,
            dir,
            extra_turns,
            ..
        } => l.feed += ArcGeometry::new(from, *to, *center, *plane, *dir, *extra_turns).length(),
        Move::Dwell { seconds } => l.dwell_s += seconds,
        Move::Cycle(c) => {
            let mut p = from;
            for e in expand_cycle(c, from) {
                add_length(l, p, &e);
                if let Some(t) = e.target() {
                    p = t;
                }
            }
        }
        _ => {}
    }
}

/// Naive time (s) of one move from `from`: length / feed, rapids at `rapid_rate` mm/min.
pub fn naive_move_time(from: DVec3, m: &Move, rapid_rate: f64) -> f64 {
    let mut l = Lengths::default();
    add_length(&mut l, from, m);
    let feed = match m {
        Move::Linear { feed, .. } | Move::Arc { feed, .. } | Move::Probe { feed, .. } => *feed,
        Move::Cycle(c) => c.feed,
        _ => rapid_rate,
    };
    let mut t = l.dwell_s;
    if l.rapid > 0.0 && rapid_rate > 0.0 {
        t += l.rapid / rapid_rate * 60.0;
    }
    if l.feed > 0.0 && feed > 0.0 {
        t += l.feed / feed * 60.0;
    }
    t
}

/// Appends the points of one move (see [`Toolpath::sample`]).
pub fn sample_move(from: DVec3, m: &Move, tolerance: f64, out: &mut Vec<(DVec3, bool)>) {
    match m {
        Move::Rapid { to } => out.push((*to, true)),
        Move::Linear { to, .. } | Move::Probe { to, .. } => out.push((*to, false)),
        Move::Arc {
            to,
            center,
            plane,
            dir,
            extra_turns,
            ..
        } => {
            let g = ArcGeometry::new(from, *to, *center, *plane, *dir, *extra_turns);
            let n = g.segments_for(tolerance);
            for i in 1..n {
                out.push((g.point_at(i as f64 / n as f64), false));
            }
            out.push((*to, false));
        }
        Move::Cycle(c) => {
            let mut p = from;
            for e in expand_cycle(c, from) {
                sample_move(p, &e, tolerance, out);
                if let Some(t) = e.target() {
                    p = t;
                }
            }
        }
        _ => {}
    }
}

/// The canon move along a 2D segment lying in `plane` at axis coordinate `w`: a
/// `Move::Linear` for a line, a `Move::Arc` (G2/G3) for an arc.
pub fn segment_move(seg: &crate::geom::Segment, plane: Plane, w: f64, feed: f64) -> Move {
    use crate::geom::Segment;
    match *seg {
        Segment::Line { b, .. } => Move::Linear {
            to: plane.join(b, w),
            feed,
        },
        Segment::Arc { b, center, ccw, .. } => Move::Arc {
            to: plane.join(b, w),
            center: plane.join(center, w),
            plane,
            dir: if ccw { ArcDir::Ccw } else { ArcDir::Cw },
            extra_turns: 0,
            feed,
        },
    }
}

/// Feed moves along a 3D polyline starting at `points[0]` (where the tool is assumed to
/// be), with lines and arcs fitted within `tolerance` (see `geom::arcfit`) when the
/// polyline lies in a plane parallel to XY, XZ or YZ; plain linear moves otherwise.
pub fn fit_moves(points: &[DVec3], tolerance: f64, feed: f64) -> Vec<Move> {
    use crate::geom::arcfit::{fit_path, ArcFitOptions};
    if points.len() < 2 {
        return Vec::new();
    }
    for plane in [Plane::XY, Plane::XZ, Plane::YZ] {
        let (lo, hi) = points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                let w = plane.split(*p).1;
                (l.min(w), h.max(w))
            });
        if hi - lo <= tolerance * 1e-3 {
            let uv: Vec<DVec2> = points.iter().map(|p| plane.split(*p).0).collect();
            let w = plane.split(points[0]).1;
            let closed = (uv[0] - uv[uv.len() - 1]).length() <= 1e-9;
            let segs = fit_path(&uv, closed, &ArcFitOptions::new(tolerance));
            let mut out: Vec<Move> = segs
                .iter()
                .map(|s| segment_move(s, plane, w, feed))
                .collect();
            if closed {
                // a closed loop ends where it started
                if let Some(Move::Linear { to, .. } | Move::Arc { to, .. }) = out.last_mut() {
                    *to = plane.join(uv[0], w);
                }
            }
            return out;
        }
    }
    points[1..]
        .iter()
        .map(|&to| Move::Linear { to, feed })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RS274/NGC (LinuxCNC G38.x): .2/.3 stop on contact, .4/.5 on loss of contact; .2/.4
    /// signal an error when the input never changes.
    #[test]
    fn probe_kinds_follow_g38() {
        for (code, g, toward, must) in [
            (382, "G38.2", true, true),
            (383, "G38.3", true, false),
            (384, "G38.4", false, true),
            (385, "G38.5", false, false),
        ] {
            let k = ProbeKind::from_code(code).unwrap();
            assert_eq!((k.gcode(), k.toward(), k.must_change()), (g, toward, must));
        }
        assert_eq!(ProbeKind::from_code(381), None);
        let mut s = Section::new("p");
        s.moves.push(Move::Probe {
            to: DVec3::new(0.0, 0.0, -10.0),
            feed: 100.0,
            kind: ProbeKind::Toward,
        });
        let mut tp = Toolpath::new("p");
        tp.sections.push(s);
        let l = tp.lengths(Some(DVec3::ZERO));
        assert!((l.feed - 10.0).abs() < 1e-12);
    }

    #[test]
    fn quarter_arc_geometry() {
        let g = ArcGeometry::new(
            DVec3::new(10.0, 0.0, 0.0),
            DVec3::new(0.0, 10.0, -2.0),
            DVec3::ZERO,
            Plane::XY,
            ArcDir::Ccw,
            0,
        );
        assert!((g.sweep - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let planar = 10.0 * std::f64::consts::FRAC_PI_2;
        assert!((g.length() - planar.hypot(2.0)).abs() < 1e-12);
        assert!(
            (g.point_at(0.5) - DVec3::new(10.0 * 0.5f64.sqrt(), 10.0 * 0.5f64.sqrt(), -1.0))
                .length()
                < 1e-12
        );
    }

    #[test]
    fn same_point_arc_is_full_circle_plus_turns() {
        let p = DVec3::new(5.0, 0.0, 0.0);
        let g = ArcGeometry::new(p, p, DVec3::ZERO, Plane::XY, ArcDir::Cw, 2);
        assert!((g.sweep + 3.0 * TAU).abs() < 1e-12);
        let b = g.bounds();
        assert!((b.min.x + 5.0).abs() < 1e-12 && (b.max.y - 5.0).abs() < 1e-12);
    }

    #[test]
    fn xz_plane_ccw_matches_g18() {
        // G18 G3 from X10 Z0 about the origin: counter-clockwise seen from +Y goes Z+ first?
        // In (z, x) coordinates a CCW quarter from (0, 10) goes to (-10, 0): X0 Z-10.
        let g = ArcGeometry::new(
            DVec3::new(10.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, -10.0),
            DVec3::ZERO,
            Plane::XZ,
            ArcDir::Ccw,
            0,
        );
        assert!((g.sweep - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn lengths_and_naive_time() {
        let mut s = Section::new("t");
        s.rapid(DVec3::new(0.0, 0.0, 5.0));
        s.linear(DVec3::new(0.0, 0.0, 0.0), 100.0);
        s.linear(DVec3::new(10.0, 0.0, 0.0), 100.0);
        s.push(Move::Dwell { seconds: 2.0 });
        let tp = Toolpath {
            name: "t".into(),
            sections: vec![s],
        };
        let l = tp.lengths(Some(DVec3::new(0.0, 0.0, 10.0)));
        assert_eq!(l.rapid, 5.0);
        assert_eq!(l.feed, 15.0);
        let t = tp.naive_time(Some(DVec3::new(0.0, 0.0, 10.0)), 600.0);
        assert!((t - (0.5 + 9.0 + 2.0)).abs() < 1e-12);
    }

    #[test]
    fn peck_cycle_reaches_bottom_and_ends_at_end_z() {
        let c = DrillCycle {
            kind: CycleKind::Peck {
                peck: 2.0,
                clearance: PECK_CLEARANCE,
            },
            at: DVec2::new(3.0, 4.0),
            clear_z: 10.0,
            retract_z: 2.0,
            bottom_z: -5.0,
            end_z: 10.0,
            feed: 100.0,
        };
        let moves = expand_cycle(&c, DVec3::new(0.0, 0.0, 10.0));
        let min_z = moves
            .iter()
            .filter_map(|m| m.target())
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(min_z, -5.0);
        assert_eq!(
            moves.last().unwrap().target().unwrap(),
            DVec3::new(3.0, 4.0, 10.0)
        );
        let feeds = moves
            .iter()
            .filter(|m| matches!(m, Move::Linear { .. }))
            .count();
        assert_eq!(feeds, 4); // 2 → 0 → -2 → -4 → -5
    }
}
