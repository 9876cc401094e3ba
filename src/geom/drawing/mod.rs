//! 2D drawings (DXF, SVG) as machining geometry: shapes of lines and bulge arcs, each with
//! its layer and colour, chained end to end and nested into [`Region`]s.
//!
//! A loader ([`dxf`], [`svg`]) turns every entity into one [`Shape`] in millimetres:
//! lines, arcs and circles exactly (arcs as bulges), splines, ellipses and Béziers sampled
//! within a quarter of the tolerance and fitted by the one arc fitter
//! ([`crate::geom::arcfit`]) within half of it. [`Drawing::from_pieces`] then drops
//! zero-length segments, joins open shapes of the same layer and colour end to end where
//! their ends lie within the join tolerance (nearest end first, through a grid of
//! tolerance-sized cells), closes a chain whose ends meet, and says where each chain that
//! stays open starts and ends. [`Drawing::region`] nests the closed shapes of a selection
//! into one region (a shape inside another is an island, by nesting depth), reading a
//! self-crossing outline by the non-zero rule with a warning naming it.
//!
//! Transforms (block inserts, SVG `transform`s, the job's setup) keep arcs true when they
//! are similarities (rotation, uniform scale, mirror, which flips each bulge's sign);
//! any other affine map flattens arcs and refits them.

pub mod dxf;
pub mod svg;

use super::arcfit::{fit_path, ArcFitOptions};
use super::region::{boolean, Contour, Region, Segment, Vertex};
use super::{Aabb2, DVec2};
use crate::error::{Error, Result};
use glam::DAffine2;
use std::collections::HashMap;
use std::path::Path;

/// The colour of a shape as the file gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Color {
    /// A DXF AutoCAD Color Index (1..=255).
    Aci(u8),
    /// A 24-bit colour (SVG, DXF true colour).
    Rgb([u8; 3]),
}

impl Color {
    /// The colour's RGB value: ACI 1–7 are red, yellow, green, cyan, blue, magenta and
    /// white; other ACI numbers have no RGB here.
    pub fn rgb(self) -> Option<[u8; 3]> {
        match self {
            Color::Rgb(c) => Some(c),
            Color::Aci(i) => match i {
                1 => Some([255, 0, 0]),
                2 => Some([255, 255, 0]),
                3 => Some([0, 255, 0]),
                4 => Some([0, 255, 255]),
                5 => Some([0, 0, 255]),
                6 => Some([255, 0, 255]),
                7 => Some([255, 255, 255]),
                _ => None,
            },
        }
    }
}

impl std::fmt::Display for Color {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Color::Aci(i) => write!(f, "ACI {i}"),
            Color::Rgb([r, g, b]) => write!(f, "#{r:02x}{g:02x}{b:02x}"),
        }
    }
}

/// One shape of a drawing: an open or closed chain of lines and arcs in millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// The vertices; the segment starting at each is a line or a bulge arc (see
    /// [`Vertex::bulge`]). A closed shape's last vertex connects back to its first; an
    /// open shape's last bulge is unused.
    pub vertices: Vec<Vertex>,
    pub closed: bool,
    pub layer: String,
    pub color: Option<Color>,
    /// Centre and radius when the shape is a whole circle (a DXF CIRCLE, an SVG circle).
    pub circle: Option<(DVec2, f64)>,
    /// Where it came from, for messages: entity kind and handle, or element id.
    pub source: String,
}

impl Shape {
    /// An open or closed shape without circle or colour.
    pub fn new(vertices: Vec<Vertex>, closed: bool, layer: &str, source: String) -> Self {
        Shape {
            vertices,
            closed,
            layer: layer.to_string(),
            color: None,
            circle: None,
            source,
        }
    }

    /// The circle of radius `r` around `c` as a closed shape of two half arcs.
    pub fn circle(c: DVec2, r: f64, layer: &str, source: String) -> Self {
        let mut s = Shape::new(Contour::circle(c, r).vertices, true, layer, source);
        s.circle = Some((c, r));
        s
    }

