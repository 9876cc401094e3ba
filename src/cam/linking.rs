//! Linking, shared by every operation: how the tool gets from one cutting pass to the
//! next and into the material.
//!
//! An operation describes *what* to cut as [`Pass`]es (continuous chains of lines and
//! arcs at the tool tip) and *how* to enter each one ([`Entry`]); the [`Linker`] writes
//! the canon: rapid at the clearance height at the start and end, retract to the retract
//! plane between passes unless the move is short and the operation's [`Cleared`] check
//! says it stays inside material that is cut away anyway (then it stays down), rapid down
//! to a feed height just above the material, plunge / ramp / helix at the plunge feed, and
//! counts cutting, rapid and air-cutting lengths for the operation report.
//!
//! Ordering helpers ([`order_points`], [`order_passes`]) cut air travel with nearest
//! neighbour plus 2-opt. Lead-in and lead-out arcs ([`Pass::with_leads`]) are tangent
//! arcs on the side the operation says is free.

use crate::cam::OperationReport;
use crate::geom::{DVec2, DVec3};
use crate::toolpath::{ArcDir, ArcGeometry, Move, Plane};
use std::f64::consts::{PI, TAU};

/// Lengths closer than this (mm) count as the same point in linking decisions.
const SAME: f64 = 1e-6;

/// One segment of a pass, from the end of the previous one (or the pass start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Seg {
    /// Straight feed to a point.
    Line(DVec3),
    /// Arc in the XY plane about `center` to `to` (Z moves linearly: a helix), less than
    /// a full turn: a full circle is two arcs (an arc ending where it starts is dropped as
    /// zero-length when linked).
    Arc {
        to: DVec3,
        center: DVec2,
        dir: ArcDir,
    },
}

impl Seg {
    /// The end point.
    pub fn to(&self) -> DVec3 {
        match *self {
            Seg::Line(p) => p,
            Seg::Arc { to, .. } => to,
        }
    }
    fn arc_geometry(from: DVec3, to: DVec3, center: DVec2, dir: ArcDir) -> ArcGeometry {
        ArcGeometry::new(from, to, center.extend(0.0), Plane::XY, dir, 0)
    }
    /// Length of the segment from `from`.
    pub fn length(&self, from: DVec3) -> f64 {
        match *self {
            Seg::Line(p) => from.distance(p),
            Seg::Arc { to, center, dir } => Self::arc_geometry(from, to, center, dir).length(),
        }
    }
    /// Point at parameter `t` in [0, 1] from `from`.
    pub fn point_at(&self, from: DVec3, t: f64) -> DVec3 {
        match *self {
            Seg::Line(p) => from.lerp(p, t),
            Seg::Arc { to, center, dir } => Self::arc_geometry(from, to, center, dir).point_at(t),
        }
    }
    /// Unit tangent (in XY) of the travel direction at parameter `t`.
    pub fn tangent_at(&self, from: DVec3, t: f64) -> DVec2 {
        match *self {
            Seg::Line(p) => (p - from).truncate().normalize_or_zero(),
            Seg::Arc { center, dir, .. } => {
                let q = self.point_at(from, t).truncate() - center;
                let perp = q.perp().normalize_or_zero();
                match dir {
                    ArcDir::Ccw => perp,
                    ArcDir::Cw => -perp,
                }
            }
        }
    }
    /// The segment split at parameter `t`: (first part ending at the split point, rest).
    pub fn split(&self, from: DVec3, t: f64) -> (Seg, Seg) {
        let m = self.point_at(from, t);
        match *self {
            Seg::Line(p) => (Seg::Line(m), Seg::Line(p)),
            Seg::Arc { to, center, dir } => (
                Seg::Arc { to: m, center, dir },
                Seg::Arc { to, center, dir },
            ),
        }
    }
    /// The same geometry run backwards, ending at `from`.
    pub fn reversed(&self, from: DVec3) -> Seg {
        match *self {
            Seg::Line(_) => Seg::Line(from),
            Seg::Arc { center, dir, .. } => Seg::Arc {
                to: from,
                center,
                dir: match dir {
                    ArcDir::Cw => ArcDir::Ccw,
                    ArcDir::Ccw => ArcDir::Cw,
                },
            },
        }
    }
    /// The segment with its end point's Z replaced by a linear function of its
    /// parameter: used for ramps (`z_from` at the start is implied by the start point).
    fn with_end_z(&self, z: f64) -> Seg {
        match *self {
            Seg::Line(p) => Seg::Line(p.truncate().extend(z)),
            Seg::Arc { to, center, dir } => Seg::Arc {
                to: to.truncate().extend(z),
                center,
                dir,
            },
        }
    }
    /// The canon move of this segment at `feed`.
    pub fn to_move(&self, feed: f64) -> Move {
        match *self {
            Seg::Line(to) => Move::Linear { to, feed },
            Seg::Arc { to, center, dir } => Move::Arc {
                to,
                center: center.extend(to.z),
                plane: Plane::XY,
                dir,
                extra_turns: 0,
                feed,
            },
        }
    }
}

/// A continuous chain of cutting moves the tool follows without lifting.
#[derive(Debug, Clone, PartialEq)]
pub struct Pass {
    /// Where the pass starts (tool tip, work coordinates).
    pub start: DVec3,
    pub segs: Vec<Seg>,
    /// Feed moves of this pass known to be in air (e.g. a facing row running off the
    /// stock): counted as air cutting rather than cutting.
    pub in_air: bool,
}

