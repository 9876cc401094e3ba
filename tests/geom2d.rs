//! 2D geometry: slicing, regions, offsets, booleans, triangulation, extrusion, arc fitting,
//! silhouettes — known answers and property tests against brute-force rasters.

use proptest::prelude::*;
use std::f64::consts::{PI, TAU};
use swarf::geom::arcfit::{fit_path, fit_region, ArcFitOptions};
use swarf::geom::extrude::{self, heightfield_block, island_block, pocket_block};
use swarf::geom::mesh::box_mesh;
use swarf::geom::silhouette::silhouette;
use swarf::geom::slice::{slice, SliceOptions};
use swarf::geom::triangulate::triangulate;
use swarf::geom::{Contour, DVec2, DVec3, Mesh, Region, Segment};
use swarf::toolpath::{fit_moves, ArcDir, Move, Plane};

/// Area of the regular n-gon inscribed in a circle of radius r.
fn ngon(n: usize, r: f64) -> f64 {
    n as f64 / 2.0 * r * r * (TAU / n as f64).sin()
}

#[test]
fn pocket_block_sections_have_the_analytic_areas() {
    let m = pocket_block(64);
    let below = 4800.0 - ngon(64, 5.0);
    let above = below - (1100.0 + ngon(64, 5.0));
    // the shared reference model's polygonal section areas
    assert!((below - 4721.586287736352).abs() < 1e-7);
    assert!((above - 3543.172575493768).abs() < 1e-7);
    let s = slice(
        &m,
        &[0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 26.0],
        &SliceOptions::default(),
    );
    let a: Vec<f64> = s.iter().map(|l| l.region.area()).collect();
    // at a flat face the section is the one just below it
    let expect = [0.0, below, below, below, above, above, 0.0];
    for (got, want) in a.iter().zip(expect) {
        assert!((got - want).abs() < 1e-9, "{a:?}");
    }
    let lvl20 = &s[4].region;
    assert_eq!(lvl20.outers().count(), 1);
    assert_eq!(lvl20.holes().count(), 2);
    assert_eq!(s[2].region.holes().count(), 1);
    let perim = 280.0 + 64.0 * 10.0 * (PI / 64.0).sin();
    assert!((s[2].region.perimeter() - perim).abs() < 1e-9);
    for l in &s {
        assert_eq!(l.gaps_closed + l.open_chains, 0);
    }
    // outer loops counter-clockwise, holes clockwise, containment right
    assert!(lvl20.contains(DVec2::new(10.0, 10.0)));
    assert!(!lvl20.contains(DVec2::new(40.0, 30.0)));
    assert!(!lvl20.contains(DVec2::new(70.0, 30.0)));
    assert!(s[2].region.contains(DVec2::new(40.0, 30.0)));
}

#[test]
fn islands_inside_holes_are_outers() {
    let s = slice(&island_block(), &[4.0, 12.0], &SliceOptions::default());
    assert!((s[0].region.area() - 8000.0).abs() < 1e-9);
    let r = &s[1].region;
    assert!((r.area() - 3600.0).abs() < 1e-9);
    assert_eq!(r.outers().count(), 2);
    assert_eq!(r.holes().count(), 1);
    let faces = r.faces();
    assert_eq!(faces.len(), 2);
    assert!(faces
        .iter()
        .any(|f| (f.area() - 400.0).abs() < 1e-9 && f.holes.is_empty()));
    assert!(faces
        .iter()
        .any(|f| (f.area() - 3200.0).abs() < 1e-9 && f.holes.len() == 1));
}

#[test]
fn slicing_through_vertices_matches_the_limit_from_below() {
    // integer heights on a grid: levels at integers pass exactly through vertices and
    // along edges and through flat patches
    let m = heightfield_block(24, 24.0, 0.0, |x, y| {
        1.0 + ((x / 3.0).round() as i64 % 3 + (y / 4.0).round() as i64 % 2) as f64
    });
    let zs: Vec<f64> = vec![1.0, 2.0, 3.0, 4.0];
    let exact = slice(&m, &zs, &SliceOptions::default());
    let below: Vec<f64> = zs.iter().map(|z| z - 1e-9).collect();
    let near = slice(&m, &below, &SliceOptions::default());
    for (a, b) in exact.iter().zip(&near) {
        assert_eq!(a.open_chains + a.gaps_closed, 0, "z {}", a.z);
        assert!(
            (a.region.area() - b.region.area()).abs() < 1e-5,
            "z {}: {} vs {}",
            a.z,
            a.region.area(),
            b.region.area()
        );
        assert_eq!(a.region.loops().len(), b.region.loops().len());
    }
    assert!((exact[0].region.area() - 576.0).abs() < 1e-9);
}