    /// The segments in order (a closed shape's last one returns to the start).
    pub fn segments(&self) -> impl Iterator<Item = Segment> + '_ {
        let n = self.vertices.len();
        let count = match (self.closed, n) {
            (_, 0 | 1) => 0,
            (true, _) => n,
            (false, _) => n - 1,
        };
        (0..count).map(move |i| {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            Segment::from_bulge(a.p, b.p, a.bulge)
        })
    }

    /// Total length (mm).
    pub fn length(&self) -> f64 {
        self.segments().map(|s| s.length()).sum()
    }

    /// First and last point.
    pub fn ends(&self) -> Option<(DVec2, DVec2)> {
        Some((self.vertices.first()?.p, self.vertices.last()?.p))
    }

    /// The closed shape as a loop.
    pub fn contour(&self) -> Contour {
        Contour::from_vertices(self.vertices.clone())
    }

    /// Bounds, arcs included.
    pub fn bounds(&self) -> Aabb2 {
        let mut b = Aabb2::EMPTY;
        if self.vertices.len() == 1 {
            b.grow(self.vertices[0].p);
        }
        for s in self.segments() {
            let mut pts = Vec::new();
            s.flatten_into(f64::INFINITY, &mut pts);
            pts.push(s.start());
            if let Segment::Arc { center, .. } = s {
                // Extreme points of the arc's circle that the arc passes.
                let r = s.radius();
                for d in [DVec2::X, DVec2::Y, -DVec2::X, -DVec2::Y] {
                    let p = center + d * r;
                    if s.distance_to(p) < 1e-9 * r.max(1.0) {
                        pts.push(p);
                    }
                }
            }
            for p in pts {
                b.grow(p);
            }
        }
        b
    }

    /// The shape mapped by `m`: arcs kept when `m` is a similarity, else flattened within
    /// `tolerance / 4` and refitted within `tolerance / 2`.
    pub fn transformed(&self, m: &DAffine2, tolerance: f64) -> Shape {
        let mut out = self.clone();
        let (x, y) = (m.matrix2.x_axis, m.matrix2.y_axis);
        let det = m.matrix2.determinant();
        let similar = (x.length() - y.length()).abs() <= 1e-9 * x.length().max(1e-300)
            && x.dot(y).abs() <= 1e-9 * x.length_squared().max(1e-300)
            && det.abs() > 0.0;
        if similar || !self.segments().any(|s| matches!(s, Segment::Arc { .. })) {
            let flip = if det < 0.0 { -1.0 } else { 1.0 };
            for v in &mut out.vertices {
                v.p = m.transform_point2(v.p);
                v.bulge *= flip;
            }
            if let Some((c, r)) = self.circle {
                out.circle = similar.then(|| (m.transform_point2(c), r * x.length()));
            }
            return out;
        }
        let mut pts = Vec::new();
        for s in self.segments() {
            s.flatten_into(tolerance * 0.25, &mut pts);
        }
        if !self.closed {
            pts.extend(self.vertices.last().map(|v| v.p));
        }
        let pts: Vec<DVec2> = pts.into_iter().map(|p| m.transform_point2(p)).collect();
        out.vertices = fit_points(&pts, self.closed, tolerance);
        out.circle = None;
        out
    }

    /// The shape with its direction reversed.
    pub fn reversed(&self) -> Shape {
        let mut out = self.clone();
        out.vertices = reverse_vertices(&self.vertices, self.closed);
        out
    }
}

/// Vertices of the same path run backwards (bulges negated and shifted to the segment's
/// new start).
fn reverse_vertices(v: &[Vertex], closed: bool) -> Vec<Vertex> {
    let n = v.len();
    if closed {
        Contour::from_vertices(v.to_vec()).reversed().vertices
    } else {
        (0..n)
            .map(|j| Vertex {
                p: v[n - 1 - j].p,
                bulge: if j + 1 < n { -v[n - 2 - j].bulge } else { 0.0 },
            })
            .collect()
    }
}

