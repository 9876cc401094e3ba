//! 2.5D operations through the job runner: face, drill, profile, pocket, z-level roughing.

use swarf::geom::DVec2;
use swarf::job::{Job, JobOutput};
use swarf::progress::Progress;
use swarf::toolpath::{Move, Toolpath};

const TOOLS: &str = r#"
[[tool]]
number = 1
kind = "flat"
diameter = 6.0
flute_length = 20.0
feed = 800.0
plunge_feed = 200.0
stepdown = 2.0
stepover = 2.4

[[tool]]
number = 2
kind = "drill"
diameter = 5.0
flute_length = 40.0
"#;

fn run(body: &str) -> (Job, JobOutput) {
    let text = format!("machine = \"grbl-3018\"\n{TOOLS}\n{body}");
    let job = Job::parse(&text, std::path::Path::new("test.toml")).expect("job parses");
    let out = job.run(&Progress::none()).expect("job runs");
    (job, out)
}

fn run_err(body: &str) -> swarf::Error {
    let text = format!("machine = \"grbl-3018\"\n{TOOLS}\n{body}");
    match Job::parse(&text, std::path::Path::new("test.toml")) {
        Err(e) => e,
        Ok(job) => job.run(&Progress::none()).expect_err("job must fail"),
    }
}

const STOCK: &str = r#"
[stock]
min = [0.0, 0.0, 0.0]
max = [40.0, 30.0, 10.0]
[origin]
x = "min"
y = "min"
z = "top"
"#;

/// Lowest Z reached by feed moves and the cut depth reached inside the stock.
fn min_feed_z(tp: &Toolpath) -> f64 {
    tp.sample(None, 0.01)
        .iter()
        .filter(|(_, rapid)| !rapid)
        .map(|(p, _)| p.z)
        .fold(f64::INFINITY, f64::min)
}

/// No rapid move goes below `z` except straight down to a feed height above `floor`.
fn rapids_stay_above(tp: &Toolpath, z: f64) {
    for st in tp.walk(None) {
        if let Move::Rapid { to } = st.mv {
            let horizontal = st.from.truncate().distance(to.truncate()) > 1e-9;
            if horizontal {
                assert!(
                    to.z >= z - 1e-9 && st.from.z >= z - 1e-9,
                    "horizontal rapid below {z}: {} -> {to}",
                    st.from
                );
            }
        }
    }
}

#[test]
fn face_job_brings_the_top_down_in_steps_from_outside() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 3.0\nstepdown = 1.0\n"
    ));
    let tp = &out.toolpath;
    assert!((min_feed_z(tp) + 3.0).abs() < 1e-9);
    // Stock is 40 x 30 with the origin at its top front left corner.
    // Every descent below the top happens outside the stock (|x| beyond the edge + r).
    for st in tp.walk(None) {
        if let Move::Linear { to, .. } = st.mv {
            if to.z < st.from.z - 1e-9 && to.z < 0.0 {
                let p = to.truncate();
                let outside = p.x < -3.0 || p.x > 43.0 || p.y < -3.0 || p.y > 33.0;
                assert!(outside, "descent into the stock at {to}");
            }
        }
    }
    let r = &out.reports[0];
    assert!(r.uncut.is_empty() && r.cutting_mm > 3.0 * 40.0 * 30.0 / 2.4);
    // The report's lengths match the canon.
    let l = tp.lengths(None);
    assert!((l.feed - r.cutting_mm - r.air_mm).abs() < 1e-6);
    rapids_stay_above(tp, 2.0);
}

#[test]
fn face_below_the_stock_bottom_is_reported() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 12.0\npattern = \"spiral\"\n"
    ));
    let r = &out.reports[0];
    assert_eq!(r.uncut.len(), 1, "{:?}", r.uncut);
    assert!(r.uncut[0].contains("below the stock bottom"));
    assert!((min_feed_z(&out.toolpath) + 10.0).abs() < 1e-9);
}

#[test]
fn unknown_operation_keys_are_refused_with_the_line() {
    let e = run_err(&format!(
        "{STOCK}\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 1.0\nstep_down = 1.0\n"
    ));
    assert!(e.message.contains("step_down"), "{e}");
    assert!(e.location.line.is_some());
}

