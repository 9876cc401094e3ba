//! V-carving (`kind = "vcarve"`): the tip follows the medial axis at the depth where the
//! cone's edge meets the walls. Known answers: with a 90° bit the depth at a point is its
//! distance d to the boundary, so the carved volume of a W × L rectangle (W ≤ L) is
//! ∫ d dA = W²L/4 − W³/12 (a hipped roof: the square W = L gives the pyramid W³/6), and a
//! disc of radius R gives a cone of height R, volume π R³ / 3.

use std::f64::consts::PI;
use swarf::cam::vcarve::medial_axis;
use swarf::geom::region::Region;
use swarf::geom::DVec2;
use swarf::job::{Job, JobOutput};
use swarf::progress::Progress;
use swarf::sim::{SimConfig, SimTools, Simulation};

const TOOLS: &str = r#"
[[tool]]
number = 1
kind = "vbit"
diameter = 12.0
angle = 90.0
flute_length = 10.0
feed = 600.0
plunge_feed = 200.0

[[tool]]
number = 2
kind = "flat"
diameter = 3.0
flute_length = 10.0
"#;

fn job(name: &str, ops: &str) -> Job {
    let dir = std::env::temp_dir().join(format!("swarf-vcarve-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A sign: a 30 × 10 mm rectangle on layer SIGN (SVG user units are mm here).
    std::fs::write(
        dir.join("sign.svg"),
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="40mm" height="20mm" viewBox="0 0 40 20">
<g id="SIGN"><rect x="5" y="5" width="30" height="10" fill="none" stroke="black"/></g></svg>"#,
    )
    .unwrap();
    // Keys before the first table go on top of the job.
    let (head, ops) = ops.split_at(ops.find("[[").unwrap_or(0));
    let text = format!(
        "machine = \"grbl-3018\"\n{head}{TOOLS}\n[stock]\nmin = [0.0, 0.0, 0.0]\nmax = [40.0, 20.0, 8.0]\n[origin]\nx = \"min\"\ny = \"min\"\nz = \"top\"\n{ops}"
    );
    let path = dir.join("job.toml");
    std::fs::write(&path, &text).unwrap();
    Job::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn carve(name: &str, ops: &str) -> (Job, JobOutput, Simulation) {
    let job = job(name, ops);
    let out = job.run(&Progress::none()).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(
        &out.toolpath,
        &SimTools::library(&job.tools),
        &job.stock,
        &SimConfig {
            resolution: 0.1,
            ..Default::default()
        },
    )
    .unwrap();
    sim.run(&Progress::none()).unwrap();
    (job, out, sim)
}

/// Largest difference between the simulated top and `expected(x, y)` (work Z, 0 at the top)
/// over every cell.
fn worst_cell(sim: &Simulation, expected: impl Fn(DVec2) -> f64) -> (f64, DVec2) {
    let g = sim.grid();
    let mut worst = (0.0, DVec2::ZERO);
    for j in 0..g.ny {
        for i in 0..g.nx {
            let c = g.center(i, j);
            let top = sim.stock().top(i, j).unwrap();
            let e = (top - expected(c)).abs();
            if e > worst.0 {
                worst = (e, c);
            }
        }
    }
    worst
}

/// Distance from `p` inside the rectangle [x0, x1] × [y0, y1] to its boundary; 0 outside.
fn rect_depth(p: DVec2, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
    (p.x - x0)
        .min(x1 - p.x)
        .min(p.y - y0)
        .min(y1 - p.y)
        .max(0.0)
}

#[test]
fn a_rectangle_is_carved_to_its_hipped_roof_and_nothing_outside_is_touched() {
    let (_, out, sim) = carve(
        "rect",
        "[[operation]]\nkind = \"vcarve\"\ntool = 1\nregion = { rectangle = [5.0, 5.0, 35.0, 15.0] }\n",
    );
    let r = &out.reports[0];
    assert!(r.uncut.is_empty() && r.warnings.is_empty(), "{r:?}");
    // Every cell at the depth of its distance to the walls (0 outside), within the
    // path's tolerance and the cone sampled at cell centres.
    let (err, at) = worst_cell(&sim, |c| -rect_depth(c, 5.0, 5.0, 35.0, 15.0));
    assert!(err < 0.03, "{err} mm off at {at}");
    // W = 10, L = 30: 100 · 30 / 4 − 1000 / 12 = 666.667 mm³.
    let want = 100.0 * 30.0 / 4.0 - 1000.0 / 12.0;
    let got = sim.removed_volume();
    assert!((got - want).abs() < 0.01 * want, "{got} vs {want}");
}

#[test]
fn a_drawings_shape_is_carved_like_the_same_region() {
    // The SVG's y points down; the drawing flips it up, and the rectangle is symmetric in
    // the stock, so the carving is the region test's.
    let (_, _, sim) = carve(
        "svg",
        "drawing = \"sign.svg\"\n[[operation]]\nkind = \"vcarve\"\ntool = 1\nlayer = \"SIGN\"\n",
    );
    let want = 100.0 * 30.0 / 4.0 - 1000.0 / 12.0;
    let got = sim.removed_volume();
    assert!((got - want).abs() < 0.01 * want, "{got} vs {want}");
}

#[test]
fn a_disc_is_a_cone_cut_from_one_point() {
    let (_, out, sim) = carve(
        "disc",
        "[[operation]]\nkind = \"vcarve\"\ntool = 1\nregion = { circle = [20.0, 10.0, 4.0] }\n",
    );
    let c0 = DVec2::new(20.0, 10.0);
    let (err, at) = worst_cell(&sim, |c| -(4.0 - c.distance(c0)).max(0.0));
    assert!(err < 0.03, "{err} mm off at {at}");
    let want = PI * 64.0 / 3.0;
    let got = sim.removed_volume();
    assert!((got - want).abs() < 0.01 * want, "{got} vs {want}");
    // The radii of a circle cut nothing the centre's cone does not: pruned, so the
    // carving is a plunge and not a star of spokes.
    assert!(out.reports[0].cutting_mm < 10.0, "{:?}", out.reports[0]);
}

#[test]
fn max_depth_cuts_the_walls_and_leaves_the_floor_for_a_flat_tool() {
    let (_, out, sim) = carve(
        "floor",
        "[[operation]]\nkind = \"vcarve\"\ntool = 1\nmax_depth = 3.0\nstepdown = 1.5\nregion = { rectangle = [5.0, 5.0, 35.0, 15.0] }\n",
    );
    // Within 3 mm of the walls the V is exact (the pass along the boundary offset in by 3
    // at depth 3 reaches them); inside that, the 4 × 24 floor is cut to between 2 and 3
    // deep: the centre line's pass and the offset pass 2 mm apart leave ridges 1 mm high.
    let (err, at) = worst_cell(&sim, |c| {
        let d = rect_depth(c, 5.0, 5.0, 35.0, 15.0);
        if d <= 3.0 {
            -d
        } else {
            sim.stock()
                .top(
                    ((c.x - sim.grid().origin.x) / 0.1) as usize,
                    ((c.y - sim.grid().origin.y) / 0.1) as usize,
                )
                .unwrap()
                .clamp(-3.0, -2.0)
        }
    });
    assert!(err < 0.03, "{err} mm off at {at}");
    let uncut = &out.reports[0].uncut;
    assert!(
        uncut.len() == 1 && uncut[0].contains("flat floor"),
        "{uncut:?}"
    );
}

#[test]
fn the_axis_of_a_ring_is_its_middle_circle() {
    // Between radii 5 and 9 the largest discs have radius 2 and centres on radius 7.
    let ring = Region::circle(DVec2::ZERO, 9.0).difference(&Region::circle(DVec2::ZERO, 5.0));
    let axis = medial_axis(&ring, 0.1, 0.005).unwrap();
    let pts: Vec<_> = axis.iter().flatten().collect();
    assert!(pts.len() > 100, "{}", pts.len());
    for a in &pts {
        assert!((a.p.length() - 7.0).abs() < 0.02, "{a:?}");
        assert!((a.r - 2.0).abs() < 0.02, "{a:?}");
    }
}

#[test]
fn an_l_shape_keeps_its_corner_branches_to_the_tips() {
    // An L of two 4 mm wide legs: every convex corner is reached at depth 0, the reflex
    // corner is not on the axis, and the axis runs down the middle of each leg.
    let l = Region::from_polylines([vec![
        DVec2::new(0.0, 0.0),
        DVec2::new(20.0, 0.0),
        DVec2::new(20.0, 4.0),
        DVec2::new(4.0, 4.0),
        DVec2::new(4.0, 20.0),
        DVec2::new(0.0, 20.0),
    ]]);
    let axis = medial_axis(&l, 0.1, 0.005).unwrap();
    let pts: Vec<_> = axis.iter().flatten().collect();
    for tip in [
        [0.0, 0.0],
        [20.0, 0.0],
        [20.0, 4.0],
        [4.0, 20.0],
        [0.0, 20.0],
    ] {
        let t = DVec2::from_array(tip);
        assert!(
            pts.iter().any(|a| a.p.distance(t) < 1e-9 && a.r == 0.0),
            "corner {t} not reached"
        );
    }
    assert!(pts.iter().all(|a| a.p.distance(DVec2::new(4.0, 4.0)) > 1.0));
    // Along the middle of the horizontal leg the disc radius is the half width.
    let mid: Vec<_> = pts.iter().filter(|a| a.p.x > 8.0 && a.p.x < 16.0).collect();
    assert!(!mid.is_empty());
    for a in mid {
        assert!(
            (a.p.y - 2.0).abs() < 0.02 && (a.r - 2.0).abs() < 0.02,
            "{a:?}"
        );
    }
}

#[test]
fn a_tool_that_is_not_a_v_bit_or_no_shape_is_refused_clearly() {
    let job = job(
        "flat",
        "[[operation]]\nkind = \"vcarve\"\ntool = 2\nregion = { circle = [20.0, 10.0, 4.0] }\n",
    );
    let e = job.run(&Progress::none()).unwrap_err().to_string();
    assert!(e.contains("V-bit") && e.contains("tool 2"), "{e}");
    let job = self::job("none", "[[operation]]\nkind = \"vcarve\"\ntool = 1\n");
    let e = job.run(&Progress::none()).unwrap_err().to_string();
    assert!(e.contains("region") || e.contains("drawing"), "{e}");
    let job = self::job(
        "sample",
        "[[operation]]\nkind = \"vcarve\"\ntool = 1\nsample = -1.0\nregion = { circle = [20.0, 10.0, 4.0] }\n",
    );
    let e = job.run(&Progress::none()).unwrap_err().to_string();
    assert!(e.contains("sample"), "{e}");
}

#[test]
fn random_star_shapes_give_an_axis_inside_them_without_panics() {
    // Star polygons with random radii (some spiky, some nearly degenerate), seeded.
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..40 {
        let n = 3 + (rnd() * 20.0) as usize;
        let pts: Vec<DVec2> = (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                let r = 1.0 + 9.0 * rnd();
                DVec2::new(r * a.cos(), r * a.sin())
            })
            .collect();
        let region = Region::from_polylines([pts]);
        let axis = medial_axis(&region, 0.2, 0.01).unwrap_or_else(|e| panic!("case {case}: {e}"));
        for a in axis.iter().flatten() {
            // Every point of the axis lies in the shape (or on its boundary, at a corner),
            // and its radius is its distance to the boundary.
            let d = region.boundary_distance(a.p);
            assert!((a.r - d).abs() < 1e-6, "case {case}: {a:?} vs {d}");
            assert!(
                a.r < 1e-9 || region.contains(a.p),
                "case {case}: {a:?} outside"
            );
        }
    }
}
