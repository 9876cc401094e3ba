//! Planar regions made of lines and arcs: the one 2D area type of swarf.
//!
//! A [`Region`] is a set of closed, non-overlapping loops ([`Contour`]s): **outer loops
//! counter-clockwise (positive area), holes clockwise (negative area)**, nested to any
//! depth (an island inside a hole inside an outer is another counter-clockwise outer).
//! Every loop is a list of [`Vertex`]es; the segment that starts at a vertex is a line
//! when its `bulge` is zero and a circular arc otherwise (bulge = tan(θ/4), θ the signed
//! sweep, positive counter-clockwise — the DXF/cavalier_contours convention). The last
//! vertex connects back to the first.
//!
//! # API in brief
//! - Build: [`Contour::from_points`], [`Contour::from_vertices`], [`Contour::rectangle`],
//!   [`Contour::circle`], [`Contour::rounded_rectangle`]; [`Region::from_loops`] (orients
//!   loops by nesting depth, so input orientation does not matter), [`Region::from_contour`],
//!   [`Region::from_polylines`].
//! - Measure: [`Region::area`], [`Region::perimeter`], [`Region::contains`],
//!   [`Region::bounds`], per loop [`Contour::signed_area`], [`Contour::perimeter`],
//!   [`Contour::winding_number`], [`Contour::segments`] (each a [`Segment::Line`] or
//!   [`Segment::Arc`] with its centre, ready to become a canon move).
//! - Structure: [`Region::loops`], [`Region::outers`], [`Region::holes`],
//!   [`Region::faces`] (each outer with its own holes).
//! - Offset: [`Region::offset`] (`d > 0` grows the material outward, `d < 0` shrinks it;
//!   round joins are true arcs), built on cavalier_contours, with open and zero-area
//!   results filtered out.
//! - Booleans: [`Region::union`], [`Region::difference`], [`Region::intersection`],
//!   [`Region::xor`] (see the `boolean` submodule; arcs are flattened within a tolerance).
//! - Convert: [`Region::to_polylines`] / [`Contour::to_polyline`] flatten arcs within a
//!   chordal tolerance; [`Region::from_polylines`] goes back (lines only; see
//!   `geom::arcfit` to recover arcs).

use super::{Aabb2, DVec2, EPS};
use cavalier_contours::polyline::{PlineCreation, PlineSource, PlineSourceMut, Polyline};
use std::collections::HashMap;
use std::f64::consts::PI;

pub mod boolean;
pub mod offset;

/// Loops whose absolute area is below this (mm²) are dropped from offset and boolean
/// results as degenerate slivers.
pub const MIN_LOOP_AREA: f64 = 1e-9;

/// One vertex of a loop: its position and the bulge of the segment that starts here.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Vertex {
    pub p: DVec2,
    /// tan(θ/4) of the segment starting here; 0 for a line, > 0 counter-clockwise arc,
    /// < 0 clockwise arc, ±1 a half circle.
    pub bulge: f64,
}

impl Vertex {
    /// A vertex starting a straight segment.
    pub fn line(p: DVec2) -> Self {
        Vertex { p, bulge: 0.0 }
    }
}

/// One segment of a loop, with everything a toolpath needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    /// A straight line from `a` to `b`.
    Line { a: DVec2, b: DVec2 },
    /// A circular arc from `a` to `b` around `center`, counter-clockwise when `ccw`.
    Arc {
        a: DVec2,
        b: DVec2,
        center: DVec2,
        ccw: bool,
    },
}