/// Lines and arcs through `points` within `tolerance / 2` (the one arc fitter), as
/// vertices (an open path ends with its last point).
pub fn fit_points(points: &[DVec2], closed: bool, tolerance: f64) -> Vec<Vertex> {
    let segs = fit_path(points, closed, &ArcFitOptions::new(tolerance * 0.5));
    let mut v: Vec<Vertex> = segs
        .iter()
        .map(|s| Vertex {
            p: s.start(),
            bulge: s.bulge(),
        })
        .collect();
    if !closed {
        if let Some(s) = segs.last() {
            v.push(Vertex::line(s.end()));
        }
    }
    v
}

/// Most points sampled for one curve before it is refused.
pub const MAX_CURVE_POINTS: usize = 200_000;

/// Samples the curve `f` over `[t0, t1]` so that the polyline lies within `tolerance / 4`
/// of it (each interval halved until its midpoint and quarter points lie that close to
/// the chord, starting from `min_pieces` equal intervals) and fits lines and arcs to it
/// within `tolerance / 2`. `None` when the curve needs more than [`MAX_CURVE_POINTS`]
/// points or is not finite.
pub fn fit_curve(
    f: &dyn Fn(f64) -> DVec2,
    t0: f64,
    t1: f64,
    min_pieces: usize,
    closed: bool,
    tolerance: f64,
) -> Option<Vec<Vertex>> {
    let tol = tolerance * 0.25;
    let mut pts = vec![f(t0)];
    let n = min_pieces.clamp(1, MAX_CURVE_POINTS);
    let mut stack: Vec<(f64, f64, DVec2, DVec2, u32)> = Vec::new();
    for i in (0..n).rev() {
        let (a, b) = (
            t0 + (t1 - t0) * i as f64 / n as f64,
            t0 + (t1 - t0) * (i + 1) as f64 / n as f64,
        );
        stack.push((a, b, f(a), f(b), 0));
    }
    while let Some((a, b, pa, pb, depth)) = stack.pop() {
        if !(pa.is_finite() && pb.is_finite()) {
            return None;
        }
        let far = [0.25, 0.5, 0.75].iter().any(|&s| {
            let q = f(a + (b - a) * s);
            Segment::Line { a: pa, b: pb }.distance_to(q) > tol
        });
        if far && depth < 40 && (b - a).abs() > 1e-12 * (t1 - t0).abs() {
            let m = 0.5 * (a + b);
            let pm = f(m);
            stack.push((m, b, pm, pb, depth + 1));
            stack.push((a, m, pa, pm, depth + 1));
        } else {
            pts.push(pb);
            if pts.len() > MAX_CURVE_POINTS {
                return None;
            }
        }
    }
    if closed {
        pts.pop();
    }
    Some(fit_points(&pts, closed, tolerance))
}

/// How a drawing is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadOptions {
    /// Largest deviation (mm) of fitted curves (splines, ellipses, Béziers) from the true
    /// curve.
    pub tolerance: f64,
    /// Ends closer than this (mm) are joined.
    pub join_tolerance: f64,
    /// Millimetres per drawing unit when the file does not say (DXF `$INSUNITS` 0).
    pub unitless_scale: f64,
    /// Most shapes a drawing may produce (block inserts multiply them) before it is refused.
    pub max_shapes: usize,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            tolerance: 0.01,
            join_tolerance: 0.01,
            unitless_scale: 1.0,
            max_shapes: 5_000_000,
        }
    }
}

/// Coordinates beyond this (mm, a kilometre) mean the units are wrong: refused.
pub const MAX_COORDINATE: f64 = 1e6;

/// A loaded drawing: its shapes after chaining, and what the loader had to say.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Drawing {
    pub shapes: Vec<Shape>,
    /// Skipped entities, dropped segments, open chains: each naming entity or layer.
    pub warnings: Vec<String>,
    /// What the file said its units were, e.g. "mm (INSUNITS 4)".
    pub units: String,
}