#[test]
fn inverted_mesh_slices_the_same() {
    let mut m = pocket_block(32);
    for t in &mut m.triangles {
        t.swap(1, 2);
    }
    let s = slice(&m, &[20.0], &SliceOptions::default());
    let want = 4800.0 - ngon(32, 5.0) - (1100.0 + ngon(32, 5.0));
    assert!((s[0].region.area() - want).abs() < 1e-9);
}

/// A box whose one corner vertex is split in two, 1e-4 apart: a crack.
fn cracked_box() -> Mesh {
    let mut m = box_mesh(DVec3::ZERO, DVec3::new(4.0, 3.0, 2.0));
    let v = m.vertices[7];
    m.vertices.push(v + DVec3::new(1e-4, 0.0, 0.0));
    let new = (m.vertices.len() - 1) as u32;
    // unweld the corner in one wall triangle that spans z = 0..2 along edge 3-7
    let t = m
        .triangles
        .iter_mut()
        .find(|t| t.contains(&3) && t.contains(&7))
        .unwrap();
    for c in t.iter_mut().filter(|c| **c == 7) {
        *c = new;
    }
    m
}

#[test]
fn small_gaps_are_closed_and_reported() {
    let m = cracked_box();
    let s = slice(&m, &[1.0], &SliceOptions::default());
    assert!(s[0].gaps_closed >= 1);
    assert!(s[0].max_gap > 0.0 && s[0].max_gap < 1e-3);
    assert_eq!(s[0].open_chains, 0);
    assert!((s[0].region.area() - 12.0).abs() < 1e-3);
    let strict = SliceOptions {
        gap_tolerance: 0.0,
        ..Default::default()
    };
    let s = slice(&m, &[1.0], &strict);
    assert!(s[0].open_chains >= 1);
    assert_eq!(s[0].gaps_closed, 0);
}

#[test]
fn square_offset_outward_is_a2_4ar_pi_r2() {
    for (a, r) in [(10.0, 1.0), (3.0, 7.5), (100.0, 0.25)] {
        let sq = Region::rectangle(DVec2::ZERO, DVec2::splat(a));
        let o = sq.offset(r);
        let want = a * a + 4.0 * a * r + PI * r * r;
        assert!(
            (o.area() - want).abs() < 1e-9 * want,
            "{} vs {want}",
            o.area()
        );
        // the round joins are true arcs: four quarter circles
        let arcs = o.loops()[0]
            .vertices
            .iter()
            .filter(|v| v.bulge != 0.0)
            .count();
        assert_eq!(arcs, 4);
        let back = o.offset(-r);
        assert!((back.area() - a * a).abs() < 1e-6);
    }
}

#[test]
fn ring_offsets_have_the_analytic_areas() {
    // annulus of radii 10 and 4: growing by 2 gives radii 12 and 2; shrinking by 2.5
    // gives 7.5 and 6.5; shrinking by 3 makes it vanish
    let ring = Region::from_loops(vec![
        Contour::circle(DVec2::ZERO, 10.0),
        Contour::circle(DVec2::ZERO, 4.0),
    ]);
    assert!((ring.area() - PI * 84.0).abs() < 1e-9);
    let g = ring.offset(2.0);
    assert!((g.area() - PI * (144.0 - 4.0)).abs() < 1e-6);
    let s = ring.offset(-2.5);
    assert!((s.area() - PI * (56.25 - 42.25)).abs() < 1e-6);
    assert!(ring.offset(-3.0001).is_empty());
    assert!(ring.offset(6.0).holes().count() == 0);
}

#[test]
fn triangulated_slices_cover_the_section() {
    let s = slice(&pocket_block(64), &[20.0], &SliceOptions::default());
    let t = triangulate(&s[0].region, 0.01).unwrap();
    assert_eq!(t.conflicts, 0);
    assert!((t.area() - s[0].region.area()).abs() < 1e-9);
}

#[test]
fn extrusion_slices_back_to_its_region() {
    let r = Region::from_loops(vec![
        Contour::rounded_rectangle(DVec2::ZERO, DVec2::new(30.0, 20.0), 4.0),
        Contour::circle(DVec2::new(10.0, 10.0), 3.0),
    ]);
    let m = extrude::extrude(&r, -2.0, 5.0, 0.001).unwrap();
    let s = slice(&m, &[0.0], &SliceOptions::default());
    let flat = Region::from_polylines(r.to_polylines(0.001));
    assert!((s[0].region.area() - flat.area()).abs() < 1e-9);
    assert!((s[0].region.area() - r.area()).abs() < 0.1);
}