impl Segment {
    /// The segment from `a` to `b` with the given bulge (see [`Vertex::bulge`]).
    pub fn from_bulge(a: DVec2, b: DVec2, bulge: f64) -> Segment {
        if bulge.abs() < 1e-12 || (b - a).length() < EPS {
            return Segment::Line { a, b };
        }
        let chord = b - a;
        let mid = (a + b) * 0.5;
        let left = DVec2::new(-chord.y, chord.x);
        // distance from the chord's midpoint to the centre, along the left normal
        let s = (1.0 - bulge * bulge) / (4.0 * bulge);
        Segment::Arc {
            a,
            b,
            center: mid + left * s,
            ccw: bulge > 0.0,
        }
    }
    /// Start point.
    pub fn start(&self) -> DVec2 {
        match *self {
            Segment::Line { a, .. } | Segment::Arc { a, .. } => a,
        }
    }
    /// End point.
    pub fn end(&self) -> DVec2 {
        match *self {
            Segment::Line { b, .. } | Segment::Arc { b, .. } => b,
        }
    }
    /// Radius of an arc (infinite for a line).
    pub fn radius(&self) -> f64 {
        match *self {
            Segment::Line { .. } => f64::INFINITY,
            Segment::Arc { a, center, .. } => (a - center).length(),
        }
    }
    /// Signed sweep angle of an arc in radians (positive counter-clockwise, in (-2π, 2π));
    /// 0 for a line.
    pub fn sweep(&self) -> f64 {
        match *self {
            Segment::Line { .. } => 0.0,
            Segment::Arc { a, b, center, ccw } => {
                // The angle from a to b, in (−π, π], then the way the arc turns.
                let (u, v) = (a - center, b - center);
                let t = u.perp_dot(v).atan2(u.dot(v));
                if ccw && t <= 0.0 {
                    t + 2.0 * PI
                } else if !ccw && t >= 0.0 {
                    t - 2.0 * PI
                } else {
                    t
                }
            }
        }
    }
    /// Length of the segment.
    pub fn length(&self) -> f64 {
        match *self {
            Segment::Line { a, b } => (b - a).length(),
            Segment::Arc { .. } => self.radius() * self.sweep().abs(),
        }
    }
    /// Point at parameter `t` in [0, 1] (by angle for arcs).
    pub fn point_at(&self, t: f64) -> DVec2 {
        match *self {
            Segment::Line { a, b } => a + (b - a) * t,
            Segment::Arc { a, center, .. } => {
                center + (a - center).rotate(DVec2::from_angle(self.sweep() * t))
            }
        }
    }
    /// Bulge of the segment (0 for a line).
    pub fn bulge(&self) -> f64 {
        (self.sweep() / 4.0).tan()
    }
    /// Unit tangent at parameter `t` (direction of travel).
    pub fn tangent_at(&self, t: f64) -> DVec2 {
        match *self {
            Segment::Line { a, b } => (b - a).normalize_or_zero(),
            Segment::Arc { center, ccw, .. } => {
                let r = self.point_at(t) - center;
                let tan = DVec2::new(-r.y, r.x).normalize_or_zero();
                if ccw {
                    tan
                } else {
                    -tan
                }
            }
        }
    }
    /// Points along the segment, excluding the start and including the end, so that the
    /// chords stay within `tolerance` of an arc.
    pub fn flatten_into(&self, tolerance: f64, out: &mut Vec<DVec2>) {
        match *self {
            Segment::Line { b, .. } => out.push(b),
            Segment::Arc { b, .. } => {
                let n = arc_steps(self.radius(), self.sweep(), tolerance);
                for i in 1..n {
                    out.push(self.point_at(i as f64 / n as f64));
                }
                out.push(b);
            }
        }
    }
    /// Distance from `p` to the segment.
    pub fn distance_to(&self, p: DVec2) -> f64 {
        match *self {
            Segment::Line { a, b } => segment_distance(p, a, b),
            Segment::Arc { a, b, center, .. } => {
                let r = self.radius();
                let v = p - center;
                if v.length() > EPS && self.angle_within(v) {
                    (v.length() - r).abs()
                } else {
                    (p - a).length().min((p - b).length())
                }
            }
        }
    }
    /// Whether the direction `v` from the centre lies within the arc's sweep, by the
    /// sides of its end directions: counter-clockwise from the start s to the end e, `v`
    /// is within an arc of at most half a turn when it lies left of s and right of e,
    /// and within a longer one when it lies either way (an arc whose ends meet is a
    /// whole turn).
    fn angle_within(&self, v: DVec2) -> bool {
        let Segment::Arc { a, b, center, ccw } = *self else {
            return false;
        };
        let (s, e) = if ccw {
            (a - center, b - center)
        } else {
            (b - center, a - center)
        };
        let (left_of_s, right_of_e) = (s.perp_dot(v) >= 0.0, v.perp_dot(e) >= 0.0);
        if s.perp_dot(e) > 0.0 {
            left_of_s && right_of_e
        } else {
            left_of_s || right_of_e
        }
    }
}

