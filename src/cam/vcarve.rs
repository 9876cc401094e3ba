//! V-carving: cut a closed shape with a V-bit whose depth follows the shape's local width.
//!
//! The tool tip runs along the shape's medial axis (the centres of the largest discs that
//! fit inside it). At a point `p` whose distance to the boundary is `r` the tip goes
//! `(r − t/2) / tan(α/2)` deep (α the included angle, t the flat tip's diameter), so the
//! cone's edge at the stock top meets the boundary exactly: every point of the path cuts
//! to the walls and never past them, narrow strokes shallow and wide ones deep, sharp
//! corners to their tips.
//!
//! **How.** The region's loops are sampled at `sample` spacing and triangulated
//! (constrained Delaunay, [`crate::geom::triangulate`]). The circumcentres of the inside
//! triangles, joined across shared inside edges, trace the medial axis; a triangle with two
//! boundary edges (an ear, at a corner) reaches on to the corner itself. Branches whose
//! cut lies wholly inside the cone of the junction they grow from (`|p − j| + r(p) ≤
//! r(j)`: the sampling's own noise, or the radii of a circle) add nothing and are pruned.
//! Depths come from the exact distance to the boundary at each point, so sampling only
//! moves the path, never the walls.
//!
//! Job parameters (`kind = "vcarve"`):
//! - the shape: `layer` / `color` (the job's drawing, see [`crate::cam::area::Selection`];
//!   every closed shape when neither is given) or `region = { ... }`.
//! - `top` (absolute Z): default the stock top.
//! - `max_depth` (mm): deepest cut. Where the shape is wider, a pass along the boundary
//!   offset in by the cone's reach at that depth cuts the walls; the floor between keeps
//!   the ridges of the V-bit for a flat tool to clear, which the report names. Default: as
//!   deep as the V-bit's cone reaches.
//! - `stepdown` (mm): default the whole depth in one pass.
//! - `sample` (mm): boundary sample spacing; default 0.1.

use super::area::{fit_arcs, AreaSpec, ColorSpec, OneOrMany, Selection};
use super::linking::{levels, order_passes, AlwaysRetract, Entry, LinkParams, Linker, Pass};
use super::{params, CamContext, OperationOutput, OperationReport};
use crate::error::{Error, Result};
use crate::geom::region::{Region, Segment};
use crate::geom::triangulate::triangulate_loops;
use crate::geom::{DVec2, DVec3};
use crate::tool::CutterShape;
use crate::toolpath::Section;
use serde::Deserialize;
use std::collections::HashMap;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VcarveParams {
    region: Option<AreaSpec>,
    layer: Option<OneOrMany<String>>,
    color: Option<OneOrMany<ColorSpec>>,
    top: Option<f64>,
    max_depth: Option<f64>,
    stepdown: Option<f64>,
    #[serde(default = "tenth")]
    sample: f64,
}

fn tenth() -> f64 {
    0.1
}

/// One point of the medial axis: where the tip goes and the distance to the boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisPoint {
    pub p: DVec2,
    /// Distance from `p` to the nearest boundary (mm).
    pub r: f64,
}