/// Lists past this many of one kind are cut short in warnings.
const LISTED: usize = 10;

impl Drawing {
    /// The drawing from a loader's raw pieces: zero-length segments dropped, open
    /// pieces of one layer and colour joined within `join_tolerance`, chains whose ends
    /// meet closed, open chains and dropped pieces reported.
    pub fn from_pieces(
        pieces: Vec<Shape>,
        mut warnings: Vec<String>,
        units: String,
        join_tolerance: f64,
    ) -> Drawing {
        let join = join_tolerance.max(1e-9);
        let mut zero = Vec::new();
        let mut kept = Vec::with_capacity(pieces.len());
        for mut s in pieces {
            let before = s.vertices.len();
            clean(&mut s, 1e-9);
            if s.vertices.len() < before {
                zero.push((s.source.clone(), s.layer.clone(), before - s.vertices.len()));
            }
            if s.vertices.len() < 2
                || (s.closed && s.vertices.len() == 2 && s.vertices.iter().all(|v| v.bulge == 0.0))
            {
                if s.vertices.len() < 2 {
                    continue;
                }
                s.closed = false;
            }
            kept.push(s);
        }
        if !zero.is_empty() {
            let n: usize = zero.iter().map(|z| z.2).sum();
            let list: Vec<String> = zero
                .iter()
                .take(LISTED)
                .map(|(s, l, _)| format!("{s} on layer `{l}`"))
                .collect();
            warnings.push(format!(
                "{n} zero-length segment(s) dropped: {}{}",
                list.join(", "),
                more(zero.len())
            ));
        }
        let (mut shapes, open) = chain(kept, join);
        if !open.is_empty() {
            let list: Vec<String> = open
                .iter()
                .take(LISTED)
                .map(|&i| {
                    let s = &shapes[i];
                    let (a, b) = s.ends().unwrap_or_default();
                    format!(
                        "layer `{}` from ({:.3}, {:.3}) to ({:.3}, {:.3}), starting at {}",
                        s.layer, a.x, a.y, b.x, b.y, s.source
                    )
                })
                .collect();
            warnings.push(format!(
                "{} open chain(s) could not be closed within {join} mm: {}{}",
                open.len(),
                list.join("; "),
                more(open.len())
            ));
        }
        shapes.iter_mut().for_each(|s| {
            if s.closed {
                if let Some(l) = s.vertices.last() {
                    if s.vertices.len() > 1 && (l.p - s.vertices[0].p).length() <= 1e-9 {
                        s.vertices.pop();
                    }
                }
            }
        });
        Drawing {
            shapes,
            warnings,
            units,
        }
    }

    /// The layers that hold shapes, sorted.
    pub fn layers(&self) -> Vec<&str> {
        let mut l: Vec<&str> = self.shapes.iter().map(|s| s.layer.as_str()).collect();
        l.sort_unstable();
        l.dedup();
        l
    }

    /// Bounds of all shapes.
    pub fn bounds(&self) -> Aabb2 {
        let mut b = Aabb2::EMPTY;
        for s in &self.shapes {
            let sb = s.bounds();
            if !sb.is_empty() {
                b.grow(sb.min);
                b.grow(sb.max);
            }
        }
        b
    }

    /// The drawing mapped by `m` (see [`Shape::transformed`]).
    pub fn transformed(&self, m: &DAffine2, tolerance: f64) -> Drawing {
        Drawing {
            shapes: self
                .shapes
                .iter()
                .map(|s| s.transformed(m, tolerance))
                .collect(),
            warnings: self.warnings.clone(),
            units: self.units.clone(),
        }
    }