/// Number of chords for an arc of radius `r` and sweep `sweep` so the sagitta stays
/// within `tolerance` (at least 1, at most 4096).
pub fn arc_steps(r: f64, sweep: f64, tolerance: f64) -> usize {
    let tol = tolerance.max(1e-9);
    if !r.is_finite() || r <= tol {
        return 1.max((sweep.abs() / (PI / 2.0)).ceil() as usize);
    }
    let max_step = 2.0 * (1.0 - tol / r).clamp(-1.0, 1.0).acos();
    ((sweep.abs() / max_step.max(1e-6)).ceil() as usize).clamp(1, 4096)
}

/// A closed loop of lines and arcs.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Contour {
    pub vertices: Vec<Vertex>,
}

impl Contour {
    /// A loop of straight segments through `points` (closing back to the first).
    pub fn from_points(points: impl IntoIterator<Item = DVec2>) -> Self {
        Contour {
            vertices: points.into_iter().map(Vertex::line).collect(),
        }
    }
    /// A loop from vertices with bulges.
    pub fn from_vertices(vertices: Vec<Vertex>) -> Self {
        Contour { vertices }
    }
    /// The axis-aligned rectangle `min`..`max`, counter-clockwise.
    pub fn rectangle(min: DVec2, max: DVec2) -> Self {
        Contour::from_points([min, DVec2::new(max.x, min.y), max, DVec2::new(min.x, max.y)])
    }
    /// A circle of radius `r` around `c`, counter-clockwise (two half-circle arcs).
    pub fn circle(c: DVec2, r: f64) -> Self {
        Contour::from_vertices(vec![
            Vertex {
                p: c - DVec2::new(r, 0.0),
                bulge: 1.0,
            },
            Vertex {
                p: c + DVec2::new(r, 0.0),
                bulge: 1.0,
            },
        ])
    }
    /// The rectangle `min`..`max` with its four corners rounded to radius `r`,
    /// counter-clockwise (`r` is clamped to half the smaller side).
    pub fn rounded_rectangle(min: DVec2, max: DVec2, r: f64) -> Self {
        let r = r.min((max.x - min.x) / 2.0).min((max.y - min.y) / 2.0);
        if r <= EPS {
            return Contour::rectangle(min, max);
        }
        let q = (PI / 8.0).tan(); // bulge of a quarter circle
        let v = |x: f64, y: f64, bulge: f64| Vertex {
            p: DVec2::new(x, y),
            bulge,
        };
        Contour::from_vertices(vec![
            v(min.x + r, min.y, 0.0),
            v(max.x - r, min.y, q),
            v(max.x, min.y + r, 0.0),
            v(max.x, max.y - r, q),
            v(max.x - r, max.y, 0.0),
            v(min.x + r, max.y, q),
            v(min.x, max.y - r, 0.0),
            v(min.x, min.y + r, q),
        ])
    }
    /// Number of vertices (= number of segments).
    pub fn len(&self) -> usize {
        self.vertices.len()
    }
    /// Whether the loop has no vertices.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }
    /// The loop's segments in order.
    pub fn segments(&self) -> impl Iterator<Item = Segment> + '_ {
        let n = self.vertices.len();
        (0..n).map(move |i| {
            let v = self.vertices[i];
            Segment::from_bulge(v.p, self.vertices[(i + 1) % n].p, v.bulge)
        })
    }
    /// Whether any segment is an arc.
    pub fn has_arcs(&self) -> bool {
        self.vertices.iter().any(|v| v.bulge != 0.0)
    }
    /// Signed area: positive when counter-clockwise.
    pub fn signed_area(&self) -> f64 {
        let n = self.vertices.len();
        if n < 2 {
            return 0.0;
        }
        let o = self.vertices[0].p;
        let mut a = 0.0;
        for i in 0..n {
            let v = self.vertices[i];
            let p0 = v.p - o;
            let p1 = self.vertices[(i + 1) % n].p - o;
            a += 0.5 * p0.perp_dot(p1);
            if v.bulge != 0.0 {
                let s = Segment::from_bulge(v.p, self.vertices[(i + 1) % n].p, v.bulge);
                let (r, th) = (s.radius(), s.sweep());
                if r.is_finite() {
                    a += 0.5 * r * r * (th - th.sin());
                }
            }
        }
        a
    }
    /// Whether the loop is counter-clockwise (positive area).
    pub fn is_ccw(&self) -> bool {
        self.signed_area() > 0.0
    }
    /// Total length of the loop.
    pub fn perimeter(&self) -> f64 {
        self.segments().fold(0.0, |a, s| a + s.length())
    }
    /// The loop traversed the other way (arcs keep their shape).
    pub fn reversed(&self) -> Contour {
        let n = self.vertices.len();
        let mut out = Vec::with_capacity(n);
        for i in (0..n).rev() {
            // the segment from i+1 back to i carries the negated bulge of segment i
            out.push(Vertex {
                p: self.vertices[(i + 1) % n].p,
                bulge: -self.vertices[i].bulge,
            });
        }
        Contour { vertices: out }
    }
    /// Winding number of the loop around `p` (0 outside; +1 inside a counter-clockwise
    /// loop, −1 inside a clockwise one). Points on the boundary give either value.
    pub fn winding_number(&self, p: DVec2) -> i32 {
        let n = self.vertices.len();
        let mut w = 0;
        for i in 0..n {
            let v = self.vertices[i];
            let a = v.p;
            let b = self.vertices[(i + 1) % n].p;
            // chord crossing (the standard winding number of the chord polygon)
            if a.y <= p.y {
                if b.y > p.y && (b - a).perp_dot(p - a) > 0.0 {
                    w += 1;
                }
            } else if b.y <= p.y && (b - a).perp_dot(p - a) < 0.0 {
                w -= 1;
            }
            // correction for the circular segment between chord and arc
            if v.bulge != 0.0 {
                if let Segment::Arc { center, .. } = Segment::from_bulge(a, b, v.bulge) {
                    let r = (a - center).length();
                    let side = (b - a).perp_dot(p - a);
                    let on_bulge_side = if v.bulge > 0.0 {
                        side < 0.0
                    } else {
                        side > 0.0
                    };
                    if on_bulge_side && (p - center).length() < r {
                        w += if v.bulge > 0.0 { 1 } else { -1 };
                    }
                }
            }
        }
        w
    }
    /// Bounding box (exact, arcs included).
    pub fn bounds(&self) -> Aabb2 {
        let mut b = Aabb2::EMPTY;
        for s in self.segments() {
            b.grow(s.start());
            if let Segment::Arc { center, .. } = s {
                let r = s.radius();
                for dir in [DVec2::X, DVec2::Y, -DVec2::X, -DVec2::Y] {
                    if s.angle_within(dir) {
                        b.grow(center + dir * r);
                    }
                }
            }
        }
        b
    }
    /// The loop as points (no repeat of the first at the end), arcs flattened so that no
    /// chord strays more than `tolerance` from its arc.
    pub fn to_polyline(&self, tolerance: f64) -> Vec<DVec2> {
        let mut out = Vec::with_capacity(self.vertices.len());
        for s in self.segments() {
            s.flatten_into(tolerance, &mut out);
        }
        // the last pushed point is the first vertex again
        out.pop();
        if let Some(first) = self.vertices.first() {
            out.insert(0, first.p);
        }
        out
    }
    /// Shortest distance from `p` to the loop.
    pub fn distance_to(&self, p: DVec2) -> f64 {
        self.segments()
            .map(|s| s.distance_to(p))
            .fold(f64::INFINITY, f64::min)
    }
    /// The loop moved by `d`.
    pub fn translated(&self, d: DVec2) -> Contour {
        Contour {
            vertices: self
                .vertices
                .iter()
                .map(|v| Vertex {
                    p: v.p + d,
                    bulge: v.bulge,
                })
                .collect(),
        }
    }
    /// Removes consecutive vertices closer than `eps` (keeping the first's bulge) and,
    /// for straight runs, vertices collinear within `eps`.
    pub fn cleaned(&self, eps: f64) -> Contour {
        let mut out: Vec<Vertex> = Vec::with_capacity(self.vertices.len());
        for v in &self.vertices {
            if let Some(last) = out.last() {
                if (last.p - v.p).length() <= eps {
                    continue;
                }
            }
            out.push(*v);
        }
        while out.len() > 1 && (out[0].p - out[out.len() - 1].p).length() <= eps {
            out.pop();
        }
        // drop collinear middle points of straight runs
        let mut changed = true;
        while changed && out.len() > 3 {
            changed = false;
            let n = out.len();
            let mut keep = vec![true; n];
            let mut i = 0;
            while i < n {
                let prev = out[(i + n - 1) % n];
                let cur = out[i];
                let next = out[(i + 1) % n];
                if prev.bulge == 0.0 && cur.bulge == 0.0 && keep[(i + n - 1) % n] {
                    let d = next.p - prev.p;
                    let l = d.length();
                    if l > eps && (d.perp_dot(cur.p - prev.p) / l).abs() <= eps && {
                        let t = (cur.p - prev.p).dot(d) / (l * l);
                        (0.0..=1.0).contains(&t)
                    } {
                        keep[i] = false;
                        changed = true;
                        i += 1; // never drop two neighbours in one pass
                    }
                }
                i += 1;
            }
            let mut k = keep.iter();
            out.retain(|_| *k.next().unwrap_or(&true));
        }
        Contour { vertices: out }
    }
    /// Converts to a closed cavalier_contours polyline.
    pub(crate) fn to_pline(&self) -> Polyline<f64> {
        let mut pl = Polyline::with_capacity(self.vertices.len(), true);
        for v in &self.vertices {
            pl.add(v.p.x, v.p.y, v.bulge);
        }
        pl
    }
    /// Converts from a cavalier_contours polyline (its closedness is the caller's check).
    pub(crate) fn from_pline(pl: &Polyline<f64>) -> Contour {
        Contour {
            vertices: pl
                .iter_vertexes()
                .map(|v| Vertex {
                    p: DVec2::new(v.x, v.y),
                    bulge: v.bulge,
                })
                .collect(),
        }
    }
}

