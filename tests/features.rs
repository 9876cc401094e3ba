//! Feature recognition (`plan::recognise`) on parts generated in code, each checked
//! against the numbers it was built with.

use proptest::prelude::*;
use std::f64::consts::{PI, TAU};
use swarf::geom::extrude::{
    cut_block, drafted_pocket_block, filleted_boss_plate, heightfield_block, pocket_block,
    polygon_circle, polygon_rounded_rectangle, Cut,
};
use swarf::geom::{Contour, DVec2, DVec3, Mesh, Region};
use swarf::plan::features::{Features, SurfaceKind};
use swarf::plan::recognise::{recognise, RecogniseOptions};

const TOL: f64 = 0.01;

fn rec(m: &Mesh) -> Features {
    recognise(m, &RecogniseOptions::default()).unwrap()
}

fn near(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn circle(c: (f64, f64), d: f64) -> Region {
    Region::from_contour(polygon_circle(DVec2::new(c.0, c.1), d / 2.0, 48))
}

/// A stadium from `a` to `b` (arc centres), `w` wide, ends drawn with 16 chords each.
fn stadium(a: DVec2, b: DVec2, w: f64) -> Region {
    let u = (b - a).normalize();
    let base = u.y.atan2(u.x);
    let mut pts = Vec::new();
    for (c, a0) in [(b, base - PI / 2.0), (a, base + PI / 2.0)] {
        for j in 0..=16 {
            pts.push(c + w / 2.0 * DVec2::from_angle(a0 + PI * j as f64 / 16.0));
        }
    }
    Region::from_contour(Contour::from_points(pts))
}

#[test]
fn pocket_block_gives_its_pocket_its_hole_top_and_outline() {
    let f = rec(&pocket_block(64));
    let a64 = 32.0 * 25.0 * (TAU / 64.0).sin();
    let top = f.top.unwrap();
    assert!(near(top.z, 25.0, 1e-9));
    assert!(
        near(top.area, 4800.0 - a64 - (1100.0 + a64), 1e-6),
        "{}",
        top.area
    );
    let o = f.outline.unwrap();
    assert!(near(o.region.area(), 4800.0, 1e-6) && o.top == 25.0 && o.bottom == 0.0);
    assert_eq!(f.pockets.len(), 1, "{:?}", f.pockets);
    let p = &f.pockets[0];
    assert!(near(p.floor, 15.0, 1e-9) && near(p.top, 25.0, 1e-9));
    // R5 corners drawn with 16 chords: the vertices are on the arc, the fit within TOL
    assert!(near(p.corner_radius, 5.0, TOL), "{}", p.corner_radius);
    // the narrowest place is the 30 mm width
    assert!(near(p.min_width, 30.0, 2.0 * TOL), "{}", p.min_width);
    assert_eq!(p.draft_deg, 0.0);
    assert!(p.islands.is_empty() && p.parent.is_none());
    assert!(
        near(p.region.area(), 1100.0 + 25.0 * PI, 0.2),
        "{}",
        p.region.area()
    );
    assert_eq!(f.holes.len(), 1);
    let h = f.holes[0];
    assert!((h.center - DVec2::new(70.0, 30.0)).length() < 1e-9);
    assert!(near(h.diameter, 10.0, 1e-9) && h.through && h.top == 25.0 && h.bottom == 0.0);
    assert!(f.slots.is_empty() && f.steps.is_empty() && f.surfaces.is_empty());
    assert!(f.notes.is_empty(), "{:?}", f.notes);
}

#[test]
fn through_and_blind_holes_of_several_sizes() {
    // (centre, diameter, floor): floor 0 or below is through
    let holes = [
        ((10.0, 10.0), 3.0, -1.0),
        ((30.0, 10.0), 6.0, 12.0),
        ((50.0, 10.0), 8.0, -1.0),
        ((70.0, 10.0), 10.0, 5.0),
        ((10.0, 40.0), 6.0, -1.0),
        ((50.0, 40.0), 8.0, -1.0),
        ((30.0, 40.0), 0.6, -1.0),
    ];
    let cuts: Vec<Cut> = holes
        .iter()
        .map(|&(c, d, floor)| Cut {
            region: circle(c, d),
            floor,
        })
        .collect();
    let m = cut_block(DVec2::ZERO, DVec2::new(80.0, 50.0), 0.0, 20.0, &cuts).unwrap();
    let f = rec(&m);
    assert!(
        f.pockets.is_empty() && f.slots.is_empty() && f.steps.is_empty(),
        "{f:?}"
    );
    assert_eq!(f.holes.len(), 6, "{:?}", f.holes);
    for &(c, d, floor) in &holes[..6] {
        let h = f
            .holes
            .iter()
            .find(|h| h.center.distance(DVec2::new(c.0, c.1)) < 1e-6)
            .unwrap();
        assert!(near(h.diameter, d, 1e-9), "{h:?}");
        assert_eq!(h.through, floor < 0.0);
        assert!(near(h.bottom, floor.max(0.0), 1e-9) && near(h.top, 20.0, 1e-9));
    }
    // the D0.6 hole is below the smallest diameter: said, not reported
    assert!(
        f.notes.iter().any(|n| n.contains("smaller than D1")),
        "{:?}",
        f.notes
    );
    let groups = swarf::plan::features::hole_groups(&f.holes, TOL);
    // through D8 × 2, D6, D3; blind D10, D6
    let sizes: Vec<(usize, f64, bool)> = groups
        .iter()
        .map(|g| (g.len(), (g[0].diameter * 1e6).round() / 1e6, g[0].through))
        .collect();
    assert_eq!(
        sizes,
        vec![
            (2, 8.0, true),
            (1, 6.0, true),
            (1, 3.0, true),
            (1, 10.0, false),
            (1, 6.0, false)
        ]
    );
}

#[test]
fn stepped_pocket_with_an_island_below_the_mouth() {
    let big = polygon_rounded_rectangle(DVec2::new(10.0, 10.0), DVec2::new(90.0, 70.0), 4.0, 8);
    let small = polygon_rounded_rectangle(DVec2::new(30.0, 25.0), DVec2::new(70.0, 55.0), 3.0, 8);
    let island = Contour::rectangle(DVec2::new(45.0, 35.0), DVec2::new(55.0, 45.0));
    let cuts = [
        Cut {
            region: Region::from_contour(big),
            floor: 20.0,
        },
        Cut {
            region: Region::from_loops(vec![small, island.clone()]),
            floor: 10.0,
        },
        Cut {
            region: Region::from_contour(island),
            floor: 16.0,
        },
    ];
    let m = cut_block(DVec2::ZERO, DVec2::new(100.0, 80.0), 0.0, 30.0, &cuts).unwrap();
    let f = rec(&m);
    assert_eq!(f.pockets.len(), 2, "{:?}", f.pockets);
    let outer = f
        .pockets
        .iter()
        .position(|p| near(p.floor, 20.0, 1e-9))
        .unwrap();
    let inner = f
        .pockets
        .iter()
        .position(|p| near(p.floor, 10.0, 1e-9))
        .unwrap();
    let (po, pi) = (&f.pockets[outer], &f.pockets[inner]);
    assert!(near(po.top, 30.0, 1e-9) && po.parent.is_none() && po.islands.is_empty());
    assert!(near(po.corner_radius, 4.0, TOL), "{}", po.corner_radius);
    assert!(near(pi.top, 20.0, 1e-9) && pi.parent == Some(outer));
    assert!(near(pi.corner_radius, 3.0, TOL), "{}", pi.corner_radius);
    assert_eq!(pi.islands.len(), 1);
    assert!(near(pi.islands[0].top, 16.0, 1e-9), "{:?}", pi.islands[0]);
    assert!(near(pi.islands[0].region.area(), 100.0, 1e-6));
    // between the island and the pocket's ±y walls: 10 mm (the narrowest)
    assert!(near(pi.min_width, 10.0, 2.0 * TOL), "{}", pi.min_width);
    assert!(near(po.min_width, 60.0, 2.0 * TOL), "{}", po.min_width);
    assert!(f.holes.is_empty() && f.slots.is_empty() && f.steps.is_empty());
}

#[test]
fn closed_and_open_slots() {
    let cuts = [
        Cut {
            region: stadium(DVec2::new(20.0, 20.0), DVec2::new(70.0, 20.0), 10.0),
            floor: 14.0,
        },
        Cut {
            region: Region::rectangle(DVec2::new(85.0, -5.0), DVec2::new(91.0, 65.0)),
            floor: 12.0,
        },
    ];
    let m = cut_block(DVec2::ZERO, DVec2::new(100.0, 60.0), 0.0, 20.0, &cuts).unwrap();
    let f = rec(&m);
    assert!(
        f.pockets.is_empty() && f.steps.is_empty(),
        "{:?} {:?}",
        f.pockets,
        f.steps
    );
    assert_eq!(f.slots.len(), 2, "{:?}", f.slots);
    let closed = f.slots.iter().find(|s| !s.open).unwrap();
    assert!(near(closed.width, 10.0, TOL) && near(closed.floor, 14.0, 1e-9));
    assert!(near(closed.top, 20.0, 1e-9));
    let ends = [closed.start, closed.end];
    for want in [DVec2::new(20.0, 20.0), DVec2::new(70.0, 20.0)] {
        assert!(ends.iter().any(|e| e.distance(want) < TOL), "{closed:?}");
    }
    let open = f.slots.iter().find(|s| s.open).unwrap();
    assert!(near(open.width, 6.0, 1e-6) && near(open.floor, 12.0, 1e-9));
    // open at both ends: the centre line runs across the part, x = 88
    assert!(near(open.start.x, 88.0, 1e-6) && near(open.end.x, 88.0, 1e-6));
    assert!(
        near((open.end - open.start).length(), 60.0, 1e-6),
        "{open:?}"
    );
}

#[test]
fn a_step_on_one_side() {
    let cuts = [Cut {
        region: Region::rectangle(DVec2::new(65.0, -5.0), DVec2::new(90.0, 65.0)),
        floor: 12.0,
    }];
    let m = cut_block(DVec2::ZERO, DVec2::new(80.0, 60.0), 0.0, 20.0, &cuts).unwrap();
    let f = rec(&m);
    assert!(
        f.pockets.is_empty() && f.slots.is_empty(),
        "{:?} {:?}",
        f.pockets,
        f.slots
    );
    assert_eq!(f.steps.len(), 1);
    let s = &f.steps[0];
    assert!(near(s.floor, 12.0, 1e-9) && near(s.top, 20.0, 1e-9));
    assert!(
        near(s.region.area(), 15.0 * 60.0, 1e-6),
        "{}",
        s.region.area()
    );
    assert!(near(f.top.unwrap().area, 65.0 * 60.0, 1e-6));
    assert!(near(f.outline.unwrap().region.area(), 4800.0, 1e-6));
}

#[test]
fn filleted_boss_is_a_fillet_of_its_radius() {
    for r in [2.0, 3.0, 5.0] {
        let f = rec(&filleted_boss_plate(r, 64, 8).unwrap());
        assert!(f.pockets.is_empty() && f.holes.is_empty(), "{f:?}");
        // The plate's top round the boss is cleared from the side: a step from the boss's
        // top down to z 5, its area the plate less the boss's foot (its 64 chords fitted
        // back to the circle they lie on).
        assert_eq!(f.steps.len(), 1, "{:?}", f.steps);
        let st = &f.steps[0];
        assert!(
            near(st.floor, 5.0, 1e-9) && near(st.top, 15.0, 1e-6),
            "{st:?}"
        );
        assert!(
            near(
                st.region.area(),
                2400.0 - std::f64::consts::PI * 100.0,
                0.05
            ),
            "{}",
            st.region.area()
        );
        assert_eq!(f.surfaces.len(), 1, "{:?}", f.surfaces);
        let s = &f.surfaces[0];
        assert_eq!(s.kind, SurfaceKind::Fillet);
        let got = s.radius.unwrap();
        assert!((got - r).abs() <= 0.02 * r, "r {r}: {got}");
        assert!(near(s.z_min, 15.0 - r, 1e-9) && near(s.z_max, 15.0, 1e-9));
        // the footprint is the ring between the top disc and the boss wall
        let ring = 32.0 * (100.0 - (10.0 - r) * (10.0 - r)) * (TAU / 64.0).sin();
        assert!(near(s.region.area(), ring, 1e-6), "{}", s.region.area());
        let top = f.top.unwrap();
        assert!(near(top.z, 15.0, 1e-9));
    }
}

#[test]
fn drafted_pocket_is_a_pocket_with_its_draft() {
    for draft in [2.0, 5.0, 10.0] {
        let f = rec(&drafted_pocket_block(draft, 8).unwrap());
        assert!(f.surfaces.is_empty(), "{:?}", f.surfaces);
        assert_eq!(f.pockets.len(), 1);
        let p = &f.pockets[0];
        assert!(near(p.floor, 15.0, 1e-9) && near(p.top, 25.0, 1e-9));
        // the corners lean out a little less than the walls: cos of half a chord's angle
        assert!(near(p.draft_deg, draft, 0.1), "{draft}: {}", p.draft_deg);
        assert!(near(p.corner_radius, 5.0, TOL), "{}", p.corner_radius);
        let d = 10.0 * draft.to_radians().tan();
        assert!(p.region.bounds().size().x > 40.0 + 2.0 * d - TOL);
    }
}

#[test]
fn a_sphere_is_all_surface_and_an_open_mesh_works_with_a_note() {
    let s = swarf::geom::mesh::sphere_mesh(DVec3::new(0.0, 0.0, 10.0), 10.0, 48);
    let f = rec(&s);
    assert!(f.pockets.is_empty() && f.holes.is_empty() && f.top.is_none());
    assert!(!f.surfaces.is_empty());
    assert!(f.surfaces.iter().all(|s| s.kind == SurfaceKind::Freeform));
    assert!(near(f.outline.unwrap().region.area(), 100.0 * PI, 2.0));

    // the pocket block without its bottom: still the pocket and the hole
    let mut m = pocket_block(64);
    m.triangles
        .retain(|t| t.iter().any(|&v| m.vertices[v as usize].z > 0.0));
    let f = rec(&m);
    assert!(
        f.notes.iter().any(|n| n.contains("not watertight")),
        "{:?}",
        f.notes
    );
    assert_eq!(f.pockets.len(), 1);
    assert_eq!(f.holes.len(), 1);

    let bad = RecogniseOptions {
        tolerance: -1.0,
        ..Default::default()
    };
    assert!(recognise(&pocket_block(16), &bad).is_err());
    assert!(recognise(&Mesh::new(vec![], vec![]), &RecogniseOptions::default()).is_err());
    let broken = Mesh::new(vec![DVec3::ZERO], vec![[0, 1, 2]]);
    assert!(recognise(&broken, &RecogniseOptions::default()).is_err());
}

#[test]
fn height_field_of_200k_triangles_is_one_freeform_surface() {
    let n = 316;
    let m = heightfield_block(n, 100.0, 0.0, |x, y| {
        10.0 + 2.0 * (x * 0.13).sin() * (y * 0.11).cos()
    });
    assert!(m.triangles.len() > 199_000);
    let t = std::time::Instant::now();
    let f = rec(&m);
    eprintln!(
        "recognise on {} triangles: {:?}",
        m.triangles.len(),
        t.elapsed()
    );
    assert!(f.pockets.is_empty() && f.holes.is_empty() && f.slots.is_empty());
    let free: Vec<_> = f
        .surfaces
        .iter()
        .filter(|s| s.kind == SurfaceKind::Freeform)
        .collect();
    assert_eq!(free.len(), 1, "{:?}", f.surfaces.len());
    assert!(near(free[0].region.area(), 10_000.0, 1e-6));
    assert!(free[0].z_min >= 8.0 - 1e-9 && free[0].z_max <= 12.0 + 1e-9);
}

/// What one cell of the property test's block holds.
#[derive(Debug, Clone)]
enum CellCut {
    Nothing,
    Pocket { w: f64, h: f64, r: f64, floor: f64 },
    Hole { d: f64, floor: f64 },
}

fn cell_cut() -> impl Strategy<Value = CellCut> {
    prop_oneof![
        Just(CellCut::Nothing),
        (12.0..24.0f64, 12.0..24.0f64, 0usize..4, 4.0..16.0f64).prop_map(|(w, h, r, floor)| {
            // keep it from being a slot: at most 1.8 times as long as wide
            let h = h.clamp(w / 1.8, w * 1.8);
            CellCut::Pocket {
                w,
                h,
                r: [0.0, 1.0, 2.5, 4.0][r],
                floor,
            }
        }),
        (3.0..10.0f64, prop_oneof![Just(-1.0), 4.0..16.0f64])
            .prop_map(|(d, floor)| CellCut::Hole { d, floor }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Rectangles (sharp or rounded) and circles cut into a block, one per cell of a
    /// 3 × 2 grid: the pockets and holes found are exactly those cut.
    #[test]
    fn features_found_are_the_ones_cut(cells in proptest::collection::vec(cell_cut(), 6)) {
        let mut cuts = Vec::new();
        for (i, c) in cells.iter().enumerate() {
            let centre = DVec2::new(15.0 + 30.0 * (i % 3) as f64, 15.0 + 30.0 * (i / 3) as f64);
            match *c {
                CellCut::Nothing => {}
                CellCut::Pocket { w, h, r, floor } => {
                    let half = DVec2::new(w, h) / 2.0;
                    let contour = if r > 0.0 {
                        polygon_rounded_rectangle(centre - half, centre + half, r, 8)
                    } else {
                        Contour::rectangle(centre - half, centre + half)
                    };
                    cuts.push(Cut { region: Region::from_contour(contour), floor });
                }
                CellCut::Hole { d, floor } => cuts.push(Cut {
                    region: Region::from_contour(polygon_circle(centre, d / 2.0, 40)),
                    floor,
                }),
            }
        }
        let m = cut_block(DVec2::ZERO, DVec2::new(90.0, 60.0), 0.0, 20.0, &cuts).unwrap();
        let f = rec(&m);
        prop_assert!(f.slots.is_empty() && f.steps.is_empty() && f.surfaces.is_empty());
        let want_pockets = cells.iter().filter(|c| matches!(c, CellCut::Pocket { .. })).count();
        let want_holes = cells.iter().filter(|c| matches!(c, CellCut::Hole { .. })).count();
        prop_assert_eq!(f.pockets.len(), want_pockets, "{:?}", f.pockets);
        prop_assert_eq!(f.holes.len(), want_holes, "{:?}", f.holes);
        for (i, c) in cells.iter().enumerate() {
            let centre = DVec2::new(15.0 + 30.0 * (i % 3) as f64, 15.0 + 30.0 * (i / 3) as f64);
            match *c {
                CellCut::Nothing => {}
                CellCut::Pocket { w, h, r, floor } => {
                    let p = f.pockets.iter().find(|p| p.region.contains(centre)).unwrap();
                    prop_assert!(near(p.floor, floor, 1e-9) && near(p.top, 20.0, 1e-9));
                    prop_assert!(near(p.corner_radius, r, TOL), "{} vs {}", p.corner_radius, r);
                    prop_assert!(near(p.min_width, w.min(h), 2.0 * TOL), "{} vs {}", p.min_width, w.min(h));
                    prop_assert!(p.islands.is_empty() && p.parent.is_none());
                }
                CellCut::Hole { d, floor } => {
                    let h = f.holes.iter().find(|h| h.center.distance(centre) < 1e-6).unwrap();
                    prop_assert!(near(h.diameter, d, 1e-9));
                    prop_assert_eq!(h.through, floor < 0.0);
                    prop_assert!(near(h.bottom, floor.max(0.0), 1e-9));
                }
            }
        }
    }
}