    /// The closed shapes among `shapes` nested into one region (islands by nesting depth);
    /// a self-crossing outline is read by the non-zero rule and a warning names it.
    pub fn region(shapes: &[&Shape], tolerance: f64, warnings: &mut Vec<String>) -> Region {
        let mut loops = Vec::new();
        for s in shapes.iter().filter(|s| s.closed) {
            let c = s.contour();
            let pts = c.to_polyline(tolerance);
            match crossing(&pts) {
                Some(p) => {
                    warnings.push(format!(
                        "{} on layer `{}` crosses itself near ({:.3}, {:.3}); it was read by the non-zero rule",
                        s.source, s.layer, p.x, p.y
                    ));
                    loops.extend(boolean::union_polylines(std::slice::from_ref(&pts)).into_loops());
                }
                None => loops.push(c),
            }
        }
        Region::from_loops(loops)
    }
}

/// What one layer of a drawing holds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LayerReport {
    pub layer: String,
    pub closed: usize,
    pub open: usize,
    pub circles: usize,
    /// Total length of its shapes (mm).
    pub length_mm: f64,
    /// Area of its closed shapes nested into a region (mm²).
    pub area_mm2: f64,
}

/// A drawing's measures, layer by layer (for `swarf info`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DrawingReport {
    pub units: String,
    /// [[x0, y0], [x1, y1]] in mm.
    pub bounds: [[f64; 2]; 2],
    pub layers: Vec<LayerReport>,
    pub warnings: Vec<String>,
}

impl Drawing {
    /// The drawing's measures; areas nest closed shapes within `tolerance`.
    pub fn report(&self, tolerance: f64) -> DrawingReport {
        let b = self.bounds();
        let mut warnings = self.warnings.clone();
        let layers = self
            .layers()
            .into_iter()
            .map(|l| {
                let shapes: Vec<&Shape> = self.shapes.iter().filter(|s| s.layer == l).collect();
                LayerReport {
                    layer: l.to_string(),
                    closed: shapes.iter().filter(|s| s.closed).count(),
                    open: shapes.iter().filter(|s| !s.closed).count(),
                    circles: shapes.iter().filter(|s| s.circle.is_some()).count(),
                    length_mm: shapes.iter().map(|s| s.length()).sum(),
                    area_mm2: Drawing::region(&shapes, tolerance, &mut warnings).area(),
                }
            })
            .collect();
        DrawingReport {
            units: self.units.clone(),
            bounds: if b.is_empty() {
                [[0.0; 2]; 2]
            } else {
                [b.min.to_array(), b.max.to_array()]
            },
            layers,
            warnings,
        }
    }
}

fn more(n: usize) -> String {
    if n > LISTED {
        format!(" and {} more", n - LISTED)
    } else {
        String::new()
    }
}

/// Drops vertices closer than `eps` to the one before (a closed shape's last one also to
/// the first).
fn clean(s: &mut Shape, eps: f64) {
    let mut out: Vec<Vertex> = Vec::with_capacity(s.vertices.len());
    for v in s.vertices.drain(..) {
        match out.last_mut() {
            Some(l) if (l.p - v.p).length() <= eps => {
                // keep the later vertex's bulge: the zero-length segment is gone
                l.bulge = v.bulge;
            }
            _ => out.push(v),
        }
    }
    if s.closed && out.len() > 1 && (out[0].p - out[out.len() - 1].p).length() <= eps {
        out.pop();
    }
    s.vertices = out;
}

/// The first point where two non-adjacent edges of the closed polyline cross, checked
/// for loops up to 20,000 points (larger ones are taken as they are).
fn crossing(pts: &[DVec2]) -> Option<DVec2> {
    let n = pts.len();
    if !(4..=20_000).contains(&n) {
        return None;
    }
    // Sort edges by min x and sweep, so a long simple loop costs far less than n².
    let mut edges: Vec<(f64, f64, usize)> = (0..n)
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            (a.x.min(b.x), a.x.max(b.x), i)
        })
        .collect();
    edges.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (k, &(_, xmax, i)) in edges.iter().enumerate() {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        for &(xmin2, _, j) in &edges[k + 1..] {
            if xmin2 > xmax {
                break;
            }
            let d = i.abs_diff(j);
            if d <= 1 || d == n - 1 {
                continue;
            }
            let (c, e) = (pts[j], pts[(j + 1) % n]);
            let d1 = (b - a).perp_dot(c - a);
            let d2 = (b - a).perp_dot(e - a);
            let d3 = (e - c).perp_dot(a - c);
            let d4 = (e - c).perp_dot(b - c);
            if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
                return Some(c + (e - c) * (d1 / (d1 - d2)));
            }
        }
    }
    None
}