/// One outer loop with the holes directly inside it.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    /// Counter-clockwise.
    pub outer: Contour,
    /// Clockwise.
    pub holes: Vec<Contour>,
}

impl Face {
    /// Area of the outer minus its holes.
    pub fn area(&self) -> f64 {
        self.outer.signed_area() + self.holes.iter().map(|h| h.signed_area()).sum::<f64>()
    }
    /// The face as a region of its own.
    pub fn to_region(&self) -> Region {
        let mut loops = vec![self.outer.clone()];
        loops.extend(self.holes.iter().cloned());
        Region { loops }
    }
}

/// A planar area: outer loops (counter-clockwise) and holes (clockwise), lines and arcs.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Region {
    loops: Vec<Contour>,
}

impl Region {
    /// The empty region.
    pub fn new() -> Self {
        Region::default()
    }
    /// A region of one loop (oriented counter-clockwise whatever its input orientation).
    pub fn from_contour(c: Contour) -> Self {
        Region::from_loops(vec![c])
    }
    /// A region from non-crossing loops in any orientation: each loop is made an outer
    /// (counter-clockwise) or a hole (clockwise) by how many other loops enclose it (even
    /// → outer, odd → hole). Loops with fewer than two vertices or no area are dropped.
    pub fn from_loops(loops: Vec<Contour>) -> Self {
        let loops: Vec<Contour> = loops
            .into_iter()
            .filter(|c| c.len() >= 2 && c.signed_area().abs() > MIN_LOOP_AREA)
            .collect();
        let depth = nesting(&loops).0;
        let loops = loops
            .into_iter()
            .zip(depth)
            .map(|(c, d)| {
                let want_ccw = d % 2 == 0;
                if c.is_ccw() == want_ccw {
                    c
                } else {
                    c.reversed()
                }
            })
            .collect();
        Region { loops }
    }
    /// A region from loops already oriented (outers counter-clockwise, holes clockwise)
    /// and known not to cross: no check, no reorientation.
    pub fn from_oriented_loops(loops: Vec<Contour>) -> Self {
        Region { loops }
    }
    /// The axis-aligned rectangle `min`..`max`.
    pub fn rectangle(min: DVec2, max: DVec2) -> Self {
        Region::from_contour(Contour::rectangle(min, max))
    }
    /// The disc of radius `r` around `c`.
    pub fn circle(c: DVec2, r: f64) -> Self {
        Region::from_contour(Contour::circle(c, r))
    }
    /// A region from point loops in any orientation (see [`Region::from_loops`]).
    pub fn from_polylines(polylines: impl IntoIterator<Item = Vec<DVec2>>) -> Self {
        Region::from_loops(polylines.into_iter().map(Contour::from_points).collect())
    }
    /// All loops: outers counter-clockwise, holes clockwise.
    pub fn loops(&self) -> &[Contour] {
        &self.loops
    }
    /// Takes the loops out.
    pub fn into_loops(self) -> Vec<Contour> {
        self.loops
    }
    /// The outer (counter-clockwise) loops.
    pub fn outers(&self) -> impl Iterator<Item = &Contour> {
        self.loops.iter().filter(|c| c.is_ccw())
    }
    /// The hole (clockwise) loops.
    pub fn holes(&self) -> impl Iterator<Item = &Contour> {
        self.loops.iter().filter(|c| !c.is_ccw())
    }
    /// Whether the region has no loops.
    pub fn is_empty(&self) -> bool {
        self.loops.is_empty()
    }
    /// Each outer loop with the holes directly inside it (islands inside those holes are
    /// faces of their own).
    pub fn faces(&self) -> Vec<Face> {
        let (_, parent) = nesting(&self.loops);
        let mut faces: Vec<Face> = Vec::new();
        let mut face_of = vec![usize::MAX; self.loops.len()];
        for (i, c) in self.loops.iter().enumerate() {
            if c.is_ccw() {
                face_of[i] = faces.len();
                faces.push(Face {
                    outer: c.clone(),
                    holes: Vec::new(),
                });
            }
        }
        for (i, c) in self.loops.iter().enumerate() {
            if !c.is_ccw() {
                if let Some(p) = parent[i] {
                    if face_of[p] != usize::MAX {
                        faces[face_of[p]].holes.push(c.clone());
                    }
                }
            }
        }
        faces
    }
    /// Area (outers minus holes).
    pub fn area(&self) -> f64 {
        self.loops.iter().fold(0.0, |a, c| a + c.signed_area())
    }
    /// Total length of all loops.
    pub fn perimeter(&self) -> f64 {
        self.loops.iter().fold(0.0, |a, c| a + c.perimeter())
    }
    /// Whether `p` lies inside the region (boundary points may go either way).
    pub fn contains(&self, p: DVec2) -> bool {
        self.winding_number(p) > 0
    }
    /// Sum of the loops' winding numbers around `p`: 1 inside, 0 outside.
    pub fn winding_number(&self, p: DVec2) -> i32 {
        self.loops
            .iter()
            .filter(|c| {
                let b = c.bounds();
                p.x >= b.min.x && p.x <= b.max.x && p.y >= b.min.y && p.y <= b.max.y
            })
            .map(|c| c.winding_number(p))
            .sum()
    }
    /// Shortest distance from `p` to the region's boundary.
    pub fn boundary_distance(&self, p: DVec2) -> f64 {
        self.loops
            .iter()
            .map(|c| c.distance_to(p))
            .fold(f64::INFINITY, f64::min)
    }
    /// Bounding box.
    pub fn bounds(&self) -> Aabb2 {
        self.loops
            .iter()
            .fold(Aabb2::EMPTY, |b, c| b.union(&c.bounds()))
    }
    /// Number of segments in all loops.
    pub fn segment_count(&self) -> usize {
        self.loops.iter().map(|c| c.len()).sum()
    }
    /// The loops as point lists with arcs flattened within `tolerance`; orientation kept.
    pub fn to_polylines(&self, tolerance: f64) -> Vec<Vec<DVec2>> {
        self.loops
            .iter()
            .map(|c| c.to_polyline(tolerance))
            .collect()
    }
    /// The region moved by `d`.
    pub fn translated(&self, d: DVec2) -> Region {
        Region {
            loops: self.loops.iter().map(|c| c.translated(d)).collect(),
        }
    }
    /// The region grown by `d` (`d > 0`: outward — outers grow, holes shrink; `d < 0`:
    /// inward) with round joins as true arcs. Islands and holes that meet merge; parts
    /// that vanish are gone. Open and zero-area results of the offsetter are dropped.
    /// See the `offset` submodule for how runs of short lines are handled and how the
    /// result is checked.
    pub fn offset(&self, d: f64) -> Region {
        offset::offset(self, d, &offset::OffsetOptions::default())
    }
}