/// Shortest open route from `start` through all `pts` (brute force).
fn best_route(start: DVec2, pts: &[DVec2]) -> f64 {
    fn go(cur: DVec2, left: &mut Vec<DVec2>, acc: f64, best: &mut f64) {
        if acc >= *best {
            return;
        }
        if left.is_empty() {
            *best = acc;
            return;
        }
        for i in 0..left.len() {
            let p = left.swap_remove(i);
            go(p, left, acc + cur.distance(p), best);
            left.push(p);
            let last = left.len() - 1;
            left.swap(i, last);
        }
    }
    let mut best = f64::INFINITY;
    go(start, &mut pts.to_vec(), 0.0, &mut best);
    best
}

#[test]
fn drill_points_are_cycles_in_a_short_order() {
    let pts = [
        [5.0, 5.0],
        [35.0, 25.0],
        [5.0, 25.0],
        [35.0, 5.0],
        [20.0, 15.0],
        [6.0, 6.0],
    ];
    let list: Vec<String> = pts
        .iter()
        .map(|p| format!("[{}, {}]", p[0], p[1]))
        .collect();
    for cycle in ["simple", "dwell", "peck", "chip_break"] {
        let (_, out) = run(&format!(
            "{STOCK}\n[[operation]]\nkind = \"drill\"\ntool = 2\ndepth = 8.0\ncycle = \"{cycle}\"\npeck = 2.0\npoints = [{}]\n",
            list.join(", ")
        ));
        let cycles: Vec<_> = out
            .toolpath
            .moves()
            .filter_map(|m| match m {
                Move::Cycle(c) => Some(*c),
                _ => None,
            })
            .collect();
        assert_eq!(cycles.len(), pts.len());
        for c in &cycles {
            assert_eq!(c.bottom_z, -8.0);
            assert_eq!(c.retract_z, 1.0);
        }
        // Route is at least as short as the order given, and here the best one.
        let route: f64 = cycles.windows(2).map(|w| w[0].at.distance(w[1].at)).sum();
        let given: f64 = pts
            .windows(2)
            .map(|w| DVec2::from_array(w[0]).distance(DVec2::from_array(w[1])))
            .sum();
        assert!(route < given, "{route} vs {given}");
        let best = best_route(DVec2::new(5.0, 5.0), &pts.map(DVec2::from_array));
        assert!(route <= best + 1e-9, "{route} vs best {best}");
        let r = &out.reports[0];
        assert!(r.cutting_mm >= 8.0 * 6.0);
    }
}

#[test]
fn drill_needs_a_depth_for_points() {
    let e = run_err(&format!(
        "{STOCK}\n[[operation]]\nkind = \"drill\"\ntool = 2\npoints = [[1.0, 1.0]]\n"
    ));
    assert!(e.message.contains("depth"), "{e}");
}

#[test]
fn deep_holes_are_limited_to_the_flute_length_and_said_so() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"drill\"\ntool = 2\ndepth = 45.0\npoints = [[10.0, 10.0]]\n"
    ));
    let r = &out.reports[0];
    assert!(r.uncut.iter().any(|u| u.contains("flute length")), "{r:?}");
    assert!(
        r.warnings
            .iter()
            .any(|u| u.contains("below the stock bottom")),
        "{r:?}"
    );
    let c = out.toolpath.moves().find_map(|m| match m {
        Move::Cycle(c) => Some(*c),
        _ => None,
    });
    assert_eq!(c.expect("a cycle").bottom_z, -40.0);
}

/// Feed segments of the toolpath at height `z` (arcs sampled within 0.005 mm).
fn segments_at(tp: &Toolpath, z: f64) -> Vec<(DVec2, DVec2)> {
    let pts = tp.sample(None, 0.005);
    pts.windows(2)
        .filter(|w| !w[1].1 && (w[0].0.z - z).abs() < 1e-6 && (w[1].0.z - z).abs() < 1e-6)
        .map(|w| (w[0].0.truncate(), w[1].0.truncate()))
        .collect()
}