/// The medial axis of `region` as chains of points, sampled at `sample` spacing (arcs
/// flattened within `tolerance`). Chains run between branch points and ends; a closed
/// chain (an axis around a hole) starts and ends at the same point.
pub fn medial_axis(region: &Region, sample: f64, tolerance: f64) -> Result<Vec<Vec<AxisPoint>>> {
    if !(sample.is_finite() && sample > 0.0) {
        return Err(Error::invalid("`sample` must be a positive number"));
    }
    let loops: Vec<Vec<DVec2>> = region
        .to_polylines(tolerance.min(sample))
        .into_iter()
        .map(|l| crate::geom::polyline::resampled(&l, sample))
        .collect();
    let tri = triangulate_loops(&loops)?;
    let dist = BoundaryDistance::new(&loops, sample);
    let n = tri.triangles.len();
    // Inside edges join two triangles; an edge of one triangle only is boundary.
    let mut edge_tris: HashMap<(u32, u32), Vec<usize>> = HashMap::with_capacity(3 * n);
    for (t, tr) in tri.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tr[k], tr[(k + 1) % 3]);
            edge_tris.entry((a.min(b), a.max(b))).or_default().push(t);
        }
    }
    let mut graph = Graph::default();
    let corner = |i: u32| tri.points[i as usize];
    // Across edge k (vertices k, k + 1) of each triangle: the triangle beyond, if inside.
    let mut across = vec![[None; 3]; n];
    for (t, tr) in tri.triangles.iter().enumerate() {
        for (k, slot) in across[t].iter_mut().enumerate() {
            let (a, b) = (tr[k], tr[(k + 1) % 3]);
            *slot = edge_tris[&(a.min(b), a.max(b))]
                .iter()
                .copied()
                .find(|&u| u != t);
        }
    }
    // Each triangle's node: its circumcentre (a point of the axis) when a walk through the
    // triangulation reaches it from the triangle without crossing the boundary (in a
    // corner the thin triangles' circumcentres lie far from them), else its centroid.
    for (t, tr) in tri.triangles.iter().enumerate() {
        let [a, b, c] = tr.map(corner);
        let centroid = (a + b + c) / 3.0;
        let p = circumcentre(a, b, c)
            .filter(|&q| reaches(&tri.triangles, &tri.points, &across, t, q))
            .unwrap_or(centroid);
        graph.add(AxisPoint { p, r: dist.at(p) });
    }
    for (t, beyond) in across.iter().enumerate() {
        for &u in beyond.iter().flatten() {
            if t < u {
                graph.join(t, u);
            }
        }
    }
    // Ears reach their corner: the vertex between the triangle's two boundary edges.
    for (t, tr) in tri.triangles.iter().enumerate() {
        let boundary = |k: usize| across[t][k].is_none();
        for (k, &v) in tr.iter().enumerate() {
            // Edges k-1 and k meet at vertex k.
            if boundary((k + 2) % 3) && boundary(k) {
                let q = graph.add(AxisPoint {
                    p: corner(v),
                    r: 0.0,
                });
                graph.join(t, q);
            }
        }
    }
    // The flattened boundary lies up to the tolerance inside the true one, so radii are
    // known to twice that.
    graph.prune(2.0 * tolerance + 1e-9);
    Ok(graph.chains())
}

/// True when `q` lies in triangle `t` or is reached from it by stepping into the
/// neighbour beyond the edge `q` lies outside of, never across the boundary (a walk on
/// counter-clockwise triangles, bounded by their number).
fn reaches(
    tris: &[[u32; 3]],
    pts: &[DVec2],
    across: &[[Option<usize>; 3]],
    t: usize,
    q: DVec2,
) -> bool {
    let mut cur = t;
    let mut came_from = usize::MAX;
    for _ in 0..tris.len() {
        let v = tris[cur].map(|i| pts[i as usize]);
        let outside = |k: usize| {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            let scale = (b - a).length() * (q - a).length();
            (b - a).perp_dot(q - a) < -1e-12 * scale
        };
        if !(0..3).any(outside) {
            return true;
        }
        // Not back where the walk came from: that would go round in circles.
        let Some(k) = (0..3).find(|&k| outside(k) && across[cur][k] != Some(came_from)) else {
            return false;
        };
        match across[cur][k] {
            Some(u) => (came_from, cur) = (cur, u),
            None => return false,
        }
    }
    false
}

fn circumcentre(a: DVec2, b: DVec2, c: DVec2) -> Option<DVec2> {
    let (ab, ac) = (b - a, c - a);
    let d = 2.0 * ab.perp_dot(ac);
    if d.abs() < 1e-300 {
        return None;
    }
    let (l1, l2) = (ab.length_squared(), ac.length_squared());
    let q = a + DVec2::new(ac.y * l1 - ab.y * l2, ab.x * l2 - ac.x * l1) / d;
    q.is_finite().then_some(q)
}

