//! From regions to closed meshes: extrusion, stacks of layers, and generators of the
//! test parts that tests, benchmarks and examples use (the project carries its own test
//! geometry; nothing depends on files outside the repository).
//!
//! Every mesh made here is closed, consistently oriented (normals outward) and welded:
//! walls and caps are built from the same flattened points.

use super::region::{Contour, Region};
use super::triangulate::{triangulate_loops, triangulate_where};
use super::{DVec2, Mesh, MeshBuilder};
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
    let mut polys: Vec<Vec<Vec<DVec2>>> = layers
        .iter()
        .map(|l| l.region.to_polylines(tolerance))
        .collect();
    split_shared_edges(layers, &mut polys);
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

/// Where touching layers share part of an edge (a step cut from the side: the upper
/// layer's wall runs along part of the lower one's), each loop gets the other's vertices
/// that lie inside its segments, so caps and walls meet edge to edge (no T-junctions).
/// Repeated until nothing changes, as a point can pass on through several layers.
fn split_shared_edges(layers: &[Layer], polys: &mut [Vec<Vec<DVec2>>]) {
    let touching = |i: usize| (layers[i].z1 - layers[i + 1].z0).abs() <= 1e-12;
    loop {
        let mut changed = false;
        for i in 0..polys.len() {
            let mut others: Vec<DVec2> = Vec::new();
            if i > 0 && touching(i - 1) {
                others.extend(polys[i - 1].iter().flatten());
            }
            if i + 1 < polys.len() && touching(i) {
                others.extend(polys[i + 1].iter().flatten());
            }
            if others.is_empty() {
                continue;
            }
            for l in polys[i].iter_mut() {
                let n = l.len();
                let mut out = Vec::with_capacity(n);
                for k in 0..n {
                    let (p, q) = (l[k], l[(k + 1) % n]);
                    out.push(p);
                    let d = q - p;
                    let len2 = d.length_squared();
                    if len2 == 0.0 {
                        continue;
                    }
                    let mut inside: Vec<(f64, DVec2)> = others
                        .iter()
                        .filter_map(|&o| {
                            let t = (o - p).dot(d) / len2;
                            let off = (o - p).perp_dot(d).abs() / len2.sqrt();
                            let gap = 1e-9 * len2.sqrt().max(1.0);
                            (t * len2.sqrt() > gap && (1.0 - t) * len2.sqrt() > gap && off < 1e-9)
                                .then_some((t, o))
                        })
                        .collect();
                    inside.sort_by(|a, b| a.0.total_cmp(&b.0));
                    inside.dedup_by(|a, b| (a.1 - b.1).length() < 1e-9);
                    changed |= !inside.is_empty();
                    out.extend(inside.into_iter().map(|(_, o)| o));
                }
                *l = out;
            }
        }
        if !changed {
            break;
        }
    }
}

/// Vertical walls along oriented loops (material on the left), normals outward.
fn walls(b: &mut MeshBuilder, loops: &[Vec<DVec2>], z0: f64, z1: f64) {
    for l in loops {
        loft(b, l, z0, l, z1);
    }
}