/// For each loop: its nesting depth (how many other loops contain it) and its immediate
/// parent (the smallest loop containing it).
fn nesting(loops: &[Contour]) -> (Vec<usize>, Vec<Option<usize>>) {
    let n = loops.len();
    let bounds: Vec<Aabb2> = loops.iter().map(|c| c.bounds()).collect();
    let areas: Vec<f64> = loops.iter().map(|c| c.signed_area().abs()).collect();
    let mut depth = vec![0usize; n];
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for i in 0..n {
        // a test point strictly on the loop: the midpoint of its first segment
        let probe = loops[i]
            .segments()
            .next()
            .map(|s| s.point_at(0.5))
            .unwrap_or(DVec2::ZERO);
        for j in 0..n {
            if i == j || areas[j] <= areas[i] {
                continue;
            }
            let bj = &bounds[j];
            let bi = &bounds[i];
            if bi.min.x < bj.min.x - EPS
                || bi.min.y < bj.min.y - EPS
                || bi.max.x > bj.max.x + EPS
                || bi.max.y > bj.max.y + EPS
            {
                continue;
            }
            if loops[j].winding_number(probe) != 0 {
                depth[i] += 1;
                if parent[i].is_none_or(|p| areas[j] < areas[p]) {
                    parent[i] = Some(j);
                }
            }
        }
    }
    (depth, parent)
}