type Cell = (i64, i64);

fn cell(p: DVec2, size: f64) -> Cell {
    ((p.x / size).floor() as i64, (p.y / size).floor() as i64)
}

/// Joins open shapes of the same layer and colour whose ends lie within `tol`; returns
/// all shapes and the indices of those that stayed open.
fn chain(pieces: Vec<Shape>, tol: f64) -> (Vec<Shape>, Vec<usize>) {
    let mut out = Vec::new();
    let mut open_idx = Vec::new();
    let mut open: Vec<Shape> = Vec::new();
    for s in pieces {
        if s.closed {
            out.push(s);
        } else {
            open.push(s);
        }
    }
    // ends[cell] = (piece, at_end)
    let mut grid: HashMap<Cell, Vec<(usize, bool)>> = HashMap::new();
    for (i, s) in open.iter().enumerate() {
        let (a, b) = s.ends().expect("open pieces have two vertices");
        grid.entry(cell(a, tol)).or_default().push((i, false));
        grid.entry(cell(b, tol)).or_default().push((i, true));
    }
    let mut used = vec![false; open.len()];
    let find = |p: DVec2, used: &[bool], me: &Shape| -> Option<(usize, bool)> {
        let (cx, cy) = cell(p, tol);
        let mut best: Option<(f64, usize, bool)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &(j, at_end) in grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let t = &open[j];
                    if used[j] || t.layer != me.layer || t.color != me.color {
                        continue;
                    }
                    let q = if at_end {
                        t.vertices[t.vertices.len() - 1].p
                    } else {
                        t.vertices[0].p
                    };
                    let d = (q - p).length();
                    if d <= tol && best.is_none_or(|b| d < b.0) {
                        best = Some((d, j, at_end));
                    }
                }
            }
        }
        best.map(|b| (b.1, b.2))
    };
    for i in 0..open.len() {
        if used[i] {
            continue;
        }
        used[i] = true;
        let mut cur = open[i].clone();
        let mut pieces = 1usize;
        for _pass in 0..2 {
            loop {
                let end = cur.vertices[cur.vertices.len() - 1].p;
                let start = cur.vertices[0].p;
                if pieces > 1 && (end - start).length() <= tol {
                    break;
                }
                let Some((j, at_end)) = find(end, &used, &cur) else {
                    break;
                };
                used[j] = true;
                pieces += 1;
                let next = if at_end {
                    reverse_vertices(&open[j].vertices, false)
                } else {
                    open[j].vertices.clone()
                };
                let last = cur.vertices.len() - 1;
                cur.vertices[last].bulge = next[0].bulge;
                cur.vertices.extend_from_slice(&next[1..]);
            }
            cur.vertices = reverse_vertices(&cur.vertices, false);
        }
        let (a, b) = cur.ends().expect("two vertices");
        if (a - b).length() <= tol && (cur.vertices.len() > 2 || cur.vertices[0].bulge != 0.0) {
            // The closing vertex coincides with the first within the tolerance.
            cur.vertices.pop();
            cur.closed = true;
            out.push(cur);
        } else {
            open_idx.push(out.len());
            out.push(cur);
        }
    }
    (out, open_idx)
}

/// Loads a drawing by its extension (`.dxf`, `.svg`); errors name the file.
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Drawing> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
    load_bytes(&bytes, path, opts)
}

/// Whether `path` names a drawing (DXF or SVG, by its extension) rather than a model.
pub fn is_drawing(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    ext.eq_ignore_ascii_case("dxf") || ext.eq_ignore_ascii_case("svg")
}