/// Exact distance to a set of closed polylines, through a uniform grid of their segments.
struct BoundaryDistance {
    segs: Vec<(DVec2, DVec2)>,
    origin: DVec2,
    cell: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl BoundaryDistance {
    fn new(loops: &[Vec<DVec2>], h: f64) -> Self {
        let segs: Vec<(DVec2, DVec2)> = loops
            .iter()
            .flat_map(|l| (0..l.len()).map(move |i| (l[i], l[(i + 1) % l.len()])))
            .collect();
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for &(a, _) in &segs {
            lo = lo.min(a);
            hi = hi.max(a);
        }
        let size = (hi - lo).max(DVec2::splat(h));
        // About 4 segments per occupied cell, at most 1024 cells a side.
        let cell = (4.0 * h).max(size.max_element() / 1024.0);
        let nx = (size.x / cell).floor() as usize + 1;
        let ny = (size.y / cell).floor() as usize + 1;
        let mut cells = vec![Vec::new(); nx * ny];
        let mut g = BoundaryDistance {
            segs: Vec::new(),
            origin: lo,
            cell,
            nx,
            ny,
            cells: Vec::new(),
        };
        for (i, &(a, b)) in segs.iter().enumerate() {
            let (i0, j0) = g.cell_of(a.min(b));
            let (i1, j1) = g.cell_of(a.max(b));
            for j in j0..=j1 {
                for ii in i0..=i1 {
                    cells[j * nx + ii].push(i as u32);
                }
            }
        }
        g.segs = segs;
        g.cells = cells;
        g
    }
    fn cell_of(&self, p: DVec2) -> (usize, usize) {
        let q = ((p - self.origin) / self.cell).floor();
        (
            (q.x.max(0.0) as usize).min(self.nx - 1),
            (q.y.max(0.0) as usize).min(self.ny - 1),
        )
    }
    /// Distance from `p` to the nearest segment: rings of cells outward until the best
    /// found is nearer than any unvisited cell can be.
    fn at(&self, p: DVec2) -> f64 {
        let (ci, cj) = self.cell_of(p);
        let mut best = f64::INFINITY;
        for k in 0..self.nx.max(self.ny) {
            let (i0, i1) = (ci.saturating_sub(k), (ci + k).min(self.nx - 1));
            let (j0, j1) = (cj.saturating_sub(k), (cj + k).min(self.ny - 1));
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let ring = i == i0 || i == i1 || j == j0 || j == j1;
                    if !ring || (i.abs_diff(ci) < k && j.abs_diff(cj) < k) {
                        continue;
                    }
                    for &s in &self.cells[j * self.nx + i] {
                        let (a, b) = self.segs[s as usize];
                        best = best.min(Segment::Line { a, b }.distance_to(p));
                    }
                }
            }
            if best <= k as f64 * self.cell {
                break;
            }
        }
        best
    }
}

/// The axis graph: points and their links (at most a few per point).
#[derive(Default)]
struct Graph {
    points: Vec<AxisPoint>,
    links: Vec<Vec<usize>>,
    gone: Vec<bool>,
}

