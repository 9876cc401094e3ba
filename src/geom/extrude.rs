//! From regions to closed meshes: extrusion, stacks of layers, and generators of the
//! test parts that tests, benchmarks and examples use (the project carries its own test
//! geometry; nothing depends on files outside the repository).
//!
//! Every mesh made here is closed, consistently oriented (normals outward) and welded:
//! walls and caps are built from the same flattened points.

use super::region::{Contour, Region};
use super::triangulate::{triangulate_loops, triangulate_where};
use super::{DVec2, DVec3, Mesh, MeshBuilder};
use std::f64::consts::{FRAC_PI_2, TAU};

/// Weld tolerance (mm) used when assembling meshes here.
const WELD: f64 = 1e-7;

/// One slab of a [`stack`]: `region` extruded from `z0` up to `z1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    pub z0: f64,
    pub z1: f64,
    pub region: Region,
}

/// `region` extruded from `z0` to `z1` as a closed mesh (arcs flattened within
/// `tolerance`).
pub fn extrude(region: &Region, z0: f64, z1: f64, tolerance: f64) -> crate::Result<Mesh> {
    stack(
        &[Layer {
            z0,
            z1,
            region: region.clone(),
        }],
        tolerance,
    )
}

/// Layers stacked bottom to top (each `z0 < z1`, ordered by z, not overlapping) as one
/// closed mesh. Where a layer sits on the one below, the face between them is the
/// difference of their regions (up-facing where the lower one sticks out, down-facing
/// where the upper one overhangs). The loops of touching layers must be nested,
/// disjoint or identical — never crossing.
pub fn stack(layers: &[Layer], tolerance: f64) -> crate::Result<Mesh> {
    let mut b = MeshBuilder::new(WELD);
    let polys: Vec<Vec<Vec<DVec2>>> = layers
        .iter()
        .map(|l| l.region.to_polylines(tolerance))
        .collect();
    for (i, l) in layers.iter().enumerate() {
        if l.z0.is_nan() || l.z1.is_nan() || l.z0 >= l.z1 {
            return Err(crate::Error::invalid(format!(
                "layer {i}: z0 {} must be below z1 {}",
                l.z0, l.z1
            )));
        }
        if i > 0 && layers[i - 1].z1 > l.z0 + 1e-12 {
            return Err(crate::Error::invalid(format!(
                "layer {i} starts at z {} below the top {} of the layer under it",
                l.z0,
                layers[i - 1].z1
            )));
        }
        walls(&mut b, &polys[i], l.z0, l.z1);
        // the face under this layer
        let touching = i > 0 && (layers[i - 1].z1 - l.z0).abs() <= 1e-12;
        if touching {
            let (lo, hi) = (&layers[i - 1].region, &l.region);
            let mut all = polys[i - 1].clone();
            all.extend(polys[i].iter().cloned());
            let up = triangulate_where(&all, &|p| lo.contains(p) && !hi.contains(p))?;
            cap(&mut b, &up.points, &up.triangles, l.z0, true);
            let down = triangulate_where(&all, &|p| hi.contains(p) && !lo.contains(p))?;
            cap(&mut b, &down.points, &down.triangles, l.z0, false);
        } else {
            let t = triangulate_loops(&polys[i])?;
            cap(&mut b, &t.points, &t.triangles, l.z0, false);
        }
        // the top, unless the next layer sits on it (then the next one's bottom covers it)
        let next_touches = i + 1 < layers.len() && (layers[i + 1].z0 - l.z1).abs() <= 1e-12;
        if !next_touches {
            let t = triangulate_loops(&polys[i])?;
            cap(&mut b, &t.points, &t.triangles, l.z1, true);
        }
    }
    Ok(b.finish())
}

/// Vertical walls along oriented loops (material on the left), normals outward.
fn walls(b: &mut MeshBuilder, loops: &[Vec<DVec2>], z0: f64, z1: f64) {
    for l in loops {
        let n = l.len();
        for i in 0..n {
            let (p, q) = (l[i], l[(i + 1) % n]);
            let (a0, b0) = (p.extend(z0), q.extend(z0));
            let (a1, b1) = (p.extend(z1), q.extend(z1));
            b.add_triangle(a0, b0, b1);
            b.add_triangle(a0, b1, a1);
        }
    }
}

/// A horizontal cap of counter-clockwise triangles at `z`, facing up or down.
fn cap(b: &mut MeshBuilder, pts: &[DVec2], tris: &[[u32; 3]], z: f64, up: bool) {
    for t in tris {
        let [p, q, r] = t.map(|i| pts[i as usize].extend(z));
        if up {
            b.add_triangle(p, q, r);
        } else {
            b.add_triangle(p, r, q);
        }
    }
}