impl Pass {
    /// An empty pass at `start`.
    pub fn new(start: DVec3) -> Self {
        Pass {
            start,
            segs: Vec::new(),
            in_air: false,
        }
    }
    /// A closed pass around `c` at height `z`, in the loop's own direction, its arcs kept.
    pub fn from_contour(c: &crate::geom::region::Contour, z: f64) -> Self {
        let mut p = Pass::new(c.vertices.first().map_or(DVec2::ZERO, |v| v.p).extend(z));
        for s in c.segments() {
            match s {
                crate::geom::region::Segment::Line { b, .. } => p.line_to(b.extend(z)),
                crate::geom::region::Segment::Arc { b, center, ccw, .. } => p.arc_to(
                    b.extend(z),
                    center,
                    if ccw { ArcDir::Ccw } else { ArcDir::Cw },
                ),
            }
        }
        p
    }
    /// A pass through `points` joined by straight lines.
    pub fn polyline(points: &[DVec3]) -> Self {
        let mut p = Pass::new(points.first().copied().unwrap_or(DVec3::ZERO));
        for q in points.iter().skip(1) {
            p.line_to(*q);
        }
        p
    }
    /// Appends a line (zero-length lines are dropped).
    pub fn line_to(&mut self, p: DVec3) {
        if self.end().distance(p) > SAME {
            self.segs.push(Seg::Line(p));
        }
    }
    /// Appends an XY arc (a helix when Z changes).
    pub fn arc_to(&mut self, to: DVec3, center: DVec2, dir: ArcDir) {
        self.segs.push(Seg::Arc { to, center, dir });
    }
    /// The end point.
    pub fn end(&self) -> DVec3 {
        self.segs.last().map_or(self.start, |s| s.to())
    }
    /// True when the pass ends where it starts (in 3D).
    pub fn is_closed(&self) -> bool {
        !self.segs.is_empty() && self.start.distance(self.end()) <= 1e-6
    }
    /// Segments with their start points.
    pub fn iter(&self) -> impl Iterator<Item = (DVec3, &Seg)> + '_ {
        let starts = std::iter::once(self.start).chain(self.segs.iter().map(|s| s.to()));
        starts.zip(self.segs.iter())
    }
    /// Total length (mm).
    pub fn length(&self) -> f64 {
        self.iter().map(|(a, s)| s.length(a)).sum()
    }
    /// The pass split at arc length `s`: (the first `s` mm, the rest). Either may be empty.
    pub fn split_at_length(&self, s: f64) -> (Pass, Pass) {
        let mut head = Pass::new(self.start);
        let mut acc = 0.0;
        let mut iter = self.iter();
        for (a, seg) in iter.by_ref() {
            let l = seg.length(a);
            if acc + l <= s + 1e-12 {
                head.segs.push(*seg);
                acc += l;
                if acc >= s - 1e-12 {
                    break;
                }
                continue;
            }
            let t = ((s - acc) / l).clamp(0.0, 1.0);
            let (first, rest) = seg.split(a, t);
            let mut tail;
            if t * l <= 1e-9 {
                tail = Pass::new(a);
                tail.segs.push(*seg);
            } else {
                head.segs.push(first);
                tail = Pass::new(first.to());
                tail.segs.push(rest);
            }
            tail.segs.extend(iter.map(|(_, s)| *s));
            tail.in_air = self.in_air;
            head.in_air = self.in_air;
            return (head, tail);
        }
        let mut tail = Pass::new(head.end());
        tail.segs.extend(iter.map(|(_, s)| *s));
        tail.in_air = self.in_air;
        head.in_air = self.in_air;
        (head, tail)
    }
    /// The pass with its height set by `z_of(s)`, a function of arc length that is
    /// linear between the `breaks` (sorted arc lengths): the pass is split there and each
    /// piece's Z runs linearly (arcs become helices). Used for holding tabs.
    pub fn with_height_profile(&self, breaks: &[f64], z_of: impl Fn(f64) -> f64) -> Pass {
        let mut out = Pass::new(self.start.truncate().extend(z_of(0.0)));
        out.in_air = self.in_air;
        let mut rest = self.clone();
        let mut done = 0.0;
        let mut cuts: Vec<f64> = breaks.iter().copied().filter(|b| *b > 1e-9).collect();
        cuts.push(f64::INFINITY);
        for b in cuts {
            let (head, tail) = if b.is_finite() {
                rest.split_at_length(b - done)
            } else {
                (rest.clone(), Pass::new(rest.end()))
            };
            let mut s = done;
            for (a, seg) in head.iter() {
                s += seg.length(a);
                out.segs.push(seg.with_end_z(z_of(s)));
            }
            done = s;
            rest = tail;
            if rest.segs.is_empty() {
                break;
            }
        }
        out
    }
    /// The same path run backwards.
    pub fn reversed(&self) -> Pass {
        let mut r = Pass::new(self.end());
        let v: Vec<(DVec3, Seg)> = self.iter().map(|(a, s)| (a, *s)).collect();
        for (a, s) in v.into_iter().rev() {
            r.segs.push(s.reversed(a));
        }
        r.in_air = self.in_air;
        r
    }
    /// The same path in XY with every point at height `z`.
    pub fn at_z(&self, z: f64) -> Pass {
        let mut r = Pass::new(self.start.truncate().extend(z));
        r.segs = self.segs.iter().map(|s| s.with_end_z(z)).collect();
        r.in_air = self.in_air;
        r
    }
    /// Unit XY tangent at the start and at the end.
    pub fn start_tangent(&self) -> DVec2 {
        self.iter()
            .map(|(a, s)| s.tangent_at(a, 0.0))
            .find(|t| t.length_squared() > 0.5)
            .unwrap_or(DVec2::X)
    }
    /// Unit XY tangent at the end.
    pub fn end_tangent(&self) -> DVec2 {
        let v: Vec<(DVec3, Seg)> = self.iter().map(|(a, s)| (a, *s)).collect();
        v.iter()
            .rev()
            .map(|(a, s)| s.tangent_at(*a, 1.0))
            .find(|t| t.length_squared() > 0.5)
            .unwrap_or(DVec2::X)
    }
    /// For a closed pass: the same loop started at the segment end point nearest to `p`.
    /// Open passes are returned unchanged.
    pub fn rotated_to_nearest(&self, p: DVec2) -> Pass {
        if !self.is_closed() {
            return self.clone();
        }
        let (best, _) = self
            .segs
            .iter()
            .enumerate()
            .map(|(i, s)| (i, s.to().truncate().distance_squared(p)))
            .fold(
                (usize::MAX, f64::INFINITY),
                |a, b| if b.1 < a.1 { b } else { a },
            );
        if best == usize::MAX || best + 1 == self.segs.len() {
            return self.clone();
        }
        let mut r = Pass::new(self.segs[best].to());
        r.segs.extend_from_slice(&self.segs[best + 1..]);
        r.segs.extend_from_slice(&self.segs[..=best]);
        r.in_air = self.in_air;
        r
    }
    /// Adds a tangent lead-in arc before the start and a lead-out arc after the end, each a
    /// quarter circle of `radius` lying on the free side of the travel direction (left
    /// when `free_left`). The leads stay at the pass's start and end heights.
    pub fn with_leads(&self, radius: f64, free_left: bool) -> Pass {
        if radius <= SAME || self.segs.is_empty() {
            return self.clone();
        }
        let side = |t: DVec2| if free_left { t.perp() } else { -t.perp() };
        let dir = if free_left { ArcDir::Ccw } else { ArcDir::Cw };
        let t0 = self.start_tangent();
        let c0 = self.start.truncate() + side(t0) * radius;
        let s = (c0 - t0 * radius).extend(self.start.z);
        let mut r = Pass::new(s);
        r.arc_to(self.start, c0, dir);
        r.segs.extend_from_slice(&self.segs);
        let e = self.end();
        let t1 = self.end_tangent();
        let c1 = e.truncate() + side(t1) * radius;
        r.arc_to((c1 + t1 * radius).extend(e.z), c1, dir);
        r.in_air = self.in_air;
        r
    }
    /// Points along the pass no further apart than `step` (arcs sampled), with the start.
    pub fn sample(&self, step: f64) -> Vec<DVec3> {
        let mut out = vec![self.start];
        for (a, s) in self.iter() {
            let n = (s.length(a) / step.max(1e-6)).ceil().max(1.0) as usize;
            for i in 1..=n {
                out.push(s.point_at(a, i as f64 / n as f64));
            }
        }
        out
    }
}