/// A star-shaped polygon around `c` with the given radii at evenly spaced angles.
fn star(c: DVec2, radii: &[f64], phase: f64) -> Contour {
    let n = radii.len();
    Contour::from_points(radii.iter().enumerate().map(|(i, r)| {
        let a = phase + TAU * i as f64 / n as f64;
        c + DVec2::new(a.cos(), a.sin()) * *r
    }))
}

fn star_region() -> impl Strategy<Value = Region> {
    (
        prop::collection::vec(4.0f64..10.0, 3..10),
        0.0f64..1.0,
        prop::option::of(0.5f64..1.8),
        -3.0f64..3.0,
        -3.0f64..3.0,
    )
        .prop_map(|(radii, phase, hole, cx, cy)| {
            let c = DVec2::new(cx, cy);
            let mut loops = vec![star(c, &radii, phase)];
            if let Some(h) = hole {
                loops.push(Contour::circle(c, h));
            }
            Region::from_loops(loops)
        })
}

/// Grid points over the box, `n` per side.
fn grid(min: DVec2, max: DVec2, n: usize) -> impl Iterator<Item = DVec2> {
    (0..n).flat_map(move |j| {
        (0..n).map(move |i| {
            DVec2::new(
                min.x + (max.x - min.x) * (i as f64 + 0.5) / n as f64,
                min.y + (max.y - min.y) * (j as f64 + 0.5) / n as f64,
            )
        })
    })
}