/// The band between loop `lo` at `z0` and loop `hi` at `z1` (same number of points, the
/// i-th of one above the i-th of the other, material on the left), normals outward.
fn loft(b: &mut MeshBuilder, lo: &[DVec2], z0: f64, hi: &[DVec2], z1: f64) {
    let n = lo.len().min(hi.len());
    for i in 0..n {
        let j = (i + 1) % n;
        let (a0, b0) = (lo[i].extend(z0), lo[j].extend(z0));
        let (a1, b1) = (hi[i].extend(z1), hi[j].extend(z1));
        b.add_triangle(a0, b0, b1);
        b.add_triangle(a0, b1, a1);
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

/// One cut of [`cut_block`]: the material inside `region` removed from the top of the
/// block down to `floor` (at or below the block's bottom: through).
#[derive(Debug, Clone, PartialEq)]
pub struct Cut {
    pub region: Region,
    pub floor: f64,
}

/// The block `min`..`max` × `z0`..`z1` with `cuts` taken out from the top: pockets,
/// holes, slots and steps at any depths, islands as holes of a cut's region, a cut
/// reaching over the block's side as a step or an open slot. Regions should be polygons
/// (see [`polygon_circle`]); a cut crossing the block's side must do so with edges
/// parallel to the axes, as the booleans' points are snapped back to the input
/// coordinates so that the layers' loops coincide exactly where they meet.
pub fn cut_block(min: DVec2, max: DVec2, z0: f64, z1: f64, cuts: &[Cut]) -> crate::Result<Mesh> {
    let ordered = z0 < z1 && min.x < max.x && min.y < max.y;
    if !ordered {
        return Err(crate::Error::invalid("cut_block: the block is empty"));
    }
    let block = Region::rectangle(min, max);
    let mut xs: Vec<f64> = vec![min.x, max.x];
    let mut ys: Vec<f64> = vec![min.y, max.y];
    for c in cuts {
        for l in c.region.loops() {
            for v in &l.vertices {
                xs.push(v.p.x);
                ys.push(v.p.y);
            }
        }
    }
    let snap = |v: f64, set: &[f64]| {
        set.iter()
            .copied()
            .find(|s| (s - v).abs() < 1e-6)
            .unwrap_or(v)
    };
    let mut levels: Vec<f64> = vec![z0, z1];
    levels.extend(cuts.iter().map(|c| c.floor).filter(|&f| f > z0 && f < z1));
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    let mut layers = Vec::new();
    for w in levels.windows(2) {
        let removed = cuts
            .iter()
            .filter(|c| c.floor <= w[0] + 1e-12)
            .fold(Region::new(), |acc, c| acc.union(&c.region));
        let region = if removed.is_empty() {
            block.clone()
        } else {
            let raw = block.difference(&removed);
            Region::from_loops(
                raw.into_loops()
                    .into_iter()
                    .map(|l| {
                        Contour::from_points(
                            l.vertices
                                .iter()
                                .map(|v| DVec2::new(snap(v.p.x, &xs), snap(v.p.y, &ys))),
                        )
                        .cleaned(1e-9)
                    })
                    .collect(),
            )
        };
        if region.is_empty() {
            break;
        }
        layers.push(Layer {
            z0: w[0],
            z1: w[1],
            region,
        });
    }
    stack(&layers, 1.0)
}

/// The pocket block (80 × 60 × 25, corner at the origin) with the pocket's walls drafted
/// by `draft_deg` from vertical: 40 × 30 with corners of radius 5 at the floor (z = 15),
/// each wall leaning out by 10 · tan(draft) at the top, the corners' radius growing by the
/// same; `per_quarter` chords per corner. No hole.
pub fn drafted_pocket_block(draft_deg: f64, per_quarter: usize) -> crate::Result<Mesh> {
    let d = 10.0 * draft_deg.to_radians().tan();
    if !d.is_finite() || !(0.0..15.0).contains(&d) {
        return Err(crate::Error::invalid(format!(
            "draft {draft_deg}° does not fit the pocket block"
        )));
    }
    let outer = Contour::rectangle(DVec2::ZERO, DVec2::new(80.0, 60.0)).to_polyline(1.0);
    let floor = polygon_rounded_rectangle(
        DVec2::new(20.0, 15.0),
        DVec2::new(60.0, 45.0),
        5.0,
        per_quarter,
    )
    .to_polyline(1.0);
    let mouth = polygon_rounded_rectangle(
        DVec2::new(20.0 - d, 15.0 - d),
        DVec2::new(60.0 + d, 45.0 + d),
        5.0 + d,
        per_quarter,
    )
    .to_polyline(1.0);
    let mut b = MeshBuilder::new(WELD);
    let t = triangulate_loops(std::slice::from_ref(&outer))?;
    cap(&mut b, &t.points, &t.triangles, 0.0, false);
    walls(&mut b, std::slice::from_ref(&outer), 0.0, 25.0);
    let t = triangulate_loops(&[outer.clone(), mouth.clone()])?;
    cap(&mut b, &t.points, &t.triangles, 25.0, true);
    let t = triangulate_loops(std::slice::from_ref(&floor))?;
    cap(&mut b, &t.points, &t.triangles, 15.0, true);
    // the pocket's wall: material outside, so the loops run clockwise
    let (lo, hi): (Vec<DVec2>, Vec<DVec2>) = (
        floor.iter().rev().copied().collect(),
        mouth.iter().rev().copied().collect(),
    );
    loft(&mut b, &lo, 15.0, &hi, 25.0);
    Ok(b.finish())
}

/// The boss plate (60 × 40 × 5, boss of diameter 20 to z = 15 at (30, 20)) with the
/// boss's top edge rounded to `fillet` mm: a surface of revolution whose quarter-circle
/// profile is drawn with `steps` chords, `segments` around (vertices on the true
/// torus).
pub fn filleted_boss_plate(fillet: f64, segments: usize, steps: usize) -> crate::Result<Mesh> {
    if !(fillet > 0.0 && fillet < 10.0) {
        return Err(crate::Error::invalid(format!(
            "fillet {fillet} does not fit the boss (0 < r < 10)"
        )));
    }
    let c = DVec2::new(30.0, 20.0);
    let ring = |rho: f64| -> Vec<DVec2> {
        (0..segments.max(3))
            .map(|i| c + rho * DVec2::from_angle(TAU * i as f64 / segments.max(3) as f64))
            .collect()
    };
    let plate = Contour::rectangle(DVec2::ZERO, DVec2::new(60.0, 40.0)).to_polyline(1.0);
    let mut b = MeshBuilder::new(WELD);
    let t = triangulate_loops(std::slice::from_ref(&plate))?;
    cap(&mut b, &t.points, &t.triangles, 0.0, false);
    walls(&mut b, std::slice::from_ref(&plate), 0.0, 5.0);
    let t = triangulate_loops(&[plate.clone(), ring(10.0)])?;
    cap(&mut b, &t.points, &t.triangles, 5.0, true);
    // profile (radius, z) from the boss's foot up the wall and round the fillet
    let mut profile = vec![(10.0, 5.0), (10.0, 15.0 - fillet)];
    let k = steps.max(1);
    for j in 1..=k {
        let a = FRAC_PI_2 * j as f64 / k as f64;
        profile.push((
            10.0 - fillet + fillet * a.cos(),
            15.0 - fillet + fillet * a.sin(),
        ));
    }
    for w in profile.windows(2) {
        loft(&mut b, &ring(w[0].0), w[0].1, &ring(w[1].0), w[1].1);
    }
    let top = ring(10.0 - fillet);
    let t = triangulate_loops(std::slice::from_ref(&top))?;
    cap(&mut b, &t.points, &t.triangles, 15.0, true);
    Ok(b.finish())
}

/// A closed block over [0, size]² whose top is the height field `height(x, y)` sampled on
/// an `n × n` grid (2n² top triangles, walls down to z = `base`, a fan of 4n triangles as
/// the bottom): large meshes with known heights for benchmarks and 3D tests. The square
/// case of [`super::generate::terrain_solid`].
pub fn heightfield_block(n: usize, size: f64, base: f64, height: impl Fn(f64, f64) -> f64) -> Mesh {
    let n = n.max(1);
    super::generate::terrain_solid(n, n, size / n as f64, base, height)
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
    fn cut_blocks_drafts_and_fillets_are_closed() {
        let cuts = [
            // a step along the +x side, an open slot across y, a pocket with an island
            Cut {
                region: Region::rectangle(DVec2::new(70.0, -5.0), DVec2::new(90.0, 65.0)),
                floor: 10.0,
            },
            Cut {
                region: Region::rectangle(DVec2::new(5.0, -5.0), DVec2::new(11.0, 65.0)),
                floor: 14.0,
            },
            Cut {
                region: Region::from_loops(vec![
                    Contour::rectangle(DVec2::new(20.0, 10.0), DVec2::new(60.0, 50.0)),
                    Contour::rectangle(DVec2::new(35.0, 25.0), DVec2::new(45.0, 35.0)),
                ]),
                floor: 8.0,
            },
            Cut {
                region: Region::from_contour(polygon_circle(DVec2::new(15.0, 30.0), 2.0, 24)),
                floor: -1.0,
            },
        ];
        let m = cut_block(DVec2::ZERO, DVec2::new(80.0, 60.0), 0.0, 20.0, &cuts).unwrap();
        let rep = report(&m);
        assert!(rep.watertight, "{:?}", rep.warnings);
        assert_eq!(rep.inconsistent_edges, 0);
        let a_hole = 12.0 * 4.0 * (TAU / 24.0).sin();
        let vol = 80.0 * 60.0 * 20.0
            - 10.0 * 10.0 * 60.0
            - 6.0 * 6.0 * 60.0
            - 12.0 * (1600.0 - 100.0)
            - 20.0 * a_hole;
        assert!((m.volume() - vol).abs() < 1e-6, "{} vs {vol}", m.volume());

        let d = 10.0 * 5f64.to_radians().tan();
        let m = drafted_pocket_block(5.0, 8).unwrap();
        let rep = report(&m);
        assert!(rep.watertight, "{:?}", rep.warnings);
        assert_eq!(rep.inconsistent_edges, 0);
        assert!(m.volume() < 80.0 * 60.0 * 25.0 - 10.0 * 1100.0);
        assert!(m.volume() > 80.0 * 60.0 * 25.0 - 10.0 * (40.0 + 2.0 * d) * (30.0 + 2.0 * d));

        let m = filleted_boss_plate(3.0, 48, 8).unwrap();
        let rep = report(&m);
        assert!(rep.watertight, "{:?}", rep.warnings);
        assert_eq!(rep.inconsistent_edges, 0);
        assert!(filleted_boss_plate(12.0, 48, 8).is_err());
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