impl Graph {
    fn add(&mut self, p: AxisPoint) -> usize {
        self.points.push(p);
        self.links.push(Vec::new());
        self.gone.push(false);
        self.points.len() - 1
    }
    fn join(&mut self, a: usize, b: usize) {
        self.links[a].push(b);
        self.links[b].push(a);
    }
    fn degree(&self, a: usize) -> usize {
        self.links[a].len()
    }
    /// The chain from `a` through `b` on to the next point that is not a plain link.
    fn walk(&self, a: usize, b: usize) -> Vec<usize> {
        let mut chain = vec![a, b];
        let (mut prev, mut cur) = (a, b);
        while self.degree(cur) == 2 && cur != a {
            let next = if self.links[cur][0] == prev {
                self.links[cur][1]
            } else {
                self.links[cur][0]
            };
            chain.push(next);
            (prev, cur) = (cur, next);
        }
        chain
    }
    fn unlink(&mut self, a: usize, b: usize) {
        self.links[a].retain(|&x| x != b);
        self.links[b].retain(|&x| x != a);
    }
    /// Trims each end of the axis back to the first point whose cone holds the cut of every
    /// point beyond it (`|p − q| + r(p) ≤ r(q) + tol`): a whole branch when that point is
    /// its junction, its spokes when an end is a circle's radius. Repeats until nothing
    /// changes, since a trimmed junction may leave a new end.
    fn prune(&mut self, tol: f64) {
        loop {
            let mut pruned = false;
            for leaf in 0..self.points.len() {
                if self.gone[leaf] || self.degree(leaf) != 1 {
                    continue;
                }
                let chain = self.walk(leaf, self.links[leaf][0]);
                let covered_by = |m: usize| {
                    let q = self.points[chain[m]];
                    chain[..m].iter().all(|&i| {
                        let p = self.points[i];
                        (p.p - q.p).length() + p.r <= q.r + tol
                    })
                };
                let Some(m) = (1..chain.len()).rev().find(|&m| covered_by(m)) else {
                    continue;
                };
                for w in chain[..=m].windows(2) {
                    self.unlink(w[0], w[1]);
                }
                for &i in &chain[..m] {
                    self.gone[i] = true;
                }
                pruned = true;
            }
            if !pruned {
                return;
            }
        }
    }
    /// Every link once, as chains between points that are not plain links; loops of plain
    /// links as closed chains.
    fn chains(&self) -> Vec<Vec<AxisPoint>> {
        let mut used: HashMap<(usize, usize), ()> = HashMap::new();
        let mut out = Vec::new();
        let key = |a: usize, b: usize| (a.min(b), a.max(b));
        let mut take = |chain: Vec<usize>, used: &mut HashMap<(usize, usize), ()>| {
            for w in chain.windows(2) {
                used.insert(key(w[0], w[1]), ());
            }
            out.push(chain.iter().map(|&i| self.points[i]).collect::<Vec<_>>());
        };
        for a in 0..self.points.len() {
            if self.gone[a] || self.degree(a) == 2 {
                continue;
            }
            if self.degree(a) == 0 {
                take(vec![a, a], &mut used);
                continue;
            }
            for &b in &self.links[a] {
                if !used.contains_key(&key(a, b)) {
                    let c = self.walk(a, b);
                    take(c, &mut used);
                }
            }
        }
        for a in 0..self.points.len() {
            if self.gone[a] || self.degree(a) != 2 {
                continue;
            }
            let b = self.links[a][0];
            if !used.contains_key(&key(a, b)) {
                let c = self.walk(a, b);
                take(c, &mut used);
            }
        }
        out
    }
}