/// A regular `n`-gon inscribed in the circle of radius `r` about `c`, counter-clockwise,
/// first vertex at angle 0. Its area is `n/2 · r² · sin(2π/n)`.
pub fn polygon_circle(c: DVec2, r: f64, n: usize) -> Contour {
    let n = n.max(3);
    Contour::from_points((0..n).map(|i| {
        let a = TAU * i as f64 / n as f64;
        c + DVec2::new(a.cos(), a.sin()) * r
    }))
}

/// The rectangle `min`..`max` with corners rounded to `r`, each quarter circle drawn
/// with `per_quarter` chords (vertices on the true arc), counter-clockwise.
pub fn polygon_rounded_rectangle(min: DVec2, max: DVec2, r: f64, per_quarter: usize) -> Contour {
    let k = per_quarter.max(1);
    let centers = [
        (DVec2::new(max.x - r, min.y + r), -FRAC_PI_2),
        (DVec2::new(max.x - r, max.y - r), 0.0),
        (DVec2::new(min.x + r, max.y - r), FRAC_PI_2),
        (DVec2::new(min.x + r, min.y + r), 2.0 * FRAC_PI_2),
    ];
    let mut pts = Vec::with_capacity(4 * (k + 1));
    for (c, a0) in centers {
        for j in 0..=k {
            let a = a0 + FRAC_PI_2 * j as f64 / k as f64;
            pts.push(c + DVec2::new(a.cos(), a.sin()) * r);
        }
    }
    Contour::from_points(pts)
}

/// The pocket block, the reference part of the 2.5D tests: a block 80 × 60 × 25 with its
/// corner at the origin, a pocket [20, 60] × [15, 45] from the top down to a floor at
/// z = 15 with vertical corners of radius 5, and a through hole of diameter 10 at
/// (70, 30). Circles are drawn with `segments_per_circle` chords (64 in the shared
/// reference model, whose sections have areas 4800 − A₆₄ below the floor and
/// 4800 − A₆₄ − (1100 + A₆₄) above it, A₆₄ = 32 · 25 · sin(2π/64)).
pub fn pocket_block(segments_per_circle: usize) -> Mesh {
    let n = segments_per_circle.max(4);
    let outer = Contour::rectangle(DVec2::ZERO, DVec2::new(80.0, 60.0));
    let hole = polygon_circle(DVec2::new(70.0, 30.0), 5.0, n);
    let pocket = polygon_rounded_rectangle(
        DVec2::new(20.0, 15.0),
        DVec2::new(60.0, 45.0),
        5.0,
        (n / 4).max(1),
    );
    let lower = Region::from_loops(vec![outer.clone(), hole.clone()]);
    let upper = Region::from_loops(vec![outer, hole, pocket]);
    stack(
        &[
            Layer {
                z0: 0.0,
                z1: 15.0,
                region: lower,
            },
            Layer {
                z0: 15.0,
                z1: 25.0,
                region: upper,
            },
        ],
        1.0,
    )
    .expect("the pocket block is a valid stack")
}

/// A plate 60 × 40 × 5 (corner at the origin) with a cylindrical boss of diameter 20 and
/// height 10 on top at (30, 20): an outside profile around a round feature, and a
/// z-level part whose slices change between z 5 and 15.
pub fn boss_plate(segments_per_circle: usize) -> Mesh {
    let plate = Region::rectangle(DVec2::ZERO, DVec2::new(60.0, 40.0));
    let boss = Region::from_contour(polygon_circle(
        DVec2::new(30.0, 20.0),
        10.0,
        segments_per_circle,
    ));
    stack(
        &[
            Layer {
                z0: 0.0,
                z1: 5.0,
                region: plate,
            },
            Layer {
                z0: 5.0,
                z1: 15.0,
                region: boss,
            },
        ],
        1.0,
    )
    .expect("the boss plate is a valid stack")
}

/// A block 100 × 80 × 20 (corner at the origin) with a pocket [10, 90] × [10, 70] down to
/// z = 8 that holds a square island [40, 60] × [30, 50] standing to the full height:
/// islands inside holes for pocketing tests. Sections: 8000 below z 8; above it
/// 8000 − 4800 + 400 = 3600 in two outer loops and one hole.
pub fn island_block() -> Mesh {
    let outer = Contour::rectangle(DVec2::ZERO, DVec2::new(100.0, 80.0));
    let pocket = Contour::rectangle(DVec2::new(10.0, 10.0), DVec2::new(90.0, 70.0));
    let island = Contour::rectangle(DVec2::new(40.0, 30.0), DVec2::new(60.0, 50.0));
    stack(
        &[
            Layer {
                z0: 0.0,
                z1: 8.0,
                region: Region::from_contour(outer.clone()),
            },
            Layer {
                z0: 8.0,
                z1: 20.0,
                region: Region::from_loops(vec![outer, pocket, island]),
            },
        ],
        1.0,
    )
    .expect("the island block is a valid stack")
}