/// Distance from `p` to the line segment `a`–`b`.
pub fn segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    segment_nearest(p, a, b).0.sqrt()
}

/// The squared distance from `p` to the line segment `a`–`b` (its root is
/// [`segment_distance`], to the bit) and the parameter of the nearest point.
#[inline]
pub fn segment_nearest(p: DVec2, a: DVec2, b: DVec2) -> (f64, f64) {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.distance_squared(a + ab * t), t)
}

/// The sides of closed polylines filed on a grid of square cells, each under every cell
/// its box touches: the sides near a point are those of its cell and the eight round it.
pub struct SegmentGrid {
    cell: f64,
    buckets: HashMap<(i64, i64), Vec<(DVec2, DVec2)>>,
}

impl SegmentGrid {
    /// The sides of `loops` (each closed: its last point joins its first), on cells of
    /// `cell` mm (at least 1 µm).
    pub fn new<'a>(loops: impl IntoIterator<Item = &'a [DVec2]>, cell: f64) -> SegmentGrid {
        let mut grid = SegmentGrid {
            cell: cell.max(1e-3),
            buckets: HashMap::new(),
        };
        for lp in loops {
            for k in 0..lp.len() {
                let (a, b) = (lp[k], lp[(k + 1) % lp.len()]);
                let (lo, hi) = (grid.key(a.min(b)), grid.key(a.max(b)));
                for i in lo.0..=hi.0 {
                    for j in lo.1..=hi.1 {
                        grid.buckets.entry((i, j)).or_default().push((a, b));
                    }
                }
            }
        }
        grid
    }

    fn key(&self, p: DVec2) -> (i64, i64) {
        (
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
        )
    }

    /// The least distance from `p` to the sides filed near it (infinite for none): exact
    /// whenever some side lies within a cell of `p`.
    pub fn near_distance(&self, p: DVec2) -> f64 {
        let (i, j) = self.key(p);
        let mut best = f64::INFINITY;
        for di in -1..=1 {
            for dj in -1..=1 {
                if let Some(v) = self.buckets.get(&(i + di, j + dj)) {
                    for &(a, b) in v {
                        best = best.min(segment_distance(p, a, b));
                    }
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_area_perimeter_and_containment() {
        let r = Region::rectangle(DVec2::ZERO, DVec2::new(10.0, 5.0));
        assert!((r.area() - 50.0).abs() < 1e-12);
        assert!((r.perimeter() - 30.0).abs() < 1e-12);
        assert!(r.contains(DVec2::new(1.0, 1.0)));
        assert!(!r.contains(DVec2::new(11.0, 1.0)));
    }

    #[test]
    fn circle_is_exact() {
        let c = Contour::circle(DVec2::new(1.0, 2.0), 3.0);
        assert!((c.signed_area() - PI * 9.0).abs() < 1e-9);
        assert!((c.perimeter() - 2.0 * PI * 3.0).abs() < 1e-9);
        assert_eq!(c.winding_number(DVec2::new(1.0, 4.9)), 1);
        assert_eq!(c.winding_number(DVec2::new(1.0, 5.1)), 0);
        assert_eq!(c.reversed().winding_number(DVec2::new(1.0, 4.9)), -1);
        assert!((c.reversed().signed_area() + PI * 9.0).abs() < 1e-9);
        let b = c.bounds();
        assert!((b.min - DVec2::new(-2.0, -1.0)).length() < 1e-9);
        assert!((b.max - DVec2::new(4.0, 5.0)).length() < 1e-9);
    }

    #[test]
    fn rounded_rectangle_area() {
        let c = Contour::rounded_rectangle(DVec2::ZERO, DVec2::new(40.0, 30.0), 5.0);
        let expect = 40.0 * 30.0 - (4.0 - PI) * 25.0;
        assert!((c.signed_area() - expect).abs() < 1e-9);
    }

    #[test]
    fn square_offsets_outward_and_inward() {
        let (a, r) = (10.0, 2.0);
        let sq = Region::rectangle(DVec2::ZERO, DVec2::splat(a));
        let out = sq.offset(r);
        assert_eq!(out.loops().len(), 1);
        assert!((out.area() - (a * a + 4.0 * a * r + PI * r * r)).abs() < 1e-6);
        let inn = sq.offset(-r);
        assert!((inn.area() - (a - 2.0 * r).powi(2)).abs() < 1e-6);
        assert!(sq.offset(-6.0).is_empty());
    }

    #[test]
    fn nesting_orients_loops() {
        let outer = Contour::rectangle(DVec2::ZERO, DVec2::splat(10.0)).reversed();
        let hole = Contour::rectangle(DVec2::splat(2.0), DVec2::splat(8.0));
        let island = Contour::rectangle(DVec2::splat(4.0), DVec2::splat(6.0)).reversed();
        let r = Region::from_loops(vec![hole, island, outer]);
        assert!((r.area() - (100.0 - 36.0 + 4.0)).abs() < 1e-12);
        assert_eq!(r.outers().count(), 2);
        assert_eq!(r.holes().count(), 1);
        let faces = r.faces();
        assert_eq!(faces.len(), 2);
        assert!(faces
            .iter()
            .any(|f| f.holes.len() == 1 && (f.area() - 64.0).abs() < 1e-12));
        assert!(r.contains(DVec2::splat(5.0)));
        assert!(!r.contains(DVec2::splat(3.0)));
        assert!(r.contains(DVec2::splat(1.0)));
    }
}