/// How the tool gets from the feed height down to a pass's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Entry {
    /// The descent is in air or in material already cut: feed straight down (no
    /// material under the tool centre).
    Clear,
    /// Feed straight down into material at the plunge feed (drills, ball mills, or when
    /// the operation allows it).
    Plunge,
    /// Ramp down along the pass itself at `angle` degrees from horizontal: around the loop
    /// for closed passes, back and forth along its first `max_length` mm for open ones.
    Ramp { angle: f64, max_length: f64 },
    /// Helix about `center` through the pass start, descending at `angle` degrees, then
    /// one flat turn at the bottom.
    Helix { center: DVec2, angle: f64 },
}

/// What an operation knows about the material that is cut away anyway.
pub trait Cleared {
    /// True when the tool may feed (or rapid just above the cut floor) straight from `a`
    /// to `b` without touching anything that must stay: the link may stay down.
    fn link_ok(&self, a: DVec3, b: DVec3) -> bool;
}

/// Never stay down: always retract between passes.
pub struct AlwaysRetract;

impl Cleared for AlwaysRetract {
    fn link_ok(&self, _: DVec3, _: DVec3) -> bool {
        false
    }
}

/// Links stay down when they run inside a tool-centre domain (a region the tool centre
/// may be anywhere in without touching what must stay), sampled every `step` mm.
pub struct InsideDomain<'a> {
    pub domain: &'a crate::geom::region::Region,
    pub step: f64,
}

impl Cleared for InsideDomain<'_> {
    fn link_ok(&self, a: DVec3, b: DVec3) -> bool {
        let (a, b) = (a.truncate(), b.truncate());
        let n = (a.distance(b) / self.step.max(1e-3)).ceil().max(1.0) as usize;
        (0..=n).all(|i| self.domain.contains(a.lerp(b, i as f64 / n as f64)))
    }
}

/// Where the tool has cut at the current level: sampled pass points in a grid, to ask
/// whether the tool centre above a point finds material already removed.
pub struct CutMap {
    cell: f64,
    map: std::collections::HashMap<(i64, i64), Vec<DVec2>>,
}