fn seg_dist(q: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((q - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    q.distance(a + ab * t)
}

/// The coverage test: every point of `region` (a grid of `step`) lies within the tool
/// radius of the path at the floor, and no point of the path at the floor comes closer
/// to the region's boundary than the radius (minus `tol`) or leaves the region.
fn check_coverage(tp: &Toolpath, region: &swarf::geom::region::Region, z: f64, r: f64, tol: f64) {
    let segs = segments_at(tp, z);
    assert!(!segs.is_empty(), "no cut at Z {z}");
    for (a, b) in &segs {
        for q in [*a, *b, 0.5 * (*a + *b)] {
            assert!(region.contains(q), "path leaves the region at {q}");
            let d = region.boundary_distance(q);
            assert!(d >= r - tol, "path gouges the wall at {q}: {d}");
        }
    }
    // Buckets of segments for the distance queries.
    let cell = 2.0 * r;
    let mut grid: std::collections::HashMap<(i64, i64), Vec<(DVec2, DVec2)>> = Default::default();
    for &(a, b) in &segs {
        let lo = a.min(b);
        let hi = a.max(b);
        for i in (lo.x / cell).floor() as i64..=(hi.x / cell).floor() as i64 {
            for j in (lo.y / cell).floor() as i64..=(hi.y / cell).floor() as i64 {
                grid.entry((i, j)).or_default().push((a, b));
            }
        }
    }
    let bb = region.bounds();
    let step = 0.25;
    let mut y = bb.min.y;
    let mut checked = 0;
    while y <= bb.max.y {
        let mut x = bb.min.x;
        while x <= bb.max.x {
            let q = DVec2::new(x, y);
            if region.contains(q) && region.boundary_distance(q) > tol {
                let (ci, cj) = ((q.x / cell).floor() as i64, (q.y / cell).floor() as i64);
                let mut d = f64::INFINITY;
                for di in -1..=1 {
                    for dj in -1..=1 {
                        if let Some(v) = grid.get(&(ci + di, cj + dj)) {
                            for (a, b) in v {
                                d = d.min(seg_dist(q, *a, *b));
                            }
                        }
                    }
                }
                assert!(d <= r + tol, "uncut sliver at {q}: {d} from the path");
                checked += 1;
            }
            x += step;
        }
        y += step;
    }
    assert!(checked > 1000);
}

/// The region of [`POCKET_REGION`] as the library builds it.
fn pocket_region() -> swarf::geom::region::Region {
    let spec: swarf::cam::area::AreaSpec = toml::from_str(
        "rectangle = [0.0, 0.0, 40.0, 30.0]\ncorner_radius = 4.0\nisland_circles = [[22.0, 14.0, 5.0]]",
    )
    .unwrap();
    spec.to_region(&mut Vec::new()).unwrap()
}

const POCKET_REGION: &str = "region = { rectangle = [0.0, 0.0, 40.0, 30.0], corner_radius = 4.0, island_circles = [[22.0, 14.0, 5.0]] }";

#[test]
fn pocket_contour_parallel_leaves_no_slivers_and_never_gouges() {
    for stepover in [1.5, 2.4, 3.0, 5.5] {
        let (_, out) = run(&format!(
            "{STOCK}\n[[operation]]\nkind = \"pocket\"\ntool = 1\ndepth = 4.0\nstepover = {stepover}\n{POCKET_REGION}\n"
        ));
        let region = pocket_region();
        check_coverage(&out.toolpath, &region, -4.0, 3.0, 0.02);
        let r = &out.reports[0];
        assert!(r.uncut.is_empty(), "{:?}", r.uncut);
        no_plunge_into_material(&out.toolpath, 0.0, 3.0f64);
    }
}

#[test]
fn pocket_zigzag_leaves_no_slivers_and_never_gouges() {
    for (stepover, angle) in [(2.4, 0.0), (5.9, 30.0)] {
        let (_, out) = run(&format!(
            "{STOCK}\n[[operation]]\nkind = \"pocket\"\ntool = 1\ndepth = 4.0\npattern = \"zigzag\"\nstepover = {stepover}\nangle = {angle}\n{POCKET_REGION}\n"
        ));
        let region = pocket_region();
        check_coverage(&out.toolpath, &region, -4.0, 3.0, 0.02);
        assert!(
            out.reports[0].uncut.is_empty(),
            "{:?}",
            out.reports[0].uncut
        );
        no_plunge_into_material(&out.toolpath, 0.0, 3.0f64);
    }
}

/// Flat end mills never go straight down below `top` at a point where nothing was cut
/// at that depth before: every vertical feed move below the top is shorter than the
/// ramp it could be, i.e. no vertical feed below `top` except over cut material.
fn no_plunge_into_material(tp: &Toolpath, top: f64, r: f64) {
    no_plunge_except_off_stock(tp, top, r, None)
}

/// As [`no_plunge_into_material`], also allowing descents with the whole tool outside the
/// stock box `off` (min, max in XY).
fn no_plunge_except_off_stock(tp: &Toolpath, top: f64, r: f64, off: Option<(DVec2, DVec2)>) {
    let pts = tp.sample(None, 0.01);
    // Feed segments cut so far: the tool swept every point between their ends.
    let mut cut: Vec<(swarf::geom::DVec3, swarf::geom::DVec3)> = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (w[0].0, w[1].0);
        if !w[1].1
            && b.z < a.z - 1e-9
            && b.z < top - 1e-9
            && a.truncate().distance(b.truncate()) < 1e-9
        {
            // A vertical descent: the tool centre must be within a radius of a segment
            // already cut at or below b.z (both of its ends at or below).
            let q = b.truncate();
            let outside = off.is_some_and(|(lo, hi)| {
                (lo.x - q.x).max(q.x - hi.x).max(lo.y - q.y).max(q.y - hi.y) >= r - 1e-9
            });
            let over = outside
                || cut.iter().any(|(s, e)| {
                    s.z.max(e.z) <= b.z + 1e-9
                        && segment_distance(q, s.truncate(), e.truncate()) <= r
                });
            assert!(over, "straight plunge into material at {b}");
        }
        if !w[1].1 {
            cut.push((a, b));
        }
    }
}

/// Distance from `q` to the segment from `a` to `b` in the plane.
fn segment_distance(q: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((q - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    q.distance(a + ab * t)
}

#[test]
fn pocket_too_small_for_the_tool_is_reported_not_skipped_silently() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"pocket\"\ntool = 1\ndepth = 2.0\nregion = {{ rectangle = [5.0, 5.0, 10.0, 20.0] }}\n"
    ));
    let r = &out.reports[0];
    assert!(r.uncut.iter().any(|u| u.contains("too small")), "{r:?}");
    // A region with a slot narrower than the tool: the wide part is cut, the slot is reported.
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"pocket\"\ntool = 1\ndepth = 2.0\nregion = {{ polygon = [[2.0, 2.0], [20.0, 2.0], [20.0, 20.0], [14.0, 20.0], [14.0, 28.0], [10.0, 28.0], [10.0, 20.0], [2.0, 20.0]] }}\n"
    ));
    let r = &out.reports[0];
    assert!(r.uncut.iter().any(|u| u.contains("narrower")), "{r:?}");
    assert!(r.cutting_mm > 100.0);
}