/// The `vcarve` strategy.
pub fn vcarve(ctx: &CamContext, table: &toml::Table) -> Result<OperationOutput> {
    let p: VcarveParams = params(table)?;
    let mut report = OperationReport::default();
    let CutterShape::VBit {
        included_angle,
        tip_diameter,
    } = ctx.tool.cutter.shape
    else {
        return Err(Error::invalid(format!(
            "V-carving needs a V-bit, and tool {} is a {}",
            ctx.tool.number,
            ctx.tool.cutter.describe()
        )));
    };
    let tan = (0.5 * included_angle).to_radians().tan();
    let tip_r = 0.5 * tip_diameter;
    let sel = Selection {
        layer: p.layer.clone(),
        color: p.color.clone(),
    };
    let region = match &p.region {
        Some(_) if sel.is_set() => {
            return Err(Error::invalid(
                "give `region` or a drawing's `layer`/`color`, not both",
            ))
        }
        Some(spec) => fit_arcs(
            &spec.to_region(&mut report.warnings)?,
            ctx.tolerances.arc_fit,
        ),
        None if ctx.drawing.is_some() => sel.region(ctx, &mut report.warnings)?,
        None => {
            return Err(
                Error::invalid("V-carving needs a `region` or a drawing in the job")
                    .hint("region = { rectangle = [0, 0, 30, 10] }, or drawing = \"sign.dxf\""),
            )
        }
    };
    let cone = (ctx.tool.cutter.radius() - tip_r) / tan;
    let deepest = match p.max_depth {
        Some(d) => {
            super::require_positive(&[("max_depth", d)])?;
            d.min(cone)
        }
        None => cone,
    };
    super::require_positive(&[("sample", p.sample)])?;
    let top = p.top.unwrap_or(ctx.stock.top());
    let stepdown = p.stepdown.unwrap_or(deepest);
    super::require_positive(&[("stepdown", stepdown)])?;
    let tol = ctx.tolerances.chordal;
    let axis = medial_axis(&region, p.sample, tol)?;
    let (mut floor, mut narrow) = (0.0f64, 0usize);
    let mut paths: Vec<Vec<DVec3>> = Vec::new();
    for chain in &axis {
        ctx.progress.check()?;
        let mut pts = Vec::with_capacity(chain.len());
        for a in chain {
            let want = (a.r - tip_r) / tan;
            if want > deepest + tol {
                floor = floor.max(2.0 * a.r);
            }
            if want <= 0.0 {
                narrow += 1;
            }
            pts.push(a.p.extend(top - want.clamp(0.0, deepest)));
        }
        let pts = crate::geom::polyline::simplified(&pts, tol);
        if pts.len() >= 2 && pts.iter().any(|q| q.z < top - tol) {
            paths.push(pts);
        }
    }
    // How far from the tip the cone reaches at the stock top when it is deepest.
    let reach = deepest * tan + tip_r;
    if floor > 0.0 {
        report.uncut.push(format!(
            "the shape is up to {floor:.3} mm wide, wider than the {:.3} mm the V-bit cuts at \
             its deepest {deepest:.3} mm: the flat floor there keeps the V-bit's ridges for a \
             flat tool to clear",
            2.0 * reach
        ));
    }
    if narrow > 0 && tip_r > 0.0 {
        report.uncut.push(format!(
            "parts of the shape narrower than the V-bit's {tip_diameter:.3} mm flat tip are not cut"
        ));
    }
    if top - deepest < ctx.stock.bottom() - 1e-9 {
        report.warnings.push(format!(
            "the carving may go to Z {:.3}, below the stock bottom Z {:.3}",
            top - deepest,
            ctx.stock.bottom()
        ));
    }
    // Where the shape is wider than the deepest cut, its walls are cut by passes along
    // the boundary offset in by the cone's reach at that depth.
    if floor > 0.0 {
        for c in region.offset(-reach).loops() {
            let mut pts: Vec<DVec3> = c
                .to_polyline(tol)
                .iter()
                .map(|q| q.extend(top - deepest))
                .collect();
            if pts.len() >= 2 {
                pts.push(pts[0]);
                paths.push(pts);
            }
        }
    }
    let passes: Vec<Pass> = paths.iter().map(|pts| Pass::polyline(pts)).collect();
    let mut link = Linker::new(LinkParams::from_context(ctx));
    let start = ctx.stock.bounds().xy().min;
    for i in order_passes(&passes, start) {
        let mut level_top = top;
        for z in levels(top, top - deepest, stepdown) {
            ctx.progress.check()?;
            let pts: Vec<DVec3> = paths[i].iter().map(|q| q.with_z(q.z.max(z))).collect();
            if pts.iter().all(|q| q.z >= level_top - 1e-9) {
                continue;
            }
            link.cut(
                &Pass::polyline(&pts),
                Entry::Plunge,
                level_top,
                &AlwaysRetract,
            );
            level_top = z;
        }
    }
    let mut section = Section::new("vcarve");
    section.moves = link.finish(&mut report);
    Ok(OperationOutput { section, report })
}