/// Largest distance from any of `pts` to the path, and whether the path is contiguous.
fn path_error(pts: &[DVec2], segs: &[Segment]) -> (f64, bool) {
    let contiguous = segs
        .windows(2)
        .all(|w| (w[0].end() - w[1].start()).length() < 1e-9);
    let err = pts
        .iter()
        .map(|p| {
            segs.iter()
                .map(|s| s.distance_to(*p))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    (err, contiguous)
}

#[test]
fn arcfit_of_an_open_sine_stays_within_tolerance() {
    let pts: Vec<DVec2> = (0..=400)
        .map(|i| {
            let x = i as f64 * 0.1;
            DVec2::new(x, 3.0 * (x / 4.0).sin())
        })
        .collect();
    for tol in [0.001, 0.01, 0.05] {
        let segs = fit_path(&pts, false, &ArcFitOptions::new(tol));
        let (err, contiguous) = path_error(&pts, &segs);
        assert!(contiguous);
        assert!(err <= tol, "tol {tol}: err {err}");
        assert!((segs[0].start() - pts[0]).length() < 1e-12);
        assert!((segs[segs.len() - 1].end() - pts[400]).length() < 1e-12);
        assert!(segs.len() < 100, "tol {tol}: {} segments", segs.len());
        // tangent continuity: consecutive segments meet at the same direction
        for w in segs.windows(2) {
            let (t0, t1) = (w[0].tangent_at(1.0), w[1].tangent_at(0.0));
            assert!(
                t0.dot(t1) > 0.999,
                "kink {} at {:?}",
                t0.dot(t1),
                w[0].end()
            );
        }
    }
}

#[test]
fn fit_moves_emits_g2_g3_in_the_right_plane() {
    // a half circle of radius 5 in the XZ plane at y = 2, from x = 5 over the top to x = -5
    let pts: Vec<DVec3> = (0..=90)
        .map(|i| {
            let a = std::f64::consts::PI * i as f64 / 90.0;
            DVec3::new(5.0 * a.cos(), 2.0, 5.0 * a.sin())
        })
        .collect();
    let moves = fit_moves(&pts, 0.001, 500.0);
    assert!(moves.len() <= 2, "{moves:?}");
    for m in &moves {
        let Move::Arc {
            center, plane, dir, ..
        } = m
        else {
            panic!("expected arcs: {moves:?}")
        };
        assert_eq!(*plane, Plane::XZ);
        assert!((*center - DVec3::new(0.0, 2.0, 0.0)).length() < 1e-3);
        // in (z, x) coordinates this half circle runs clockwise: G2 seen from +Y
        assert_eq!(*dir, ArcDir::Cw);
    }
    assert!((moves.last().unwrap().target().unwrap() - pts[90]).length() < 1e-12);
    // a polyline that is not planar in an axis plane stays linear
    let skew = [
        DVec3::ZERO,
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(2.0, 0.0, 3.0),
    ];
    assert!(fit_moves(&skew, 0.01, 100.0)
        .iter()
        .all(|m| matches!(m, Move::Linear { .. })));
}

#[test]
fn silhouette_of_the_island_block_is_its_outline() {
    let s = silhouette(&island_block());
    assert!((s.area() - 8000.0).abs() < 1e-6);
    assert_eq!(s.loops().len(), 1);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Every grid point well clear of the offset distance: it is inside the offset
    /// exactly when its distance to the region (outward) or to the outside (inward)
    /// says so.
    #[test]
    fn offsets_match_a_raster(r in star_region(), d in -2.5f64..3.0) {
        prop_assume!(d.abs() > 0.05);
        let o = r.offset(d);
        for l in o.loops() {
            prop_assert!(l.len() >= 2 && l.signed_area().abs() > 0.0);
        }
        let b = r.bounds().expanded(4.0);
        let margin = 1e-3;
        let mut checked = 0;
        for p in grid(b.min, b.max, 60) {
            let dist = r.boundary_distance(p);
            if (dist - d.abs()).abs() < margin {
                continue;
            }
            let inside = r.contains(p);
            let want = if d > 0.0 { inside || dist < d } else { inside && dist > -d };
            prop_assert_eq!(o.contains(p), want, "p {:?} d {} dist {}", p, d, dist);
            checked += 1;
        }
        prop_assert!(checked > 3000);
    }

    /// Booleans agree with the pointwise logic on every grid point away from both
    /// boundaries, and their areas add up.
    #[test]
    fn booleans_match_a_raster(a in star_region(), b in star_region(), dx in -6.0f64..6.0) {
        let b = b.translated(DVec2::new(dx, 1.0));
        let u = a.union(&b);
        let i = a.intersection(&b);
        let df = a.difference(&b);
        let x = a.xor(&b);
        let bb = a.bounds().union(&b.bounds()).expanded(1.0);
        let margin = 0.01;
        for p in grid(bb.min, bb.max, 50) {
            if a.boundary_distance(p) < margin || b.boundary_distance(p) < margin {
                continue;
            }
            let (ia, ib) = (a.contains(p), b.contains(p));
            prop_assert_eq!(u.contains(p), ia || ib);
            prop_assert_eq!(i.contains(p), ia && ib);
            prop_assert_eq!(df.contains(p), ia && !ib);
            prop_assert_eq!(x.contains(p), ia != ib);
        }
        let tol = 0.05;
        prop_assert!((u.area() + i.area() - a.area() - b.area()).abs() < tol);
        prop_assert!((df.area() + i.area() - a.area()).abs() < tol);
        prop_assert!((x.area() - (u.area() - i.area())).abs() < tol);
    }

    /// Extrude a random region, slice it anywhere between its caps: the section is the
    /// region's polygon exactly.
    #[test]
    fn slices_of_extrusions_are_the_region(r in star_region(), z in 0.01f64..9.99) {
        let m = extrude::extrude(&r, 0.0, 10.0, 0.01).unwrap();
        let s = slice(&m, &[z], &SliceOptions::default());
        let flat = Region::from_polylines(r.to_polylines(0.01));
        prop_assert!((s[0].region.area() - flat.area()).abs() < 1e-9);
        prop_assert_eq!(s[0].region.loops().len(), r.loops().len());
        prop_assert_eq!(s[0].gaps_closed + s[0].open_chains, 0);
    }

    /// Arc fitting an offset region (arcs flattened finely) keeps every input point
    /// within the tolerance and the area within tolerance × perimeter.
    #[test]
    fn arcfit_stays_within_tolerance(r in star_region(), d in 0.3f64..2.0, tol in 0.002f64..0.05) {
        let o = r.offset(d);
        let fitted = fit_region(&o, &ArcFitOptions::new(tol));
        prop_assert_eq!(fitted.loops().len(), o.loops().len());
        for (a, f) in o.loops().iter().zip(fitted.loops()) {
            let pts = a.to_polyline(tol * 0.1);
            let segs: Vec<Segment> = f.segments().collect();
            let (err, contiguous) = path_error(&pts, &segs);
            prop_assert!(contiguous);
            prop_assert!(err <= tol, "err {} tol {}", err, tol);
        }
        prop_assert!((fitted.area() - o.area()).abs() <= tol * o.perimeter());
    }

    /// Triangulations cover exactly the region.
    #[test]
    fn triangulations_cover_the_region(r in star_region()) {
        let t = triangulate(&r, 0.01).unwrap();
        let flat = Region::from_polylines(r.to_polylines(0.01));
        prop_assert!((t.area() - flat.area()).abs() < 1e-9);
        for tri in &t.triangles {
            let [p, q, s] = tri.map(|i| t.points[i as usize]);
            prop_assert!(flat.contains((p + q + s) / 3.0));
        }
    }
}
