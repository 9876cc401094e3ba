//! The silhouette of a mesh seen from above: the union of all its triangles' projections
//! on the XY plane, the boundary for outside profiles and for roughing a whole part.
//!
//! Every vertical line that meets a solid meets an upward-facing triangle, so only those
//! matter. They project counter-clockwise; the boundary edges of the set they form (each
//! edge whose reverse is not also an up-facing edge) chain into loops whose winding
//! number at a point counts the up-facing layers above it. The union is then one
//! i_overlay pass with the non-zero fill rule over those few loops instead of over a
//! million triangles. Works on open meshes too (their up-facing part is what is seen).

use super::mesh::FxHashMap;
use super::region::{boolean, Region};
use super::{DVec2, Mesh};

/// The outline of `mesh` seen from above (lines only).
pub fn silhouette(mesh: &Mesh) -> Region {
    let n = mesh.vertices.len() as u32;
    // directed edges of up-facing triangles
    let mut up: Vec<(u32, u32)> = Vec::new();
    for t in &mesh.triangles {
        if t.iter().any(|&i| i >= n) || t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            continue;
        }
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize].truncate());
        if (b - a).perp_dot(c - a) > 0.0 {
            up.push((t[0], t[1]));
            up.push((t[1], t[2]));
            up.push((t[2], t[0]));
        }
    }
    // cancel each edge against its reverse: what is left is the boundary (a cycle)
    let mut count: FxHashMap<(u32, u32), i32> = FxHashMap::default();
    count.reserve(up.len());
    for &(a, b) in &up {
        if a < b {
            *count.entry((a, b)).or_insert(0) += 1;
        } else {
            *count.entry((b, a)).or_insert(0) -= 1;
        }
    }
    let mut next: FxHashMap<u32, Vec<u32>> = FxHashMap::default();
    let mut keys: Vec<((u32, u32), i32)> = count.into_iter().filter(|(_, c)| *c != 0).collect();
    keys.sort_unstable();
    for ((a, b), c) in keys {
        for _ in 0..c.abs() {
            if c > 0 {
                next.entry(a).or_default().push(b);
            } else {
                next.entry(b).or_default().push(a);
            }
        }
    }
    // chain into closed loops (any decomposition has the same winding numbers)
    let mut starts: Vec<u32> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut loops: Vec<Vec<DVec2>> = Vec::new();
    for s in starts {
        while let Some(first) = next.get_mut(&s).and_then(|v| v.pop()) {
            let mut pts = vec![mesh.vertices[s as usize].truncate()];
            let mut cur = first;
            while cur != s {
                pts.push(mesh.vertices[cur as usize].truncate());
                match next.get_mut(&cur).and_then(|v| v.pop()) {
                    Some(nx) => cur = nx,
                    None => break, // cannot happen for a cycle; be safe
                }
            }
            if pts.len() >= 3 {
                loops.push(pts);
            }
        }
    }
    boolean::union_polylines(&loops)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::extrude::{boss_plate, pocket_block};
    use crate::geom::mesh::sphere_mesh;
    use crate::geom::DVec3;
    use std::f64::consts::TAU;

    #[test]
    fn pocket_block_seen_from_above() {
        let s = silhouette(&pocket_block(64));
        let want = 4800.0 - 32.0 * 25.0 * (TAU / 64.0).sin();
        assert!((s.area() - want).abs() < 1e-6, "{}", s.area());
        assert_eq!(s.holes().count(), 1);
    }

    #[test]
    fn boss_plate_is_its_plate() {
        let s = silhouette(&boss_plate(32));
        assert!((s.area() - 2400.0).abs() < 1e-6);
        assert_eq!(s.loops().len(), 1);
    }

    #[test]
    fn sphere_is_its_equator_polygon() {
        let m = sphere_mesh(DVec3::ZERO, 10.0, 48);
        let s = silhouette(&m);
        assert_eq!(s.loops().len(), 1);
        assert!((s.area() - 24.0 * 100.0 * (TAU / 48.0).sin()).abs() < 1e-3);
    }
}
