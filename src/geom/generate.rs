//! Meshes generated from analytic shapes whose true surfaces are known: test parts for
//! checking CAM against closed-form answers, and large terrains for benchmarks.

use super::{DVec3, Mesh};
use std::f64::consts::TAU;

/// A closed part: the hemisphere of `radius` centred at (0, 0, `base_height`) standing on
/// the block [-`half_width`, `half_width`]² × [0, `base_height`]. The dome has `segments`
/// around (rounded up to a multiple of 8, so the block's corners are vertices) and
/// `segments / 4` rings from the equator to the pole; every dome vertex lies exactly on
/// the sphere (to rounding). Outward normals, watertight, genus 0.
pub fn hemisphere_on_base(radius: f64, base_height: f64, half_width: f64, segments: usize) -> Mesh {
    let seg = segments.max(8).div_ceil(8) * 8;
    let rings = seg / 4;
    let zc = base_height;
    let mut v: Vec<DVec3> = Vec::new();
    // Dome rings 0 (equator) .. rings-1, then the pole.
    for k in 0..rings {
        let phi = (k as f64 / rings as f64) * std::f64::consts::FRAC_PI_2;
        let (sp, cp) = phi.sin_cos();
        for s in 0..seg {
            let th = TAU * s as f64 / seg as f64;
            let (st, ct) = th.sin_cos();
            v.push(DVec3::new(
                radius * cp * ct,
                radius * cp * st,
                zc + radius * sp,
            ));
        }
    }
    let pole = v.len() as u32;
    v.push(DVec3::new(0.0, 0.0, zc + radius));
    let ring = |k: usize, s: usize| (k * seg + s % seg) as u32;
    let mut t: Vec<[u32; 3]> = Vec::new();
    for k in 0..rings - 1 {
        for s in 0..seg {
            t.push([ring(k, s), ring(k, s + 1), ring(k + 1, s + 1)]);
            t.push([ring(k, s), ring(k + 1, s + 1), ring(k + 1, s)]);
        }
    }
    for s in 0..seg {
        t.push([ring(rings - 1, s), ring(rings - 1, s + 1), pole]);
    }
    // Square boundary points on the rays of the equator's vertices, at the top and bottom
    // of the block.
    let top0 = v.len();
    for s in 0..seg {
        let th = TAU * s as f64 / seg as f64;
        let (st, ct) = th.sin_cos();
        let k = half_width / ct.abs().max(st.abs());
        // Snap the corners and axis points so the block's faces are exactly planar.
        let snap = |x: f64| {
            if (x.abs() - half_width).abs() < 1e-9 * half_width {
                half_width.copysign(x)
            } else if x.abs() < 1e-12 * half_width {
                0.0
            } else {
                x
            }
        };
        v.push(DVec3::new(snap(k * ct), snap(k * st), zc));
    }
    let bot0 = v.len();
    for s in 0..seg {
        let p = v[top0 + s];
        v.push(DVec3::new(p.x, p.y, 0.0));
    }
    let bottom_centre = v.len() as u32;
    v.push(DVec3::ZERO);
    let top = |s: usize| (top0 + s % seg) as u32;
    let bot = |s: usize| (bot0 + s % seg) as u32;
    for s in 0..seg {
        // Annulus between the equator and the square, facing up.
        t.push([top(s), top(s + 1), ring(0, s + 1)]);
        t.push([top(s), ring(0, s + 1), ring(0, s)]);
        // Side wall, facing out.
        t.push([bot(s), bot(s + 1), top(s + 1)]);
        t.push([bot(s), top(s + 1), top(s)]);
        // Bottom, facing down.
        t.push([bottom_centre, bot(s + 1), bot(s)]);
    }
    Mesh::new(v, t)
}

/// The hemisphere of the examples and tests: r = 20 centred at (0, 0, 5) on the block
/// [-30, 30]² × [0, 5].
pub fn example_hemisphere(segments: usize) -> Mesh {
    hemisphere_on_base(20.0, 5.0, 30.0, segments)
}

/// The analytic terrain used by benchmarks: heights in [0, 12] over [0, size]².
pub fn terrain_height(x: f64, y: f64) -> f64 {
    6.0 + 3.0 * (x / 9.0).sin() * (y / 13.0).cos()
        + 2.0 * ((x + 0.7 * y) / 4.3).sin()
        + 0.8 * ((0.6 * x - y) / 1.9).cos()
}

/// An open height-field mesh of `z = f(x, y)` over [0, size]² with `n` × `n` quads
/// (2n² triangles), vertices exactly on the surface.
pub fn terrain(n: usize, size: f64, f: impl Fn(f64, f64) -> f64 + Sync) -> Mesh {
    use rayon::prelude::*;
    let n = n.max(1);
    let h = size / n as f64;
    let vertices: Vec<DVec3> = (0..(n + 1) * (n + 1))
        .into_par_iter()
        .map(|k| {
            let (i, j) = (k % (n + 1), k / (n + 1));
            let (x, y) = (i as f64 * h, j as f64 * h);
            DVec3::new(x, y, f(x, y))
        })
        .collect();
    let idx = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut triangles = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            triangles.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            triangles.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    Mesh::new(vertices, triangles)
}

