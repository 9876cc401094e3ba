//! Sloped patches: edge-connected triangles neither flat nor vertical. A patch of one
//! slope is a drafted wall (up to the draft limit) or a chamfer; a quarter round between
//! a flat face and a vertical wall whose every vertex lies on the circle of one radius is
//! a fillet; anything else is freeform.

use super::facets::{Class, Facets, NONE};
use crate::geom::mesh::FxHashMap;
use crate::geom::silhouette::silhouette;
use crate::geom::{Aabb3, DVec2, Mesh, Region};
use crate::plan::features::SurfaceKind;

/// Slopes within this (degrees) of one another are one slope.
const SAME_SLOPE_DEG: f64 = 0.5;
/// Vertices × wall edges above this skip the fillet test (the patch is freeform).
const FILLET_WORK: usize = 20_000_000;

/// One sloped patch, classified.
#[derive(Debug, Clone)]
pub struct Patch {
    pub kind: PatchKind,
    pub bounds: Aabb3,
    pub triangles: Vec<u32>,
}

/// What a patch is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PatchKind {
    /// A wall drafted by this many degrees from vertical (facing up).
    Draft(f64),
    /// A 3D area; a fillet carries its radius.
    Surface(SurfaceKind, Option<f64>),
}

/// Classifies the patch `tris`.
pub fn classify(
    mesh: &Mesh,
    f: &Facets,
    class: &[Class],
    tris: Vec<u32>,
    max_draft_deg: f64,
    tol: f64,
) -> Patch {
    let bounds = Aabb3::from_points(
        tris.iter()
            .flat_map(|&t| mesh.triangles[t as usize])
            .map(|v| mesh.vertices[v as usize]),
    );
    let slope = |t: u32| f.normals[t as usize].z.abs().asin().to_degrees();
    let (lo, hi) = tris.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &t| {
        (lo.min(slope(t)), hi.max(slope(t)))
    });
    let all_up = tris.iter().all(|&t| f.normals[t as usize].z > 0.0);
    let kind = if hi - lo <= SAME_SLOPE_DEG {
        if hi <= max_draft_deg && all_up {
            PatchKind::Draft(hi)
        } else {
            PatchKind::Surface(SurfaceKind::Chamfer, None)
        }
    } else if let Some(r) = fillet_radius(mesh, f, class, &tris, tol) {
        PatchKind::Surface(SurfaceKind::Fillet, Some(r))
    } else {
        PatchKind::Surface(SurfaceKind::Freeform, None)
    };
    Patch {
        kind,
        bounds,
        triangles: tris,
    }
}

/// The radius of a constant-radius fillet between a flat face and a vertical wall, if
/// the patch is one: its boundary is one height where it meets the wall (z_w) and
/// another where it meets the flat face (z_f), the radius is r = |z_f − z_w|, and every
/// vertex at height z lies at s = r − √(r² − (z − z_w)²) from the wall's edge in plan
/// (the quarter circle tangent to both), within max(3 tol, 2 % of r).
fn fillet_radius(mesh: &Mesh, f: &Facets, class: &[Class], tris: &[u32], tol: f64) -> Option<f64> {
    // a patch is a whole connected set of sloped triangles: a sloped neighbour is in it
    let inside = |u: u32| class[u as usize] == Class::Slope;
    let mut wall: Vec<(DVec2, DVec2)> = Vec::new();
    let (mut zw, mut zf): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    for &t in tris {
        let tri = mesh.triangles[t as usize];
        for k in 0..3 {
            let u = f.neighbour[t as usize][k];
            if u == NONE || inside(u) {
                continue;
            }
            let (a, b) = (
                mesh.vertices[tri[k] as usize],
                mesh.vertices[tri[(k + 1) % 3] as usize],
            );
            match f.class[u as usize] {
                Class::Vertical => {
                    wall.push((a.truncate(), b.truncate()));
                    zw.extend([a.z, b.z]);
                }
                Class::Up | Class::Down => zf.extend([a.z, b.z]),
                _ => return None,
            }
        }
    }
    if wall.is_empty() || zf.is_empty() {
        return None;
    }
    let spread = |v: &[f64]| {
        let (lo, hi) = v
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &z| (l.min(z), h.max(z)));
        (hi - lo, 0.5 * (lo + hi))
    };
    let ((sw, zw), (sf, zf)) = (spread(&zw), spread(&zf));
    let r = (zf - zw).abs();
    if sw > tol || sf > tol || r <= 2.0 * tol {
        return None;
    }
    let mut verts: Vec<u32> = tris
        .iter()
        .flat_map(|&t| mesh.triangles[t as usize])
        .collect();
    verts.sort_unstable();
    verts.dedup();
    if verts.len().saturating_mul(wall.len()) > FILLET_WORK {
        return None;
    }
    let allowed = (3.0 * tol).max(0.02 * r);
    for v in verts {
        let p = mesh.vertices[v as usize];
        let t = (p.z - zw).abs().min(r);
        let want = r - (r * r - t * t).sqrt();
        let s = wall
            .iter()
            .map(|&(a, b)| crate::geom::Segment::Line { a, b }.distance_to(p.truncate()))
            .fold(f64::INFINITY, f64::min);
        if (s - want).abs() > allowed {
            return None;
        }
    }
    Some(r)
}

/// The patch's footprint: the outline of its up-facing triangles seen from above.
pub fn footprint(mesh: &Mesh, tris: &[u32]) -> Region {
    let mut map: FxHashMap<u32, u32> = FxHashMap::default();
    map.reserve(tris.len());
    let mut vertices = Vec::new();
    let mut triangles = Vec::with_capacity(tris.len());
    for &t in tris {
        let tri = mesh.triangles[t as usize].map(|v| {
            *map.entry(v).or_insert_with(|| {
                vertices.push(mesh.vertices[v as usize]);
                (vertices.len() - 1) as u32
            })
        });
        triangles.push(tri);
    }
    silhouette(&Mesh::new(vertices, triangles))
}