#[test]
fn pocket_of_the_model_finds_the_pocket_and_leaves_the_through_hole() {
    let dir = std::env::temp_dir().join(format!("swarf-cam25d-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let stl = dir.join("pocket_block.stl");
    let mesh = swarf::geom::extrude::pocket_block(64);
    let mut f = std::fs::File::create(&stl).unwrap();
    swarf::geom::stl::write_binary(&mesh, &mut f).unwrap();
    let text = format!(
        "machine = \"grbl-3018\"\nmodel = \"pocket_block.stl\"\n{TOOLS}\n[[operation]]\nkind = \"pocket\"\ntool = 1\ndepth = 10.0\n"
    );
    let job = Job::parse(&text, &dir.join("job.toml")).unwrap();
    let out = job.run(&Progress::none()).unwrap();
    let r = &out.reports[0];
    assert!(r.uncut.is_empty(), "{r:?}");
    let b = out.toolpath.bounds(None);
    // Pocket [20, 60] x [15, 45] with a D6 tool: the centre stays 3 mm inside.
    assert!(b.min.x >= 23.0 - 1e-3 && b.max.x <= 57.0 + 1e-3, "{b:?}");
    assert!(b.min.y >= 18.0 - 1e-3 && b.max.y <= 42.0 + 1e-3, "{b:?}");
    assert!((b.min.z + 10.0).abs() < 1e-9);
    let region =
        swarf::geom::region::Region::from_contour(swarf::geom::extrude::polygon_rounded_rectangle(
            DVec2::new(20.0, 15.0),
            DVec2::new(60.0, 45.0),
            5.0,
            16,
        ));
    check_coverage(&out.toolpath, &region, -10.0, 3.0, 0.02);
}

/// The example job: its model is the generated pocket block (set SWARF_WRITE_EXAMPLES=1
/// to write it), and the job runs with every operation cutting and nothing left unsaid.
#[test]
fn example_job_runs() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut bytes = Vec::new();
    swarf::geom::stl::write_binary(&swarf::geom::extrude::pocket_block(64), &mut bytes).unwrap();
    let stl = root.join("pocket_block.stl");
    if std::env::var_os("SWARF_WRITE_EXAMPLES").is_some() {
        std::fs::write(&stl, &bytes).unwrap();
    }
    assert_eq!(
        std::fs::read(&stl).expect("examples/pocket_block.stl"),
        bytes
    );
    let job = Job::load(&root.join("pocket_block.toml")).expect("example job loads");
    let out = job.run(&Progress::none()).expect("example job runs");
    for r in &out.reports {
        assert!(r.cutting_mm > 0.0, "{} cuts nothing", r.name);
        assert!(r.uncut.is_empty(), "{}: {:?}", r.name, r.uncut);
    }
    let kinds: Vec<&str> = out.reports.iter().map(|r| r.kind.as_str()).collect();
    for k in ["face", "pocket", "drill"] {
        assert!(kinds.contains(&k), "{kinds:?}");
    }
    // The drill found the through hole at (70, 30) + the 2 mm margin.
    let hole = out.toolpath.moves().find_map(|m| match m {
        Move::Cycle(c) => Some(*c),
        _ => None,
    });
    let hole = hole.expect("a drilling cycle");
    assert!(
        (hole.at - DVec2::new(72.0, 32.0)).length() < 1e-6,
        "{hole:?}"
    );
    assert!(hole.bottom_z < -26.0);
    // Arcs where the part is round.
    assert!(out.toolpath.moves().any(|m| matches!(m, Move::Arc { .. })));
}

#[test]
fn outside_profile_with_tabs_stays_outside_the_part_and_leaves_the_tabs() {
    let dir = std::env::temp_dir().join(format!("swarf-cam25d-prof-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = swarf::geom::extrude::pocket_block(64);
    let mut f = std::fs::File::create(dir.join("pb.stl")).unwrap();
    swarf::geom::stl::write_binary(&mesh, &mut f).unwrap();
    let text = format!(
        "machine = \"grbl-3018\"\nmodel = \"pb.stl\"\n{TOOLS}\n[stock]\nmargin = [2.0, 2.0, 0.0]\n[[operation]]\nkind = \"profile\"\ntool = 1\nstepdown = 5.0\ntabs = 4\ntab_width = 5.0\ntab_height = 2.0\nstock_to_leave = 0.5\nfinish = true\n"
    );
    let job = Job::parse(&text, &dir.join("job.toml")).unwrap();
    let out = job.run(&Progress::none()).unwrap();
    let r = &out.reports[0];
    assert!(r.uncut.is_empty() && r.warnings.is_empty(), "{r:?}");
    // Work coordinates: the part is [2, 82] x [2, 62], top at 0, bottom at -25.
    let part = swarf::geom::region::Region::rectangle(DVec2::new(2.0, 2.0), DVec2::new(82.0, 62.0));
    let pts = out.toolpath.sample(None, 0.01);
    let mut at_bottom = 0;
    let mut on_tab = 0;
    for (q, rapid) in &pts {
        if *rapid || q.z > 0.0 {
            continue;
        }
        let d = part.boundary_distance(q.truncate());
        assert!(
            !part.contains(q.truncate()) && d >= 3.0 - 1e-3,
            "gouge at {q}: {d}"
        );
        if (q.z + 25.0).abs() < 1e-9 {
            at_bottom += 1;
        }
        if (q.z + 23.0).abs() < 1e-9 {
            on_tab += 1;
        }
    }
    assert!(at_bottom > 0 && on_tab > 0, "{at_bottom} {on_tab}");
    // Climb milling around the outside: clockwise seen from above, so the signed area
    // swept by the bottom-level path is negative.
    let bottom: Vec<DVec2> = pts
        .iter()
        .filter(|(q, r)| !r && (q.z + 25.0).abs() < 1e-9)
        .map(|(q, _)| q.truncate())
        .collect();
    let area: f64 = bottom.windows(2).map(|w| w[0].perp_dot(w[1])).sum::<f64>() * 0.5;
    assert!(area < 0.0);
    // No straight plunge onto the wall: every descent below the top is in air (outside
    // the stock) or over material already cut.
    no_plunge_except_off_stock(
        &out.toolpath,
        0.0,
        3.0,
        Some((DVec2::ZERO, DVec2::new(84.0, 64.0))),
    );
}

#[test]
fn tabs_taller_than_the_cut_are_refused_in_the_report() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"profile\"\ntool = 1\ndepth = 2.0\ntabs = 2\ntab_height = 3.0\nregion = {{ rectangle = [10.0, 10.0, 30.0, 20.0] }}\n"
    ));
    let r = &out.reports[0];
    assert!(r.warnings.iter().any(|w| w.contains("no tabs")), "{r:?}");
    assert!(r.cutting_mm > 0.0);
}

