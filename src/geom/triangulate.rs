//! Triangulation of planar regions with spade's constrained Delaunay triangulation.
//!
//! The region's loops (arcs flattened within a tolerance) are bulk-loaded as constraint
//! edges; a CDT has no holes as such, so its faces are classified by a flood fill from
//! the outside that counts constraint crossings (0-1 breadth-first search): faces reached
//! across an odd number of constraints are inside. Conflicting constraints (crossing
//! loops) are skipped by spade and counted in [`Triangulation::conflicts`]; duplicate
//! points are merged.

use super::region::Region;
use super::DVec2;
use spade::handles::FixedFaceHandle;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation as _};
use std::collections::VecDeque;

/// Triangles covering a region.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Triangulation {
    /// Vertex positions.
    pub points: Vec<DVec2>,
    /// Triangles as indices into `points`, counter-clockwise.
    pub triangles: Vec<[u32; 3]>,
    /// Constraint edges spade skipped because they crossed others (0 for a clean region).
    pub conflicts: usize,
}

impl Triangulation {
    /// Total area of the triangles.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.points[i as usize]);
                0.5 * (b - a).perp_dot(c - a)
            })
            .sum()
    }
}

/// Triangulates `region`, flattening arcs within `tolerance`.
pub fn triangulate(region: &Region, tolerance: f64) -> crate::Result<Triangulation> {
    triangulate_loops(&region.to_polylines(tolerance))
}

/// Triangulates the area enclosed by point loops (even-odd by nesting; any orientation).
pub fn triangulate_loops(loops: &[Vec<DVec2>]) -> crate::Result<Triangulation> {
    build(loops, None)
}

/// Triangulates with all `loops` as constraints and keeps the triangles whose centroid
/// satisfies `keep` (for areas defined by several overlaid regions, e.g. the face between
/// two stacked layers). Loops must not cross one another.
pub fn triangulate_where(
    loops: &[Vec<DVec2>],
    keep: &dyn Fn(DVec2) -> bool,
) -> crate::Result<Triangulation> {
    build(loops, Some(keep))
}

type Cdt = ConstrainedDelaunayTriangulation<Point2<f64>>;

fn build(
    loops: &[Vec<DVec2>],
    keep: Option<&dyn Fn(DVec2) -> bool>,
) -> crate::Result<Triangulation> {
    let mut verts = Vec::new();
    let mut edges = Vec::new();
    for l in loops {
        if l.len() < 3 {
            continue;
        }
        let base = verts.len();
        for p in l {
            if !p.x.is_finite() || !p.y.is_finite() {
                return Err(crate::Error::invalid(format!(
                    "cannot triangulate a loop with a non-finite point ({}, {})",
                    p.x, p.y
                )));
            }
            // spade refuses tiny non-zero coordinates
            let f = |v: f64| if v.abs() < 1e-100 { 0.0 } else { v };
            verts.push(Point2::new(f(p.x), f(p.y)));
        }
        for i in 0..l.len() {
            edges.push([base + i, base + (i + 1) % l.len()]);
        }
    }
    if verts.len() < 3 {
        return Ok(Triangulation::default());
    }
    let mut conflicts = 0usize;
    let cdt: Cdt =
        ConstrainedDelaunayTriangulation::try_bulk_load_cdt(verts, edges, |_| conflicts += 1)
            .map_err(|e| crate::Error::invalid(format!("triangulation failed: {e:?}")))?;
    let points: Vec<DVec2> = cdt
        .vertices()
        .map(|v| DVec2::new(v.position().x, v.position().y))
        .collect();
    let inside: Vec<bool> = match keep {
        Some(k) => {
            let mut v = vec![false; cdt.num_all_faces()];
            for f in cdt.inner_faces() {
                let [a, b, c] = f.vertices().map(|v| points[v.fix().index()]);
                v[f.fix().index()] = k((a + b + c) / 3.0);
            }
            v
        }
        None => flood_fill(&cdt),
    };
    let mut triangles = Vec::new();
    for f in cdt.inner_faces() {
        if inside[f.fix().index()] {
            let v = f.vertices().map(|v| v.fix().index() as u32);
            let [a, b, c] = v.map(|i| points[i as usize]);
            if (b - a).perp_dot(c - a) > 0.0 {
                triangles.push(v);
            } else {
                triangles.push([v[0], v[2], v[1]]);
            }
        }
    }
    Ok(Triangulation {
        points,
        triangles,
        conflicts,
    })
}

/// Faces inside: reached from the outside across an odd number of constraint edges
/// (0-1 breadth-first search, so each face gets its least crossing count).
fn flood_fill(cdt: &Cdt) -> Vec<bool> {
    let nf = cdt.num_all_faces();
    let mut depth = vec![u32::MAX; nf];
    let mut queue: VecDeque<(FixedFaceHandle<spade::handles::InnerTag>, u32)> = VecDeque::new();
    let push = |q: &mut VecDeque<_>, f, d: u32, c: u32| {
        if c == 0 {
            q.push_front((f, d));
        } else {
            q.push_back((f, d));
        }
    };
    for f in cdt.inner_faces() {
        for e in f.adjacent_edges() {
            if e.rev().face().is_outer() {
                let c = u32::from(cdt.is_constraint_edge(e.as_undirected().fix()));
                push(&mut queue, f.fix(), c, c);
            }
        }
    }
    while let Some((fh, d)) = queue.pop_front() {
        if depth[fh.index()] <= d {
            continue;
        }
        depth[fh.index()] = d;
        for e in cdt.face(fh).adjacent_edges() {
            let Some(g) = e.rev().face().as_inner() else {
                continue;
            };
            let c = u32::from(cdt.is_constraint_edge(e.as_undirected().fix()));
            if depth[g.fix().index()] > d + c {
                push(&mut queue, g.fix(), d + c, c);
            }
        }
    }
    depth
        .into_iter()
        .map(|d| d != u32::MAX && d % 2 == 1)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::region::Contour;

    #[test]
    fn square_with_hole_and_island() {
        let r = Region::from_loops(vec![
            Contour::rectangle(DVec2::ZERO, DVec2::splat(10.0)),
            Contour::rectangle(DVec2::splat(2.0), DVec2::splat(8.0)),
            Contour::rectangle(DVec2::splat(4.0), DVec2::splat(6.0)),
        ]);
        let t = triangulate(&r, 0.01).unwrap();
        assert!((t.area() - r.area()).abs() < 1e-9);
        assert_eq!(t.conflicts, 0);
        // an annulus of 4 + 4 points takes 8 triangles, the island square 2
        assert_eq!(t.triangles.len(), 10);
    }

    #[test]
    fn disc_area_matches_polygon() {
        let r = Region::circle(DVec2::new(3.0, 4.0), 5.0);
        let pts = r.to_polylines(0.001);
        let t = triangulate(&r, 0.001).unwrap();
        let poly = Region::from_polylines(pts).area();
        assert!((t.area() - poly).abs() < 1e-9);
    }

    #[test]
    fn non_finite_point_is_an_error() {
        let l = vec![vec![DVec2::ZERO, DVec2::X, DVec2::new(f64::NAN, 1.0)]];
        assert!(triangulate_loops(&l).is_err());
    }
}