/// A closed block over [0, size]² whose top is the height field `height(x, y)` sampled on
/// an `n × n` grid (2n² top triangles, walls down to z = `base`, a fan of 4n triangles as
/// the bottom): large meshes with known heights for benchmarks and 3D tests. Built
/// directly (no welding), so it is fast: 2 million triangles in well under a second.
pub fn heightfield_block(
    n: usize,
    size: f64,
    base: f64,
    height: impl Fn(f64, f64) -> f64 + Sync,
) -> Mesh {
    let n = n.max(1);
    let m = n + 1;
    let h = size / n as f64;
    let mut vertices = Vec::with_capacity(m * m + 4 * n + 1);
    for j in 0..m {
        for i in 0..m {
            let (x, y) = (i as f64 * h, j as f64 * h);
            vertices.push(DVec3::new(x, y, height(x, y)));
        }
    }
    let top = |i: usize, j: usize| (j * m + i) as u32;
    let mut triangles = Vec::with_capacity(2 * n * n + 12 * n);
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (top(i, j), top(i + 1, j), top(i + 1, j + 1), top(i, j + 1));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    // boundary of the top grid, counter-clockwise seen from above
    let mut ring: Vec<u32> = Vec::with_capacity(4 * n);
    ring.extend((0..n).map(|i| top(i, 0)));
    ring.extend((0..n).map(|j| top(n, j)));
    ring.extend((0..n).map(|i| top(n - i, n)));
    ring.extend((0..n).map(|j| top(0, n - j)));
    let bottom0 = vertices.len() as u32;
    for &t in &ring {
        let p = vertices[t as usize];
        vertices.push(DVec3::new(p.x, p.y, base));
    }
    let k = ring.len();
    for s in 0..k {
        let (a, b) = (ring[s], ring[(s + 1) % k]);
        let (a0, b0) = (bottom0 + s as u32, bottom0 + ((s + 1) % k) as u32);
        triangles.push([a0, b0, b]);
        triangles.push([a0, b, a]);
    }
    let centre = vertices.len() as u32;
    vertices.push(DVec3::new(size / 2.0, size / 2.0, base));
    for s in 0..k {
        let (a0, b0) = (bottom0 + s as u32, bottom0 + ((s + 1) % k) as u32);
        triangles.push([centre, b0, a0]);
    }
    Mesh::new(vertices, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::validate::report;

    #[test]
    fn extruded_ring_is_closed_with_exact_volume() {
        let r = Region::from_loops(vec![
            Contour::rectangle(DVec2::ZERO, DVec2::splat(10.0)),
            Contour::rectangle(DVec2::splat(3.0), DVec2::splat(7.0)),
        ]);
        let m = extrude(&r, 1.0, 3.0, 0.01).unwrap();
        let rep = report(&m);
        assert!(rep.watertight, "{:?}", rep.warnings);
        assert_eq!(rep.inconsistent_edges, 0);
        assert!((m.volume() - 84.0 * 2.0).abs() < 1e-9);
    }

    #[test]
    fn generated_parts_are_closed() {
        for (m, vol) in [
            (
                pocket_block(64),
                80.0 * 60.0 * 25.0
                    - 25.0 * 32.0 * 25.0 * (TAU / 64.0).sin()
                    - 10.0 * (1100.0 + 32.0 * 25.0 * (TAU / 64.0).sin()),
            ),
            (
                boss_plate(32),
                60.0 * 40.0 * 5.0 + 10.0 * 16.0 * 100.0 * (TAU / 32.0).sin(),
            ),
            (island_block(), 8000.0 * 8.0 + 3600.0 * 12.0),
        ] {
            let rep = report(&m);
            assert!(rep.watertight, "{:?}", rep.warnings);
            assert_eq!(rep.inconsistent_edges, 0);
            assert!((m.volume() - vol).abs() < 1e-6, "{} vs {vol}", m.volume());
        }
    }

    #[test]
    fn heightfield_is_closed() {
        let m = heightfield_block(8, 10.0, -1.0, |x, y| 1.0 + 0.1 * x + 0.2 * y);
        let rep = report(&m);
        assert!(rep.watertight, "{:?}", rep.warnings);
        assert_eq!(rep.inconsistent_edges, 0);
        // volume of the plane 1 + 0.1x + 0.2y over [0,10]² above z = -1
        assert!((m.volume() - 100.0 * (2.0 + 0.5 + 1.0)).abs() < 1e-9);
    }
}
