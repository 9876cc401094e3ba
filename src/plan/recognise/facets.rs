//! One pass over the triangles: unit normals, a class per triangle (flat up, flat down,
//! vertical, sloped), the neighbour across each edge, and connected groups of triangles.

use crate::geom::{DVec3, Mesh};
use rayon::prelude::*;

/// No neighbour across an edge (an open edge, or one shared by more than two triangles).
pub const NONE: u32 = u32::MAX;

/// |n.z| below this is a vertical face (the same test as `cam::drill::find_holes`).
pub const VERTICAL_NZ: f64 = 1e-3;
/// n.z above this (about 0.08°) is a flat face when its corners also lie within the
/// tolerance of one height.
pub const FLAT_NZ: f64 = 1.0 - 1e-6;

/// What a triangle is, for recognition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    Up,
    Down,
    Vertical,
    Slope,
    Degenerate,
}

/// Normals, classes and edge neighbours of a mesh's triangles.
pub struct Facets {
    pub normals: Vec<DVec3>,
    pub class: Vec<Class>,
    /// `neighbour[t][k]`: the triangle across the edge from corner k to corner k+1.
    pub neighbour: Vec<[u32; 3]>,
    /// Edges with one triangle only.
    pub open_edges: usize,
    /// Edges shared by more than two triangles.
    pub nonmanifold_edges: usize,
}

impl Facets {
    /// Classifies every triangle (`flat_tol`: largest height spread of a flat face's
    /// corners) and pairs the edges by sorting their keys (O(n log n), in parallel).
    pub fn new(mesh: &Mesh, flat_tol: f64) -> Facets {
        let n = mesh.triangles.len();
        let (normals, class): (Vec<DVec3>, Vec<Class>) = (0..n)
            .into_par_iter()
            .map(|t| {
                let tri = mesh.triangles[t];
                if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
                    return (DVec3::ZERO, Class::Degenerate);
                }
                let [a, b, c] = mesh.corners(t);
                let nv = (b - a).cross(c - a).normalize_or_zero();
                let spread = a.z.max(b.z).max(c.z) - a.z.min(b.z).min(c.z);
                let class = if nv == DVec3::ZERO || !nv.is_finite() {
                    Class::Degenerate
                } else if nv.z.abs() < VERTICAL_NZ {
                    Class::Vertical
                } else if nv.z.abs() > FLAT_NZ && spread <= flat_tol {
                    if nv.z > 0.0 {
                        Class::Up
                    } else {
                        Class::Down
                    }
                } else {
                    Class::Slope
                };
                (nv, class)
            })
            .unzip();
        let mut keys: Vec<(u64, u32)> = Vec::with_capacity(3 * n);
        for (t, tri) in mesh.triangles.iter().enumerate() {
            if class[t] == Class::Degenerate {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
                keys.push((key, (3 * t + k) as u32));
            }
        }
        keys.par_sort_unstable();
        let mut neighbour = vec![[NONE; 3]; n];
        let (mut open_edges, mut nonmanifold_edges) = (0, 0);
        let mut i = 0;
        while i < keys.len() {
            let mut j = i + 1;
            while j < keys.len() && keys[j].0 == keys[i].0 {
                j += 1;
            }
            match j - i {
                1 => open_edges += 1,
                2 => {
                    let (e0, e1) = (keys[i].1 as usize, keys[i + 1].1 as usize);
                    neighbour[e0 / 3][e0 % 3] = (e1 / 3) as u32;
                    neighbour[e1 / 3][e1 % 3] = (e0 / 3) as u32;
                }
                _ => nonmanifold_edges += 1,
            }
            i = j;
        }
        Facets {
            normals,
            class,
            neighbour,
            open_edges,
            nonmanifold_edges,
        }
    }

    /// Edge-connected groups of the triangles `member` accepts, joined across an edge
    /// when `join(t, u)`; each group sorted, groups in order of their first triangle.
    pub fn groups(
        &self,
        member: impl Fn(usize) -> bool,
        join: impl Fn(usize, usize) -> bool,
    ) -> Vec<Vec<u32>> {
        let n = self.class.len();
        let mut label = vec![NONE; n];
        let mut out: Vec<Vec<u32>> = Vec::new();
        let mut stack = Vec::new();
        for s in 0..n {
            if label[s] != NONE || !member(s) {
                continue;
            }
            let g = out.len() as u32;
            label[s] = g;
            stack.push(s as u32);
            let mut group = Vec::new();
            while let Some(t) = stack.pop() {
                group.push(t);
                for &u in &self.neighbour[t as usize] {
                    if u != NONE
                        && label[u as usize] == NONE
                        && member(u as usize)
                        && join(t as usize, u as usize)
                    {
                        label[u as usize] = g;
                        stack.push(u);
                    }
                }
            }
            group.sort_unstable();
            out.push(group);
        }
        out
    }
}

/// Area of triangle `t` projected on the XY plane (positive when it faces up).
pub fn plan_area(mesh: &Mesh, t: usize) -> f64 {
    let [a, b, c] = mesh.corners(t);
    0.5 * (b - a).truncate().perp_dot((c - a).truncate())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_has_two_flat_faces_four_walls_and_no_open_edge() {
        let m = crate::geom::mesh::box_mesh(DVec3::ZERO, DVec3::new(3.0, 2.0, 1.0));
        let f = Facets::new(&m, 0.01);
        let count = |c: Class| f.class.iter().filter(|&&k| k == c).count();
        assert_eq!(count(Class::Up), 2);
        assert_eq!(count(Class::Down), 2);
        assert_eq!(count(Class::Vertical), 8);
        assert_eq!((f.open_edges, f.nonmanifold_edges), (0, 0));
        assert!(f.neighbour.iter().flatten().all(|&u| u != NONE));
        // Faces of one class joined across edges: the six sides of the box.
        let sides = f.groups(|_| true, |t, u| f.normals[t].dot(f.normals[u]) > 0.99);
        assert_eq!(sides.len(), 6);
        let up: f64 = (0..m.triangles.len())
            .filter(|&t| f.class[t] == Class::Up)
            .map(|t| plan_area(&m, t))
            .sum();
        assert!((up - 6.0).abs() < 1e-12);
    }
}
