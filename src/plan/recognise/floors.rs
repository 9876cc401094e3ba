//! Flat up-facing faces ("floors"): edge-connected triangles of one height, with their
//! plan area, a point inside, and whether walls rise from their boundary (the floor of a
//! cavity: a pocket, slot or step, or the ground a boss stands on) or only fall away from
//! it (a top face, an island's top, a shelf seen from below).

use super::facets::{plan_area, Class, Facets, NONE};
use crate::geom::{DVec2, Mesh};

/// One flat up-facing face.
#[derive(Debug, Clone)]
pub struct Floor {
    pub z: f64,
    /// Plan area, mm².
    pub area: f64,
    /// A point of the face (the centroid of its largest triangle).
    pub point: DVec2,
    /// Some wall rises from the face's boundary (outside or round a hole in it).
    pub rising: bool,
    /// The triangles.
    pub triangles: Vec<u32>,
}

/// The flat up-facing faces of `mesh` (heights joined within `tol`).
pub fn floors(mesh: &Mesh, f: &Facets, tol: f64) -> Vec<Floor> {
    let zt = |t: usize| mesh.vertices[mesh.triangles[t][0] as usize].z;
    let groups = f.groups(
        |t| f.class[t] == Class::Up,
        |t, u| (zt(t) - zt(u)).abs() <= tol,
    );
    groups
        .into_iter()
        .map(|tris| {
            let mut area = 0.0;
            let mut zsum = 0.0;
            let mut best = (f64::NEG_INFINITY, DVec2::ZERO);
            for &t in &tris {
                let a = plan_area(mesh, t as usize);
                let c = mesh.corners(t as usize);
                area += a;
                zsum += a * (c[0].z + c[1].z + c[2].z) / 3.0;
                if a > best.0 {
                    best = (a, ((c[0] + c[1] + c[2]) / 3.0).truncate());
                }
            }
            let z = if area > 0.0 {
                zsum / area
            } else {
                zt(tris[0] as usize)
            };
            let rising = wall_rises(mesh, f, &tris, z);
            Floor {
                z,
                area,
                point: best.1,
                rising,
                triangles: tris,
            }
        })
        .collect()
}

/// Whether a wall rises from the boundary of the face `tris` at height `z`, round its
/// outside (a pocket's or a step's floor) or round a hole in it (a boss standing on it,
/// cleared round from the side): an edge rises when the triangle across it has its third
/// corner above `z`.
fn wall_rises(mesh: &Mesh, f: &Facets, tris: &[u32], z: f64) -> bool {
    let inside: std::collections::HashSet<
        u32,
        std::hash::BuildHasherDefault<crate::geom::mesh::FxHasher>,
    > = tris.iter().copied().collect();
    // boundary edges: (from, to, rises)
    let mut edges: Vec<(u32, u32, bool)> = Vec::new();
    for &t in tris {
        let tri = mesh.triangles[t as usize];
        for k in 0..3 {
            let u = f.neighbour[t as usize][k];
            if u != NONE && inside.contains(&u) {
                continue;
            }
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let rises = u != NONE && {
                let other = mesh.triangles[u as usize]
                    .iter()
                    .copied()
                    .find(|&v| v != a && v != b);
                // Any height above the floor counts: a wall may be split just above it
                // (where a neighbouring floor lies within the tolerance).
                other.is_some_and(|v| mesh.vertices[v as usize].z > z + 1e-6)
            };
            edges.push((a, b, rises));
        }
    }
    edges.iter().any(|e| e.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pocket_floor_rises_and_the_top_face_falls() {
        let m = crate::geom::extrude::pocket_block(64);
        let f = Facets::new(&m, 0.01);
        let mut fl = floors(&m, &f, 0.01);
        fl.sort_by(|a, b| a.z.total_cmp(&b.z));
        assert_eq!(fl.len(), 2, "{fl:?}");
        let a64 = 32.0 * 25.0 * (std::f64::consts::TAU / 64.0).sin();
        // the floor: 40 x 30 less the four corners (R5 corners drawn with 16 chords each)
        assert!((fl[0].z - 15.0).abs() < 1e-12 && fl[0].rising);
        assert!((fl[0].area - (1100.0 + a64)).abs() < 1e-6, "{}", fl[0].area);
        assert!((fl[1].z - 25.0).abs() < 1e-12 && !fl[1].rising);
        assert!((fl[1].area - (4800.0 - a64 - 1100.0 - a64)).abs() < 1e-6);
    }
}