#[test]
fn zlevel_roughing_never_enters_the_part_plus_stock_and_clears_around_it() {
    let dir = std::env::temp_dir().join(format!("swarf-cam25d-z-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = swarf::geom::extrude::boss_plate(64);
    let mut f = std::fs::File::create(dir.join("boss.stl")).unwrap();
    swarf::geom::stl::write_binary(&mesh, &mut f).unwrap();
    let text = format!(
        "machine = \"grbl-3018\"\nmodel = \"boss.stl\"\n{TOOLS}\n[stock]\nmargin = [3.0, 3.0, 1.0]\n[[operation]]\nkind = \"zlevel\"\ntool = 1\nstepdown = 3.0\nstock_to_leave = 0.5\n"
    );
    let job = Job::parse(&text, &dir.join("job.toml")).unwrap();
    let out = job.run(&Progress::none()).unwrap();
    let r = &out.reports[0];
    assert!(r.uncut.is_empty(), "{r:?}");
    let mb = job.model.as_ref().unwrap().bounds();
    let centre = 0.5 * (mb.min.truncate() + mb.max.truncate());
    let plate_top = mb.min.z + 5.0;
    let plate = swarf::geom::region::Region::rectangle(mb.min.truncate(), mb.max.truncate());
    let mut near_boss = f64::INFINITY;
    let mut levels = std::collections::BTreeSet::new();
    for (q, rapid) in out.toolpath.sample(None, 0.01) {
        if rapid || q.z > mb.max.z {
            continue;
        }
        let d = q.truncate().distance(centre);
        assert!(
            d >= 10.0 + 3.0 + 0.5 - 0.02,
            "inside the boss + stock at {q}: {d}"
        );
        if q.z < plate_top - 1e-9 {
            let e = plate.boundary_distance(q.truncate());
            assert!(
                !plate.contains(q.truncate()) && e >= 3.5 - 0.02,
                "inside the plate at {q}"
            );
        } else {
            near_boss = near_boss.min(d);
        }
        levels.insert((q.z * 1000.0).round() as i64);
    }
    // The wall pass runs at the boss + stock + radius, and the plate top is a level.
    assert!((near_boss - 13.5).abs() < 0.05, "{near_boss}");
    assert!(
        levels.contains(&((plate_top * 1000.0).round() as i64)),
        "{levels:?}"
    );
    no_plunge_except_off_stock(&out.toolpath, 0.0, 3.0, None);
}