/// Loads a drawing from its bytes; `path` gives the kind (by extension) and names errors.
pub fn load_bytes(bytes: &[u8], path: &Path, opts: &LoadOptions) -> Result<Drawing> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let d = match ext.as_str() {
        "dxf" => dxf::read(bytes, opts),
        "svg" => svg::read(bytes, opts),
        _ => Err(
            Error::unsupported(format!("`.{ext}` is not a drawing swarf reads"))
                .hint("drawings are DXF (.dxf) or SVG (.svg)"),
        ),
    }
    .map_err(|e| e.in_file(path))?;
    Ok(d)
}

/// Checks that every coordinate of `shapes` is finite and within [`MAX_COORDINATE`].
pub(crate) fn check_extent(shapes: &[Shape], units: &str) -> Result<()> {
    for s in shapes {
        for v in &s.vertices {
            if !(v.p.is_finite() && v.bulge.is_finite()) || v.p.abs().max_element() > MAX_COORDINATE
            {
                return Err(Error::invalid(format!(
                    "{} on layer `{}` lies at ({:.6e}, {:.6e}) mm, beyond a kilometre from the origin (units: {units})",
                    s.source, s.layer, v.p.x, v.p.y
                ))
                .hint("check the drawing's units; a part for a milling machine is far smaller"));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(a: [f64; 2], b: [f64; 2], src: &str) -> Shape {
        Shape::new(
            vec![Vertex::line(DVec2::from(a)), Vertex::line(DVec2::from(b))],
            false,
            "0",
            src.into(),
        )
    }

    #[test]
    fn four_lines_in_any_order_and_direction_close_a_square() {
        let pieces = vec![
            line([10.0, 0.0], [10.0, 10.0], "a"),
            line([0.0, 10.0], [0.0, 0.0], "b"),
            line([10.0, 10.0 + 0.004], [0.0, 10.0], "c"),
            line([10.0, 0.0], [0.0, 0.0], "d"),
        ];
        let d = Drawing::from_pieces(pieces, vec![], "mm".into(), 0.01);
        assert_eq!(d.shapes.len(), 1, "{:?}", d.warnings);
        assert!(d.shapes[0].closed);
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
        let r = Drawing::region(&[&d.shapes[0]], 0.01, &mut vec![]);
        assert!((r.area() - 100.0).abs() < 0.05, "{}", r.area());
    }

    #[test]
    fn a_gap_wider_than_the_tolerance_stays_open_and_is_reported_with_its_ends() {
        let pieces = vec![
            line([0.0, 0.0], [5.0, 0.0], "LINE #1"),
            line([5.1, 0.0], [9.0, 0.0], "LINE #2"),
        ];
        let d = Drawing::from_pieces(pieces, vec![], "mm".into(), 0.01);
        assert_eq!(d.shapes.len(), 2);
        assert_eq!(d.warnings.len(), 1);
        assert!(d.warnings[0].contains("2 open chain"), "{}", d.warnings[0]);
        assert!(
            d.warnings[0].contains("(5.000, 0.000)"),
            "{}",
            d.warnings[0]
        );
    }

    #[test]
    fn reversing_an_open_arc_path_keeps_its_geometry() {
        let s = Shape::new(
            vec![
                Vertex {
                    p: DVec2::new(1.0, 0.0),
                    bulge: (std::f64::consts::PI / 8.0).tan(),
                },
                Vertex {
                    p: DVec2::new(0.0, 1.0),
                    bulge: 0.0,
                },
                Vertex::line(DVec2::new(-1.0, 1.0)),
            ],
            false,
            "0",
            "x".into(),
        );
        let r = s.reversed();
        assert!((r.length() - s.length()).abs() < 1e-12);
        let (sa, ra): (Vec<_>, Vec<_>) = (s.segments().collect(), r.segments().collect());
        assert!((sa[0].point_at(0.5) - ra[1].point_at(0.5)).length() < 1e-12);
    }
}