/// A closed solid under the height field `z = f(x, y)` (above `base`) over
/// [0, `nx`·`cell`] × [0, `ny`·`cell`]: `nx` × `ny` quads of two triangles on top, four
/// walls down to z = `base` and a bottom fan from its centre. Top vertices lie exactly on
/// the surface; outward normals, watertight, genus 0. Built directly (no welding), so it
/// is fast: 2 million triangles in well under a second.
pub fn terrain_solid(
    nx: usize,
    ny: usize,
    cell: f64,
    base: f64,
    f: impl Fn(f64, f64) -> f64,
) -> Mesh {
    let (nx, ny) = (nx.max(1), ny.max(1));
    let top = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut v: Vec<DVec3> = Vec::with_capacity((nx + 1) * (ny + 1) + 2 * (nx + ny) + 1);
    for j in 0..=ny {
        for i in 0..=nx {
            let (x, y) = (i as f64 * cell, j as f64 * cell);
            v.push(DVec3::new(x, y, f(x, y)));
        }
    }
    let mut t = Vec::with_capacity(2 * nx * ny + 6 * (nx + ny));
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (top(i, j), top(i + 1, j), top(i + 1, j + 1), top(i, j + 1));
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    // The boundary counter-clockwise seen from above, each top vertex with one below it.
    let ring: Vec<u32> = (0..nx)
        .map(|i| top(i, 0))
        .chain((0..ny).map(|j| top(nx, j)))
        .chain((1..=nx).rev().map(|i| top(i, ny)))
        .chain((1..=ny).rev().map(|j| top(0, j)))
        .collect();
    let below0 = v.len() as u32;
    for &k in &ring {
        let p = v[k as usize];
        v.push(DVec3::new(p.x, p.y, base));
    }
    let centre = v.len() as u32;
    v.push(DVec3::new(
        0.5 * nx as f64 * cell,
        0.5 * ny as f64 * cell,
        base,
    ));
    let n = ring.len();
    for k in 0..n {
        let (t0, t1) = (ring[k], ring[(k + 1) % n]);
        let (b0, b1) = (below0 + k as u32, below0 + ((k + 1) % n) as u32);
        t.push([b0, b1, t1]);
        t.push([b0, t1, t0]);
        t.push([centre, b1, b0]);
    }
    Mesh::new(v, t)
}

/// The example terrain's height: [`terrain_height`] on a 4 mm base, with a winding
/// V-shaped river valley (walls at 31°) cut into it along y ≈ 40 — its bottom is a
/// concave crease for pencil passes.
pub fn example_terrain_height(x: f64, y: f64) -> f64 {
    let land = 4.0 + terrain_height(x, y);
    let river = 5.0 + 0.6 * (y - 40.0 - 8.0 * (x / 15.0).sin()).abs();
    land.min(river)
}

/// The example freeform part: [`example_terrain_height`] over 100 × 80 mm on a 1 mm grid
/// (16,000 top triangles).
pub fn example_terrain() -> Mesh {
    terrain_solid(100, 80, 1.0, 0.0, example_terrain_height)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::validate;

    #[test]
    fn hemisphere_is_closed_and_on_the_sphere() {
        let m = example_hemisphere(64);
        let r = validate::report(&m);
        assert!(r.watertight, "{r:?}");
        assert_eq!(r.genus, 0);
        assert_eq!(r.inconsistent_edges, 0);
        let c = DVec3::new(0.0, 0.0, 5.0);
        for p in &m.vertices {
            if p.z > 5.0 + 1e-9 {
                assert!((p.distance(c) - 20.0).abs() < 1e-12);
            }
        }
        // Volume: block plus a little less than the half ball.
        let exact = 60.0 * 60.0 * 5.0 + 2.0 / 3.0 * std::f64::consts::PI * 8000.0;
        assert!(
            m.volume() < exact && m.volume() > exact * 0.99,
            "{}",
            m.volume()
        );
        assert_eq!(m.bounds().max, DVec3::new(30.0, 30.0, 25.0));
    }

    #[test]
    fn terrain_solid_is_closed_with_the_volume_under_its_surface() {
        // A plane z = 2 + x/10 over 10 × 5: the volume is the mean height times the area.
        let m = terrain_solid(10, 5, 1.0, 0.0, |x, _| 2.0 + 0.1 * x);
        let r = validate::report(&m);
        assert!(r.watertight, "{r:?}");
        assert_eq!((r.genus, r.inconsistent_edges), (0, 0));
        assert_eq!(m.triangles.len(), 2 * 50 + 3 * 30);
        assert!((m.volume() - 2.5 * 50.0).abs() < 1e-9, "{}", m.volume());
        let e = example_terrain();
        assert!(validate::report(&e).watertight);
        let b = e.bounds();
        assert_eq!((b.max.x, b.max.y, b.min.z), (100.0, 80.0, 0.0));
        assert!(b.min.z < 1e-12 && b.max.z < 16.0, "{b:?}");
    }

    #[test]
    fn terrain_has_two_triangles_per_quad() {
        let m = terrain(10, 5.0, terrain_height);
        assert_eq!(m.triangles.len(), 200);
        assert_eq!(m.vertices.len(), 121);
        for p in &m.vertices {
            assert_eq!(p.z, terrain_height(p.x, p.y));
        }
        assert_eq!(m.bounds().max.x, 5.0);
    }
}