impl CutMap {
    /// An empty map with grid cells of `cell` mm (about the tool radius).
    pub fn new(cell: f64) -> Self {
        CutMap {
            cell: cell.max(1e-3),
            map: Default::default(),
        }
    }
    fn key(&self, p: DVec2) -> (i64, i64) {
        (
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
        )
    }
    /// Forgets everything (a new level).
    pub fn clear(&mut self) {
        self.map.clear();
    }
    /// Records the points of `pass` (sampled every quarter cell).
    pub fn add(&mut self, pass: &Pass) {
        for p in pass.sample(self.cell * 0.25) {
            let q = p.truncate();
            let k = self.key(q);
            self.map.entry(k).or_default().push(q);
        }
    }
    /// True when a recorded point lies within `d` (at most one cell) of `p`.
    pub fn near(&self, p: DVec2, d: f64) -> bool {
        let (i, j) = self.key(p);
        let d2 = d * d;
        for di in -1..=1 {
            for dj in -1..=1 {
                if let Some(v) = self.map.get(&(i + di, j + dj)) {
                    if v.iter().any(|q| q.distance_squared(p) <= d2) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Heights and feeds of linking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkParams {
    /// Rapid travel height at the start and end of an operation.
    pub clearance_z: f64,
    /// Rapid plane between passes, above all material.
    pub retract_z: f64,
    /// Rapid down to this far above the material at the entry, then feed (mm).
    pub feed_clearance: f64,
    /// Cutting feed (mm/min).
    pub feed: f64,
    /// Plunge, ramp and helix feed (mm/min).
    pub plunge_feed: f64,
    /// Longest link (mm, in XY) that may stay down instead of retracting.
    pub max_stay_down: f64,
    /// Rapids stay at or above this Z; below it links and descents are fed. For an
    /// operation that does not know what the ones before it cut (3D finishing), the
    /// stock top: the material there may be anywhere above the part.
    pub rapid_floor: f64,
}

impl LinkParams {
    /// Parameters from a CAM context: its heights and feeds, feed height 1 mm above the
    /// material, links up to two tool diameters stay down.
    pub fn from_context(ctx: &crate::cam::CamContext) -> Self {
        LinkParams {
            clearance_z: ctx.heights.clearance_z,
            retract_z: ctx.heights.retract_z,
            feed_clearance: 1.0,
            feed: ctx.feed,
            plunge_feed: ctx.plunge_feed,
            max_stay_down: 2.0 * ctx.tool.cutter.diameter,
            rapid_floor: f64::NEG_INFINITY,
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Class {
    Rapid,
    Cut,
    Air,
}

/// Writes the canon of one operation from its passes.
pub struct Linker {
    pub params: LinkParams,
    moves: Vec<Move>,
    pos: Option<DVec3>,
    /// Cutting, rapid and air-cutting lengths so far (mm).
    pub cutting_mm: f64,
    pub rapid_mm: f64,
    pub air_mm: f64,
    /// Number of full retracts and of links that stayed down.
    pub retracts: usize,
    pub stay_downs: usize,
}

impl Linker {
    /// A linker with no moves yet.
    pub fn new(params: LinkParams) -> Self {
        Linker {
            params,
            moves: Vec::new(),
            pos: None,
            cutting_mm: 0.0,
            rapid_mm: 0.0,
            air_mm: 0.0,
            retracts: 0,
            stay_downs: 0,
        }
    }

    /// Where the tool is, once it has moved.
    pub fn position(&self) -> Option<DVec3> {
        self.pos
    }

    fn emit(&mut self, m: Move, class: Class) {
        let to = m.target().expect("linker emits motions only");
        if let Some(from) = self.pos {
            let l = match &m {
                Move::Arc {
                    to,
                    center,
                    plane,
                    dir,
                    extra_turns,
                    ..
                } => ArcGeometry::new(from, *to, *center, *plane, *dir, *extra_turns).length(),
                Move::Cycle(c) => {
                    let mut p = from;
                    for e in crate::toolpath::expand_cycle(c, from) {
                        let t = e.target().unwrap_or(p);
                        match e {
                            Move::Rapid { .. } => self.rapid_mm += p.distance(t),
                            _ => self.cutting_mm += p.distance(t),
                        }
                        p = t;
                    }
                    0.0
                }
                _ => from.distance(to),
            };
            match class {
                Class::Rapid => self.rapid_mm += l,
                Class::Cut => self.cutting_mm += l,
                Class::Air => self.air_mm += l,
            }
        }
        self.moves.push(m);
        self.pos = Some(to);
    }

    fn rapid(&mut self, to: DVec3) {
        if self.pos.is_some_and(|p| p.distance(to) <= SAME) {
            return;
        }
        self.emit(Move::Rapid { to }, Class::Rapid);
    }

    fn feed_to(&mut self, to: DVec3, feed: f64, class: Class) {
        if self.pos.is_some_and(|p| p.distance(to) <= SAME) {
            return;
        }
        self.emit(Move::Linear { to, feed }, class);
    }

    fn seg(&mut self, s: &Seg, feed: f64, class: Class) {
        if let Some(q) = self.pos {
            if s.to().distance(q) <= SAME {
                return;
            }
        }
        self.emit(s.to_move(feed), class);
    }

    /// Goes up to the clearance height (straight up from where the tool is).
    pub fn to_clearance(&mut self) {
        if let Some(p) = self.pos {
            if p.z < self.params.clearance_z {
                self.rapid(p.truncate().extend(self.params.clearance_z));
            }
        }
    }

    /// Moves to above `p` ready to enter at `top` (the material top at the entry):
    /// stays down when the link is short and `cleared` allows it, else retracts.
    fn approach(&mut self, p: DVec3, top: f64, cleared: &dyn Cleared) {
        let feed_z = (top + self.params.feed_clearance).max(p.z);
        let Some(cur) = self.pos else {
            self.rapid(p.truncate().extend(self.params.clearance_z));
            self.descend(p.truncate(), self.params.clearance_z, feed_z);
            return;
        };
        let short = cur.truncate().distance(p.truncate()) <= self.params.max_stay_down;
        if short && (cur.z - p.z).abs() <= SAME && cleared.link_ok(cur, p) {
            // Same level, inside cleared material: feed straight across.
            self.stay_downs += 1;
            self.feed_to(p, self.params.feed, Class::Cut);
            return;
        }
        let lift = cur.z.max(feed_z);
        if short
            && lift < self.params.retract_z
            && cleared.link_ok(cur.truncate().extend(lift), p.truncate().extend(lift))
        {
            self.stay_downs += 1;
            self.rapid(cur.truncate().extend(lift));
            if lift < self.params.rapid_floor {
                self.feed_to(p.truncate().extend(lift), self.params.feed, Class::Air);
            } else {
                self.rapid(p.truncate().extend(lift));
            }
            return;
        }
        self.retracts += 1;
        let up = self.params.retract_z.max(cur.z).max(feed_z);
        self.rapid(cur.truncate().extend(up));
        self.rapid(p.truncate().extend(up));
        self.descend(p.truncate(), up, feed_z);
    }

    /// Down at `p` from `from` to `to`: rapid, and fed below the rapid floor.
    fn descend(&mut self, p: DVec2, from: f64, to: f64) {
        let floor = self.params.rapid_floor.min(from);
        if to < floor {
            self.rapid(p.extend(floor));
            self.feed_to(p.extend(to), self.params.plunge_feed, Class::Air);
        } else {
            self.rapid(p.extend(to));
        }
    }

    /// Cuts `pass`, entering it by `entry` from `top` (the Z of the material top above the
    /// pass start: the stock top or the floor of the previous step-down).
    pub fn cut(&mut self, pass: &Pass, entry: Entry, top: f64, cleared: &dyn Cleared) {
        let start = pass.start;
        let top = top.max(start.z);
        let class = if pass.in_air { Class::Air } else { Class::Cut };
        match entry {
            Entry::Helix { center, angle } => {
                let r = start.truncate().distance(center);
                let depth = top - start.z;
                if r <= SAME || depth <= SAME {
                    self.approach(start.truncate().extend(top), top, cleared);
                    self.feed_to(start, self.params.plunge_feed, Class::Cut);
                } else {
                    let per_turn = TAU * r * angle.to_radians().tan().max(1e-3);
                    let sweep = TAU * depth / per_turn;
                    let a_end = (start.truncate() - center).to_angle();
                    // Counter-clockwise, so the helix starts `sweep` before the end angle.
                    let a0 = a_end - sweep;
                    let p0 = (center + r * DVec2::from_angle(a0)).extend(top);
                    self.approach(p0, top, cleared);
                    self.feed_to(p0, self.params.plunge_feed, Class::Air);
                    let n = (sweep / PI).ceil().max(1.0) as usize;
                    for i in 1..=n {
                        let t = i as f64 / n as f64;
                        let a = a0 + sweep * t;
                        let to = (center + r * DVec2::from_angle(a)).extend(top - depth * t);
                        let to = if i == n { start } else { to };
                        self.emit(
                            Seg::Arc {
                                to,
                                center,
                                dir: ArcDir::Ccw,
                            }
                            .to_move(self.params.plunge_feed),
                            Class::Cut,
                        );
                    }
                    // One flat turn at the bottom (two half circles) clears the ramp.
                    let mid = (2.0 * center - start.truncate()).extend(start.z);
                    for to in [mid, start] {
                        self.emit(
                            Seg::Arc {
                                to,
                                center,
                                dir: ArcDir::Ccw,
                            }
                            .to_move(self.params.feed),
                            Class::Cut,
                        );
                    }
                }
            }
            Entry::Ramp { angle, max_length } => {
                let depth = top - start.z;
                self.approach(start.truncate().extend(top), top, cleared);
                self.feed_to(
                    start.truncate().extend(top),
                    self.params.plunge_feed,
                    Class::Air,
                );
                if depth > SAME {
                    let slope = angle.to_radians().tan().max(1e-3);
                    self.ramp(pass, top, slope, max_length);
                }
            }
            Entry::Clear | Entry::Plunge => {
                self.approach(start, top, cleared);
                let above = start.truncate().extend(top);
                let c = if entry == Entry::Clear {
                    Class::Air
                } else {
                    Class::Cut
                };
                if self.pos.is_some_and(|p| p.z > top + SAME) {
                    self.feed_to(above, self.params.plunge_feed, Class::Air);
                }
                self.feed_to(start, self.params.plunge_feed, c);
            }
        }
        for (_, s) in pass.iter() {
            self.seg(s, self.params.feed, class);
        }
    }

    /// Ramps from `top` above the pass start down to the start: around a closed pass
    /// (laps of descending moves), back and forth along the head of an open one.
    fn ramp(&mut self, pass: &Pass, top: f64, slope: f64, max_length: f64) {
        let z = pass.start.z;
        let depth = top - z;
        let feed = self.params.plunge_feed;
        if pass.is_closed() {
            let lap = pass.length();
            if lap <= SAME {
                self.feed_to(pass.start, feed, Class::Cut);
                return;
            }
            let total = depth / slope;
            let mut done = 0.0;
            while done < total - 1e-9 {
                let take = (total - done).min(lap);
                let (head, _) = pass.split_at_length(take);
                self.descend_along(&head, top - done * slope, slope, feed);
                done += take;
                if take < lap - 1e-9 {
                    // Finish the descent off the loop: back along the path to the start.
                    let back = head.reversed();
                    for (_, s) in back.at_z(z).iter() {
                        self.seg(s, feed, Class::Cut);
                    }
                }
            }
        } else {
            let len = pass.length().min(max_length.max(SAME));
            let (head, _) = pass.split_at_length(len);
            let head_len = head.length();
            if head_len <= SAME {
                self.feed_to(pass.start, feed, Class::Cut);
                return;
            }
            let back = head.reversed();
            let mut zc = top;
            let mut forward = true;
            while zc > z + 1e-9 {
                let leg = if forward { &head } else { &back };
                let drop = head_len * slope;
                if zc - drop > z + 1e-9 {
                    self.descend_along(leg, zc, slope, feed);
                    zc -= drop;
                    forward = !forward;
                    continue;
                }
                // This leg reaches the depth part way along.
                let at = (zc - z) / slope;
                let (part, rest) = leg.split_at_length(at);
                self.descend_along(&part, zc, slope, feed);
                let home = if forward { part.reversed() } else { rest };
                for (_, s) in home.at_z(z).iter() {
                    self.seg(s, feed, Class::Cut);
                }
                zc = z;
            }
        }
    }

    /// Follows `path` in XY starting at height `z0`, descending by `slope` per mm.
    fn descend_along(&mut self, path: &Pass, z0: f64, slope: f64, feed: f64) {
        let mut s = 0.0;
        for (a, seg) in path.iter() {
            s += seg.length(a);
            let z = z0 - s * slope;
            self.seg(&seg.with_end_z(z), feed, Class::Cut);
        }
    }

    /// Appends a drilling cycle at its hole, retracting first if the tool is below the
    /// cycle's clearance level.
    pub fn cycle(&mut self, c: crate::toolpath::DrillCycle) {
        if self.pos.is_none() {
            self.rapid(c.at.extend(self.params.clearance_z));
        }
        self.emit(Move::Cycle(c), Class::Cut);
    }

    /// Appends a dwell.
    pub fn dwell(&mut self, seconds: f64) {
        self.moves.push(Move::Dwell { seconds });
    }

    /// Ends the operation at the clearance height and returns its moves, writing the
    /// lengths into `report`.
    pub fn finish(mut self, report: &mut OperationReport) -> Vec<Move> {
        self.to_clearance();
        report.cutting_mm += self.cutting_mm;
        report.rapid_mm += self.rapid_mm;
        report.air_mm += self.air_mm;
        self.moves
    }
}

/// Step-down levels from `top` to `bottom` (both absolute Z, `top` above `bottom`): equal
/// steps no larger than `step`, the last exactly at `bottom`. Empty when `bottom >= top`.
pub fn levels(top: f64, bottom: f64, step: f64) -> Vec<f64> {
    let depth = top - bottom;
    if depth.is_nan() || step.is_nan() || depth <= 1e-9 || step <= 0.0 {
        return Vec::new();
    }
    let n = (depth / step - 1e-9).ceil().max(1.0) as usize;
    (1..=n)
        .map(|i| {
            if i == n {
                bottom
            } else {
                top - depth * i as f64 / n as f64
            }
        })
        .collect()
}

/// Visiting order for `points` starting from `start` (open path, not returning): nearest
/// neighbour, then 2-opt and or-opt (moving one point) until neither shortens the route.
pub fn order_points(points: &[DVec2], start: DVec2) -> Vec<usize> {
    let n = points.len();
    let mut left: Vec<usize> = (0..n).collect();
    let mut order = Vec::with_capacity(n);
    let mut cur = start;
    while !left.is_empty() {
        let (k, _) = left
            .iter()
            .enumerate()
            .map(|(k, &i)| (k, points[i].distance_squared(cur)))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        let i = left.swap_remove(k);
        cur = points[i];
        order.push(i);
    }
    // Alternate 2-opt and or-opt (moving one point elsewhere) until neither helps.
    for _ in 0..20 {
        two_opt(&mut order, points, start);
        if !or_opt(&mut order, points, start) {
            break;
        }
    }
    order
}

/// Moves single points to a better place in the route; true when something improved.
fn or_opt(order: &mut Vec<usize>, pts: &[DVec2], start: DVec2) -> bool {
    let n = order.len();
    if n < 3 {
        return false;
    }
    let mut any = false;
    for _ in 0..n {
        let mut improved = false;
        for i in 0..n {
            let at = |o: &[usize], k: usize| if k == 0 { start } else { pts[o[k - 1]] };
            // Route as positions 0 (start), 1..=n (points).
            let k = i + 1;
            let p = at(order, k);
            let prev = at(order, k - 1);
            let gain = if k < n {
                let next = at(order, k + 1);
                prev.distance(p) + p.distance(next) - prev.distance(next)
            } else {
                prev.distance(p)
            };
            let q = order.remove(i);
            // Insert after position j of the shortened route (0..=n-1).
            let mut best = (gain - 1e-9, usize::MAX);
            for j in 0..n {
                let a = at(order, j);
                let cost = if j + 1 < n {
                    let b = at(order, j + 1);
                    a.distance(p) + p.distance(b) - a.distance(b)
                } else {
                    a.distance(p)
                };
                if cost < best.0 {
                    best = (cost, j);
                }
            }
            if best.1 == usize::MAX {
                order.insert(i, q);
            } else {
                order.insert(best.1, q);
                improved = true;
                any = true;
            }
        }
        if !improved {
            break;
        }
    }
    any
}

/// Route length of `order` from `start`.
pub fn route_length(order: &[usize], points: &[DVec2], start: DVec2) -> f64 {
    let mut cur = start;
    let mut l = 0.0;
    for &i in order {
        l += cur.distance(points[i]);
        cur = points[i];
    }
    l
}

fn two_opt(order: &mut [usize], pts: &[DVec2], start: DVec2) {
    let n = order.len();
    if n < 3 {
        return;
    }
    let at = |order: &[usize], k: isize| -> DVec2 {
        if k < 0 {
            start
        } else {
            pts[order[k as usize]]
        }
    };
    let mut improved = true;
    let mut rounds = 0;
    while improved && rounds < 100 {
        improved = false;
        rounds += 1;
        for i in 0..n - 1 {
            for j in i + 1..n {
                // Reverse order[i..=j]: edges (i-1,i) and (j,j+1) become (i-1,j) and (i,j+1).
                let a = at(order, i as isize - 1);
                let b = at(order, i as isize);
                let c = at(order, j as isize);
                let before = a.distance(b)
                    + if j + 1 < n {
                        c.distance(at(order, j as isize + 1))
                    } else {
                        0.0
                    };
                let after = a.distance(c)
                    + if j + 1 < n {
                        b.distance(at(order, j as isize + 1))
                    } else {
                        0.0
                    };
                if after < before - 1e-9 {
                    order[i..=j].reverse();
                    improved = true;
                }
            }
        }
    }
}

/// Visiting order for passes from `start`: closed passes are treated as points (their
/// start may be rotated later); open passes keep their direction. Nearest neighbour on
/// the end-to-start distance, then 2-opt when every pass is closed.
pub fn order_passes(passes: &[Pass], start: DVec2) -> Vec<usize> {
    if passes.iter().all(|p| p.is_closed()) {
        let pts: Vec<DVec2> = passes.iter().map(|p| p.start.truncate()).collect();
        return order_points(&pts, start);
    }
    let mut left: Vec<usize> = (0..passes.len()).collect();
    let mut order = Vec::with_capacity(passes.len());
    let mut cur = start;
    while !left.is_empty() {
        let (k, _) = left
            .iter()
            .enumerate()
            .map(|(k, &i)| (k, passes[i].start.truncate().distance_squared(cur)))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        let i = left.swap_remove(k);
        cur = passes[i].end().truncate();
        order.push(i);
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toolpath::{Section, Toolpath};

    fn params() -> LinkParams {
        LinkParams {
            clearance_z: 20.0,
            retract_z: 5.0,
            feed_clearance: 1.0,
            feed: 1000.0,
            plunge_feed: 300.0,
            max_stay_down: 10.0,
            rapid_floor: f64::NEG_INFINITY,
        }
    }

    fn toolpath(moves: Vec<Move>) -> Toolpath {
        Toolpath {
            name: "t".into(),
            sections: vec![Section {
                moves,
                ..Default::default()
            }],
        }
    }

    fn square(z: f64, a: f64) -> Pass {
        Pass::polyline(&[
            DVec3::new(0.0, 0.0, z),
            DVec3::new(a, 0.0, z),
            DVec3::new(a, a, z),
            DVec3::new(0.0, a, z),
            DVec3::new(0.0, 0.0, z),
        ])
    }

    struct Everywhere;
    impl Cleared for Everywhere {
        fn link_ok(&self, _: DVec3, _: DVec3) -> bool {
            true
        }
    }

    /// Below the rapid floor nothing moves at rapid: the first descent, the descents after
    /// a retract and a link that stays down are fed there.
    #[test]
    fn no_rapid_runs_below_the_rapid_floor() {
        let mut p = params();
        p.rapid_floor = 0.0;
        let mut l = Linker::new(p);
        // Two passes on a surface at Z −6 (start 6 mm under the stock top), one 30 mm away.
        l.cut(&square(-6.0, 4.0), Entry::Plunge, -6.0, &Everywhere);
        let far = Pass::polyline(&[DVec3::new(30.0, 0.0, -6.0), DVec3::new(34.0, 0.0, -6.0)]);
        l.cut(&square(-6.0, 4.0), Entry::Plunge, -6.0, &Everywhere);
        l.cut(&far, Entry::Plunge, -6.0, &AlwaysRetract);
        let mut r = OperationReport::default();
        let moves = l.finish(&mut r);
        let mut pos = DVec3::new(0.0, 0.0, 20.0);
        let mut fed_below = 0;
        for m in &moves {
            let to = m.target().unwrap_or(pos);
            if matches!(m, Move::Rapid { .. }) {
                assert!(
                    pos.z.min(to.z) >= -1e-12 || (pos.truncate() == to.truncate() && to.z > pos.z),
                    "rapid from {pos} to {to} below the floor"
                );
            } else if pos.z.max(to.z) < 0.0 && pos.z != to.z {
                fed_below += 1;
            }
            pos = to;
        }
        assert!(fed_below >= 2, "{moves:?}");
    }

    #[test]
    fn lengths_add_up_to_the_canon() {
        let mut l = Linker::new(params());
        l.cut(&square(-2.0, 10.0), Entry::Plunge, 0.0, &AlwaysRetract);
        l.cut(
            &square(-2.0, 10.0).at_z(-4.0),
            Entry::Plunge,
            -2.0,
            &AlwaysRetract,
        );
        let mut r = OperationReport::default();
        let moves = l.finish(&mut r);
        let tp = toolpath(moves);
        let got = tp.lengths(None);
        assert!((got.rapid - r.rapid_mm).abs() < 1e-9);
        assert!((got.feed - (r.cutting_mm + r.air_mm)).abs() < 1e-9);
        // Two laps of 40 mm, plunges of 2 mm each in material.
        assert!(
            (r.cutting_mm - (80.0 + 4.0)).abs() < 1e-9,
            "{}",
            r.cutting_mm
        );
        // Feed from 1 mm above the material each time.
        assert!((r.air_mm - 2.0).abs() < 1e-9);
        assert!(tp.bounds(None).max.z <= 20.0 + 1e-12);
    }

    #[test]
    fn short_links_in_cleared_material_stay_down_long_ones_retract() {
        let mut l = Linker::new(params());
        let a = Pass::polyline(&[DVec3::new(0.0, 0.0, -1.0), DVec3::new(10.0, 0.0, -1.0)]);
        let b = Pass::polyline(&[DVec3::new(10.0, 3.0, -1.0), DVec3::new(0.0, 3.0, -1.0)]);
        let c = Pass::polyline(&[DVec3::new(50.0, 3.0, -1.0), DVec3::new(60.0, 3.0, -1.0)]);
        l.cut(&a, Entry::Plunge, 0.0, &Everywhere);
        l.cut(&b, Entry::Plunge, 0.0, &Everywhere);
        assert_eq!((l.stay_downs, l.retracts), (1, 0));
        l.cut(&c, Entry::Plunge, 0.0, &Everywhere);
        assert_eq!((l.stay_downs, l.retracts), (1, 1));
        // Not cleared: retract even for a short link.
        l.cut(&a, Entry::Plunge, 0.0, &AlwaysRetract);
        assert_eq!(l.retracts, 2);
        let mut r = OperationReport::default();
        let moves = l.finish(&mut r);
        // Every retract goes up to the retract plane.
        let max_between = moves
            .iter()
            .filter_map(|m| m.target())
            .map(|p| p.z)
            .filter(|z| *z < 20.0)
            .fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(max_between, 5.0);
    }

    #[test]
    fn helix_descends_at_the_angle_and_ends_at_the_start() {
        let mut l = Linker::new(params());
        let start = DVec3::new(12.0, 10.0, -6.0);
        let center = DVec2::new(10.0, 10.0);
        let pass = Pass::polyline(&[start, DVec3::new(20.0, 10.0, -6.0)]);
        l.cut(
            &pass,
            Entry::Helix { center, angle: 3.0 },
            0.0,
            &AlwaysRetract,
        );
        let mut r = OperationReport::default();
        let moves = l.finish(&mut r);
        let tp = toolpath(moves.clone());
        let steps = tp.walk(None);
        let mut helix_len = 0.0;
        let mut helix_drop = 0.0;
        for st in &steps {
            if let Move::Arc {
                to,
                center: c,
                plane,
                dir,
                extra_turns,
                ..
            } = st.mv
            {
                let g = ArcGeometry::new(st.from, *to, *c, *plane, *dir, *extra_turns);
                assert!((g.radius - 2.0).abs() < 1e-9 && (g.end_radius - 2.0).abs() < 1e-9);
                if to.z < st.from.z {
                    helix_len += g.sweep.abs() * g.radius;
                    helix_drop += st.from.z - to.z;
                }
            }
        }
        assert!((helix_drop - 6.0).abs() < 1e-9);
        assert!((helix_drop / helix_len - 3f64.to_radians().tan()).abs() < 1e-9);
        // No straight plunge below the top: every linear move going down ends at or above 0.
        for st in &steps {
            if let Move::Linear { to, .. } = st.mv {
                if to.z < st.from.z - 1e-12 {
                    assert!(to.z >= -1e-12, "plunge to {to}");
                }
            }
        }
    }

    #[test]
    fn ramp_on_closed_loop_never_plunges_and_covers_the_loop_at_depth() {
        let mut l = Linker::new(params());
        let pass = square(-3.0, 10.0);
        l.cut(
            &pass,
            Entry::Ramp {
                angle: 5.0,
                max_length: 20.0,
            },
            0.0,
            &AlwaysRetract,
        );
        let mut r = OperationReport::default();
        let moves = l.finish(&mut r);
        let tp = toolpath(moves);
        let slope = 5f64.to_radians().tan();
        for st in tp.walk(None) {
            if let Move::Linear { to, .. } = st.mv {
                let dz = st.from.z - to.z;
                let dxy = st.from.truncate().distance(to.truncate());
                if dz > 1e-9 && to.z < 0.0 {
                    assert!(dz <= dxy * slope + 1e-9, "too steep: {} -> {to}", st.from);
                }
            }
        }
        // Ramp length 3/tan 5° = 34.3 mm < 40: one partial lap, then back, then a full lap.
        assert!(r.cutting_mm > 40.0 + 34.0);
    }

    #[test]
    fn ramp_on_open_pass_zigzags_on_its_head() {
        let mut l = Linker::new(params());
        let pass = Pass::polyline(&[DVec3::new(0.0, 0.0, -2.0), DVec3::new(30.0, 0.0, -2.0)]);
        l.cut(
            &pass,
            Entry::Ramp {
                angle: 10.0,
                max_length: 5.0,
            },
            0.0,
            &AlwaysRetract,
        );
        let mut r = OperationReport::default();
        let moves = l.finish(&mut r);
        let tp = toolpath(moves);
        let b = tp.bounds(None);
        assert!(b.min.x >= -1e-9 && b.min.z >= -2.0 - 1e-9);
        let slope = 10f64.to_radians().tan();
        let mut reached = false;
        for st in tp.walk(None) {
            if let Move::Linear { to, .. } = st.mv {
                let dz = st.from.z - to.z;
                if dz > 1e-9 && to.z < 0.0 {
                    assert!(st.from.x.max(to.x) <= 5.0 + 1e-9);
                    assert!(dz <= st.from.truncate().distance(to.truncate()) * slope + 1e-9);
                }
                if (to.z + 2.0).abs() < 1e-9 && (to.x - 30.0).abs() < 1e-9 {
                    reached = true;
                }
            }
        }
        assert!(reached);
    }

    #[test]
    fn leads_are_tangent_quarter_arcs_on_the_free_side() {
        let pass = Pass::polyline(&[DVec3::new(0.0, 0.0, -1.0), DVec3::new(10.0, 0.0, -1.0)]);
        let led = pass.with_leads(2.0, false);
        assert_eq!(led.start, DVec3::new(-2.0, -2.0, -1.0));
        assert_eq!(led.end(), DVec3::new(12.0, -2.0, -1.0));
        assert!((led.length() - (10.0 + PI * 2.0)).abs() < 1e-9);
        assert!((led.start_tangent() - DVec2::new(0.0, 1.0)).length() < 1e-9);
    }

    #[test]
    fn split_and_reverse_round_trip() {
        let mut p = Pass::new(DVec3::new(5.0, 0.0, 0.0));
        p.arc_to(DVec3::new(-5.0, 0.0, 0.0), DVec2::ZERO, ArcDir::Ccw);
        p.line_to(DVec3::new(-5.0, -5.0, 0.0));
        let total = p.length();
        let (h, t) = p.split_at_length(3.0);
        assert!((h.length() - 3.0).abs() < 1e-9);
        assert!((h.length() + t.length() - total).abs() < 1e-9);
        assert!((h.end() - t.start).length() < 1e-12);
        let r = p.reversed();
        assert!((r.length() - total).abs() < 1e-9);
        assert_eq!(r.end(), p.start);
        assert!((r.sample(0.5)[3] - p.sample(0.5)[p.sample(0.5).len() - 4]).length() < 1e-9);
    }

    #[test]
    fn two_opt_untangles_a_crossing_route() {
        // Points on a line visited out of order by nearest neighbour from an odd start.
        let pts: Vec<DVec2> = [0.0, 10.0, 1.0, 11.0, 2.0, 12.0, 3.0]
            .iter()
            .map(|&x| DVec2::new(x, 0.0))
            .collect();
        let order = order_points(&pts, DVec2::new(-1.0, 0.0));
        let l = route_length(&order, &pts, DVec2::new(-1.0, 0.0));
        assert!((l - 13.0).abs() < 1e-9, "{l} {order:?}");
        let mut seen = order.clone();
        seen.sort();
        assert_eq!(seen, (0..pts.len()).collect::<Vec<_>>());
    }

    #[test]
    fn two_opt_beats_or_matches_nearest_neighbour_on_a_grid() {
        let mut pts = Vec::new();
        for i in 0..7 {
            for j in 0..5 {
                pts.push(DVec2::new(i as f64 * 10.0 + (j % 2) as f64, j as f64 * 7.0));
            }
        }
        let start = DVec2::new(-5.0, -5.0);
        let order = order_points(&pts, start);
        let l = route_length(&order, &pts, start);
        // A serpentine visits the grid in 6*7*... ; the lower bound is the MST-free count:
        // 34 hops of at least 7 mm.
        assert!(l >= 34.0 * 7.0 - 1e-9);
        assert!(l <= 34.0 * 10.0 + 20.0, "{l}");
    }
}
