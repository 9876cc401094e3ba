//! `swarf plan`: features read off drawings and models, planned into jobs that the
//! simulation then holds to the part: no gouge, and no material left thicker than the
//! verification's tolerance except the outline's holding tabs.

use glam::DVec2;
use std::path::{Path, PathBuf};
use swarf::geom::extrude::{stack, Layer};
use swarf::geom::region::{Contour, Region};
use swarf::geom::Mesh;
use swarf::job::Job;
use swarf::plan::{plan, PlanOptions};
use swarf::progress::Progress;
use swarf::sim::verify::VerifyConfig;
use swarf::sim::{SimConfig, SimTools};

/// A 6 mm and a long-reach 3 mm end mill, a 10 mm drill, a 6 mm ball.
const TOOLS: &str = r#"
[[tool]]
number = 1
name = "6 mm flat"
kind = "flat"
diameter = 6.0
flute_length = 30.0
stick_out = 42.0
flutes = 3
[[tool]]
number = 2
name = "10 mm drill"
kind = "drill"
diameter = 10.0
angle = 118.0
flute_length = 45.0
stick_out = 60.0
[[tool]]
number = 3
name = "3 mm flat, long reach"
kind = "flat"
diameter = 3.0
flute_length = 22.0
stick_out = 30.0
flutes = 2
[[tool]]
number = 4
name = "6 mm ball"
kind = "ball"
diameter = 6.0
flute_length = 20.0
stick_out = 40.0
flutes = 2
"#;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-plan-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("tools.toml"), TOOLS).unwrap();
    d
}

fn dxf(entities: &str) -> String {
    format!(
        "0\nSECTION\n2\nHEADER\n9\n$ACADVER\n1\nAC1015\n9\n$INSUNITS\n70\n4\n0\nENDSEC\n0\nSECTION\n2\nENTITIES\n{entities}0\nENDSEC\n0\nEOF\n"
    )
}

/// A closed LWPOLYLINE round a rectangle with corners of radius `r` (bulge tan(90°/4)).
fn rounded_rect(min: [f64; 2], max: [f64; 2], r: f64) -> String {
    let b = (std::f64::consts::PI / 8.0).tan();
    let [x0, y0] = min;
    let [x1, y1] = max;
    let v = [
        (x0 + r, y0, 0.0),
        (x1 - r, y0, b),
        (x1, y0 + r, 0.0),
        (x1, y1 - r, b),
        (x1 - r, y1, 0.0),
        (x0 + r, y1, b),
        (x0, y1 - r, 0.0),
        (x0, y0 + r, b),
    ];
    let mut s = format!("0\nLWPOLYLINE\n8\n0\n90\n{}\n70\n1\n", v.len());
    for (x, y, bulge) in v {
        s += &format!("10\n{x}\n20\n{y}\n");
        if bulge != 0.0 {
            s += &format!("42\n{bulge}\n");
        }
    }
    s
}

fn circle(c: [f64; 2], r: f64) -> String {
    format!(
        "0\nCIRCLE\n8\n0\n10\n{}\n20\n{}\n30\n0.0\n40\n{r}\n",
        c[0], c[1]
    )
}

/// `toolpath` of `job` simulated on its stock at `resolution`, verified against `part`
/// when given.
fn simulate(
    job: &Job,
    toolpath: &swarf::toolpath::Toolpath,
    part: Option<&Mesh>,
    resolution: f64,
) -> swarf::sim::Outcome {
    let cfg = SimConfig {
        resolution,
        ..SimConfig::default()
    };
    swarf::sim::run_program(
        "plan",
        toolpath,
        &SimTools::library(&job.tools),
        &job.stock,
        None,
        part,
        &cfg,
        &VerifyConfig::default(),
        &Progress::none(),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// Runs the planned job, each operation cutting all it was asked to, and simulates it at
/// `resolution` against `part` (work coordinates), or against the job's own model.
fn run_and_verify(
    job_path: &Path,
    part: Option<&Mesh>,
    resolution: f64,
) -> swarf::sim::verify::Verification {
    let job = Job::load(job_path).unwrap_or_else(|e| panic!("{e}"));
    let out = job.run(&Progress::none()).unwrap_or_else(|e| panic!("{e}"));
    for r in &out.reports {
        assert!(r.uncut.is_empty(), "{}: {:?}", r.name, r.uncut);
    }
    let part = part.or(job.model.as_ref());
    let o = simulate(&job, &out.toolpath, part, resolution);
    o.verification.expect("verified against the part")
}

/// The planned operations' kinds and tools, in order.
fn kinds(p: &swarf::plan::Plan) -> Vec<(&str, u32)> {
    p.spec
        .operation
        .iter()
        .map(|o| (o.kind.as_str(), o.tool))
        .collect()
}

/// The tab height a planned profile asks for.
fn tab_height(profile: &swarf::job::OperationSpec) -> f64 {
    profile.params["tab_height"]
        .as_float()
        .expect("the profile has tabs")
}

/// Every leftover is a holding tab: at the outline, no higher than the tab above the
/// profile's bottom.
fn only_tabs_left<'a>(
    leftovers: impl IntoIterator<Item = &'a swarf::sim::verify::Leftover>,
    outline: &Region,
    bottom: f64,
    tab: f64,
) {
    for l in leftovers {
        let p = DVec2::new(l.position[0], l.position[1]);
        assert!(
            outline.boundary_distance(p) < 4.0 && l.thickness_mm <= tab + 0.3 + 1e-9,
            "leftover {l:?} is not a tab (outline bottom {bottom})"
        );
    }
}

/// The plate of the drawing tests in work coordinates (2 mm margin), 6 mm thick: below the
/// pocket floor the outline, above it the outline without the pocket but with its island;
/// holes through both. With the outline, for telling tabs.
fn plate_part() -> (Mesh, Region) {
    let at = |x: f64, y: f64| DVec2::new(x + 2.0, y + 2.0);
    let outline = Region::from_contour(Contour::rounded_rectangle(
        at(0.0, 0.0),
        at(100.0, 60.0),
        4.0,
    ));
    let holes = Region::from_loops(vec![
        Contour::circle(at(75.0, 15.0), 5.0),
        Contour::circle(at(75.0, 45.0), 5.0),
        Contour::circle(at(90.0, 30.0), 3.0),
    ]);
    let pocket = Region::from_contour(Contour::rounded_rectangle(
        at(10.0, 10.0),
        at(50.0, 40.0),
        5.0,
    ))
    .difference(&Region::circle(at(30.0, 25.0), 4.0));
    let lower = outline.difference(&holes);
    let upper = lower.difference(&pocket);
    let part = stack(
        &[
            Layer {
                z0: -6.0,
                z1: -3.0,
                region: lower,
            },
            Layer {
                z0: -3.0,
                z1: 0.0,
                region: upper,
            },
        ],
        0.005,
    )
    .unwrap();
    (part, outline)
}

/// Writes the drawing `text` as `file` in `d` and plans it as a plate `thickness` thick
/// (pockets `pocket_depth` deep) with the test tools: the plan and the job's path.
fn plan_drawing(
    d: &Path,
    file: &str,
    text: &str,
    thickness: f64,
    pocket_depth: Option<f64>,
) -> (swarf::plan::Plan, PathBuf) {
    std::fs::write(d.join(file), text).unwrap();
    let opts = PlanOptions {
        tools: d.join("tools.toml").to_string_lossy().into_owned(),
        thickness: Some(thickness),
        pocket_depth,
        ..PlanOptions::default()
    };
    let out = d.join("job.toml");
    let p = plan(&d.join(file), &out, &opts).unwrap_or_else(|e| panic!("{e}"));
    (p, out)
}

#[test]
fn a_dxf_plate_is_planned_feature_by_feature_and_cut_without_gouge_or_leftover() {
    let d = dir("dxf");
    // A 100 × 60 plate with R4 corners; a 40 × 30 pocket with R5 corners round a round
    // island; two D10 holes (the drill's size) and a D6 hole (no drill: helix-milled).
    let text = dxf(&[
        rounded_rect([0.0, 0.0], [100.0, 60.0], 4.0),
        rounded_rect([10.0, 10.0], [50.0, 40.0], 5.0),
        circle([30.0, 25.0], 4.0),
        circle([75.0, 15.0], 5.0),
        circle([75.0, 45.0], 5.0),
        circle([90.0, 30.0], 3.0),
    ]
    .concat());
    let (p, out) = plan_drawing(&d, "plate.dxf", &text, 6.0, Some(3.0));
    let f = &p.features;
    // Work zero at the stock's corner, 2 mm out from the plate's: the plate is at +2.
    assert_eq!(f.pockets.len(), 1);
    let pk = &f.pockets[0];
    assert!(
        (pk.corner_radius - 5.0).abs() < 1e-6,
        "{}",
        pk.corner_radius
    );
    assert_eq!(pk.islands.len(), 1);
    assert!((pk.top - 0.0).abs() < 1e-9 && (pk.floor + 3.0).abs() < 1e-9);
    let mut ds: Vec<f64> = f.holes.iter().map(|h| h.diameter).collect();
    ds.sort_by(f64::total_cmp);
    assert_eq!(ds.len(), 3);
    assert!(
        (ds[0] - 6.0).abs() < 1e-9 && (ds[2] - 10.0).abs() < 1e-9,
        "{ds:?}"
    );
    assert!(f.holes.iter().all(|h| h.through));
    assert!(f
        .holes
        .iter()
        .any(|h| (h.center - DVec2::new(92.0, 32.0)).length() < 1e-9));

    // Cutting order and tools: rough and finish the pocket with the 6 mm, drill the two
    // D10s, mill the D6 with the 3 mm, the outline last with tabs.
    let kinds = kinds(&p);
    assert_eq!(
        kinds,
        [
            ("pocket", 1),
            ("pocket", 1),
            ("drill", 2),
            ("pocket", 3),
            ("profile", 1)
        ]
    );
    assert!(p
        .spec
        .operation
        .iter()
        .all(|o| o.comment.as_ref().is_some_and(|c| !c.is_empty())));
    let profile = p.spec.operation.last().unwrap();
    assert_eq!(profile.params["tabs"].as_integer(), Some(4));
    p.spec.save(&out).unwrap();

    let (part, outline) = plate_part();
    let v = run_and_verify(&out, Some(&part), 0.2);
    assert_eq!(v.gouge_count, 0, "gouges {:?}", v.gouges);
    let tab = tab_height(profile);
    assert_eq!(
        v.leftover_count, 4,
        "one leftover per tab: {:?}",
        v.leftovers
    );
    only_tabs_left(&v.leftovers, &outline, -6.5, tab);
}

#[test]
fn an_svg_plate_is_planned_as_the_same_dxf_plate_is_and_cut_without_gouge_or_leftover() {
    let d = dir("svg");
    // The DXF test's plate drawn in SVG, whose Y runs down the 60 mm page: usvg turns the
    // rounded rectangles and circles into Béziers, which the loader fits back to arcs.
    let svg = r##"<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="60mm" viewBox="0 0 100 60">
      <rect x="0" y="0" width="100" height="60" rx="4" fill="none" stroke="#000"/>
      <rect x="10" y="20" width="40" height="30" rx="5" fill="none" stroke="#000"/>
      <circle cx="30" cy="35" r="4" fill="none" stroke="#000"/>
      <circle cx="75" cy="45" r="5" fill="none" stroke="#000"/>
      <circle cx="75" cy="15" r="5" fill="none" stroke="#000"/>
      <circle cx="90" cy="30" r="3" fill="none" stroke="#000"/></svg>"##;
    let (p, out) = plan_drawing(&d, "plate.svg", svg, 6.0, Some(3.0));
    let f = &p.features;
    assert_eq!(f.pockets.len(), 1);
    let pk = &f.pockets[0];
    assert!(
        (pk.corner_radius - 5.0).abs() < 0.01,
        "{}",
        pk.corner_radius
    );
    assert_eq!(pk.islands.len(), 1);
    let mut ds: Vec<f64> = f.holes.iter().map(|h| h.diameter).collect();
    ds.sort_by(f64::total_cmp);
    assert_eq!(ds.len(), 3);
    assert!(
        (ds[0] - 6.0).abs() < 0.01 && (ds[1] - 10.0).abs() < 0.01 && (ds[2] - 10.0).abs() < 0.01,
        "{ds:?}"
    );
    assert!(f
        .holes
        .iter()
        .any(|h| (h.center - DVec2::new(92.0, 32.0)).length() < 0.01));
    assert_eq!(
        kinds(&p),
        [
            ("pocket", 1),
            ("pocket", 1),
            ("drill", 2),
            ("pocket", 3),
            ("profile", 1)
        ]
    );
    p.spec.save(&out).unwrap();
    let (part, outline) = plate_part();
    let v = run_and_verify(&out, Some(&part), 0.2);
    assert_eq!(v.gouge_count, 0, "gouges {:?}", v.gouges);
    assert_eq!(
        v.leftover_count, 4,
        "one leftover per tab: {:?}",
        v.leftovers
    );
    let tab = tab_height(p.spec.operation.last().unwrap());
    only_tabs_left(&v.leftovers, &outline, -6.5, tab);
}

#[test]
fn a_drawing_of_two_parts_gets_a_profile_with_tabs_round_each() {
    let d = dir("two");
    // Two 40 × 30 plates with R3 corners, 10 mm apart, a D10 hole through each.
    let text = dxf(&[
        rounded_rect([0.0, 0.0], [40.0, 30.0], 3.0),
        rounded_rect([50.0, 0.0], [90.0, 30.0], 3.0),
        circle([20.0, 15.0], 5.0),
        circle([70.0, 15.0], 5.0),
    ]
    .concat());
    let (p, out) = plan_drawing(&d, "two.dxf", &text, 4.0, None);
    assert_eq!(p.features.holes.len(), 2);
    assert_eq!(kinds(&p), [("drill", 2), ("profile", 1), ("profile", 1)]);
    let profiles: Vec<_> = p
        .spec
        .operation
        .iter()
        .filter(|o| o.kind == "profile")
        .collect();
    assert!(profiles
        .iter()
        .all(|o| o.params["tabs"].as_integer() == Some(4)));
    assert_ne!(profiles[0].params["region"], profiles[1].params["region"]);
    p.spec.save(&out).unwrap();

    let at = |x: f64, y: f64| DVec2::new(x + 2.0, y + 2.0);
    let plate = |x0: f64| {
        Region::from_contour(Contour::rounded_rectangle(
            at(x0, 0.0),
            at(x0 + 40.0, 30.0),
            3.0,
        ))
        .difference(&Region::circle(at(x0 + 20.0, 15.0), 5.0))
    };
    let outline = plate(0.0).union(&plate(50.0));
    let part = stack(
        &[Layer {
            z0: -4.0,
            z1: 0.0,
            region: outline.clone(),
        }],
        0.005,
    )
    .unwrap();
    let v = run_and_verify(&out, Some(&part), 0.2);
    assert_eq!(v.gouge_count, 0, "gouges {:?}", v.gouges);
    // Eight tabs; the two facing each other across the 10 mm gap meet in one region.
    // Besides them, the two profiles' corner arcs leave a needle of waste at each stock
    // edge in the gap, far from both parts.
    let in_gap = |l: &swarf::sim::verify::Leftover| (44.0..54.0).contains(&l.position[0]);
    let (tabs, waste): (Vec<_>, Vec<_>) = v
        .leftovers
        .iter()
        .partition(|l| outline.boundary_distance(DVec2::new(l.position[0], l.position[1])) < 4.0);
    assert_eq!(tabs.len(), 7, "{:?}", v.leftovers);
    assert_eq!(tabs.iter().filter(|l| in_gap(l)).count(), 1, "{tabs:?}");
    let tab = tab_height(profiles[0]);
    only_tabs_left(tabs.iter().copied(), &outline, -4.5, tab);
    assert_eq!(waste.len(), 2, "{waste:?}");
    for l in waste {
        let p = DVec2::new(l.position[0], l.position[1]);
        assert!(
            in_gap(l)
                && (p.y < 0.5 || p.y > 33.5)
                && l.area_mm2 < 0.1
                && outline.boundary_distance(p) > 6.0,
            "{l:?}"
        );
    }
}

#[test]
fn a_drawing_needs_its_thickness_and_names_what_no_tool_fits() {
    let d = dir("bad");
    std::fs::write(
        d.join("p.dxf"),
        dxf(&[
            rounded_rect([0.0, 0.0], [50.0, 30.0], 3.0),
            circle([10.0, 10.0], 1.0),
        ]
        .concat()),
    )
    .unwrap();
    let mut opts = PlanOptions {
        tools: d.join("tools.toml").to_string_lossy().into_owned(),
        ..PlanOptions::default()
    };
    let e = plan(&d.join("p.dxf"), &d.join("job.toml"), &opts).unwrap_err();
    assert!(e.to_string().contains("thickness"), "{e}");
    opts.thickness = Some(5.0);
    let p = plan(&d.join("p.dxf"), &d.join("job.toml"), &opts).unwrap();
    // A D2 hole: no drill of its size, and no end mill of at most 1.5 mm.
    assert!(
        p.notes
            .iter()
            .any(|n| n.contains("D2.000") && n.contains("not planned")),
        "{:?}",
        p.notes
    );
    // Only the outline is cut.
    assert_eq!(p.spec.operation.len(), 1);
    // A pocket deeper than the plate is refused.
    opts.pocket_depth = Some(7.0);
    let e = plan(&d.join("p.dxf"), &d.join("job.toml"), &opts).unwrap_err();
    assert!(e.to_string().contains("pocket depth"), "{e}");
}

/// The feature block, 120 × 80 × 20 with its corner at the origin:
/// - pocket A, [10, 50] × [10, 40] with R4 corners, floor z 12, holding a round island
///   (centre (22, 25), r 4) whose top is at z 16, below the mouth; in A's floor a stepped
///   pocket S, [35, 47] × [15, 35] with R3 corners, floor z 8;
/// - pocket B, [60, 80] × [45, 70] with R2 corners, floor z 14 (finished by the 3 mm);
/// - a closed slot 8 wide from (15, 60) to (45, 60), floor z 15;
/// - two D10 through holes (100, 15), (100, 65), a D6 through hole (90, 40), a D8 blind
///   hole (65, 20) with its flat floor at z 14.
fn feature_block() -> Mesh {
    let tol = 0.002;
    let c = |x: f64, y: f64, r: f64| Region::circle(DVec2::new(x, y), r);
    let rr = |x0: f64, y0: f64, x1: f64, y1: f64, r: f64| {
        Region::from_contour(Contour::rounded_rectangle(
            DVec2::new(x0, y0),
            DVec2::new(x1, y1),
            r,
        ))
    };
    let outline = Region::rectangle(DVec2::ZERO, DVec2::new(120.0, 80.0));
    let through = c(100.0, 15.0, 5.0)
        .union(&c(100.0, 65.0, 5.0))
        .union(&c(90.0, 40.0, 3.0));
    let s = rr(35.0, 15.0, 47.0, 35.0, 3.0);
    let a = rr(10.0, 10.0, 50.0, 40.0, 4.0);
    let island = c(22.0, 25.0, 4.0);
    let b = rr(60.0, 45.0, 80.0, 70.0, 2.0);
    let blind = c(65.0, 20.0, 4.0);
    let slot = rr(11.0, 56.0, 49.0, 64.0, 4.0);
    let base = outline.difference(&through);
    let bands = [
        (0.0, 8.0, base.clone()),
        (8.0, 12.0, base.difference(&s)),
        (12.0, 14.0, base.difference(&a.difference(&island))),
        (
            14.0,
            15.0,
            base.difference(&a.difference(&island))
                .difference(&b)
                .difference(&blind),
        ),
        (
            15.0,
            16.0,
            base.difference(&a.difference(&island))
                .difference(&b)
                .difference(&blind)
                .difference(&slot),
        ),
        (
            16.0,
            20.0,
            base.difference(&a)
                .difference(&b)
                .difference(&blind)
                .difference(&slot),
        ),
    ];
    let layers: Vec<Layer> = bands
        .into_iter()
        .map(|(z0, z1, region)| Layer {
            z0,
            z1,
            region: swarf::cam::area::fit_arcs(&region, 1e-4),
        })
        .collect();
    stack(&layers, tol).expect("the feature block is a valid stack")
}

fn write_stl(path: &Path, mesh: &Mesh) {
    let mut bytes = Vec::new();
    swarf::geom::stl::write_binary(mesh, &mut bytes).unwrap();
    std::fs::write(path, bytes).unwrap();
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn a_feature_block_is_recognised_planned_and_cut_without_gouge_or_leftover() {
    let d = dir("block");
    let mesh = feature_block();
    write_stl(&d.join("block.stl"), &mesh);
    let opts = PlanOptions {
        tools: d.join("tools.toml").to_string_lossy().into_owned(),
        ..PlanOptions::default()
    };
    let out = d.join("job.toml");
    let p = plan(&d.join("block.stl"), &out, &opts).unwrap_or_else(|e| panic!("{e}"));
    let f = &p.features;
    // Work coordinates: the stock is 2 mm larger each side and 1 mm higher, zero at its
    // front left top corner: part (x, y, z) is at (x + 2, y + 2, z − 21).
    let w = |z: f64| z - 21.0;
    let pocket_at = |x: f64, y: f64| {
        f.pockets
            .iter()
            .position(|p| p.region.contains(DVec2::new(x + 2.0, y + 2.0)))
            .unwrap_or_else(|| panic!("no pocket at ({x}, {y}): {:?}", f.pockets))
    };
    let (a, s, b) = (
        pocket_at(15.0, 15.0),
        pocket_at(41.0, 25.0),
        pocket_at(70.0, 57.0),
    );
    assert_ne!(a, s);
    let (pa, ps, pb) = (&f.pockets[a], &f.pockets[s], &f.pockets[b]);
    assert!(
        close(pa.floor, w(12.0), 1e-6)
            && close(ps.floor, w(8.0), 1e-6)
            && close(pb.floor, w(14.0), 1e-6)
    );
    assert_eq!(ps.parent, Some(a));
    assert!(
        close(pa.corner_radius, 4.0, 0.05)
            && close(ps.corner_radius, 3.0, 0.05)
            && close(pb.corner_radius, 2.0, 0.05),
        "{} {} {}",
        pa.corner_radius,
        ps.corner_radius,
        pb.corner_radius
    );
    assert_eq!(pa.islands.len(), 1);
    assert!(close(pa.islands[0].top, w(16.0), 1e-6));
    assert_eq!(f.slots.len(), 1, "{:?}", f.slots);
    assert!(close(f.slots[0].width, 8.0, 0.05) && !f.slots[0].open);
    let holes: Vec<(f64, bool)> = {
        let mut v: Vec<(f64, bool)> = f
            .holes
            .iter()
            .map(|h| ((h.diameter * 10.0).round() / 10.0, h.through))
            .collect();
        v.sort_by(|x, y| x.0.total_cmp(&y.0));
        v
    };
    assert_eq!(
        holes,
        [(6.0, true), (8.0, false), (10.0, true), (10.0, true)]
    );

    // Face, the pockets (A with its step and island in one pair; B roughed by the 6 mm
    // and finished by the 3 mm for its R2 corners), the slot, the holes, the outline.
    let plan = kinds(&p);
    assert_eq!(
        plan,
        [
            ("face", 1),
            ("pocket", 1),
            ("pocket", 1),
            ("pocket", 1),
            ("pocket", 3),
            ("pocket", 1),
            ("pocket", 1),
            ("drill", 2),
            ("pocket", 3),
            ("pocket", 1),
            ("profile", 1),
        ],
        "{:#?}",
        p.spec
            .operation
            .iter()
            .map(|o| o.display_name(0))
            .collect::<Vec<_>>()
    );
    p.spec.save(&out).unwrap();
    let v = run_and_verify(&out, None, 0.2);
    assert_eq!(v.gouge_count, 0, "gouges {:?}", v.gouges);
    let outline = Region::rectangle(DVec2::splat(2.0), DVec2::new(122.0, 82.0));
    assert_eq!(
        v.leftover_count, 4,
        "one leftover per tab: {:?}",
        v.leftovers
    );
    only_tabs_left(&v.leftovers, &outline, w(0.0), 2.0);
}

#[test]
fn the_pocket_block_is_planned_like_the_hand_written_example() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let d = dir("example");
    let opts = PlanOptions {
        tools: root.join("tools.toml").to_string_lossy().into_owned(),
        ..PlanOptions::default()
    };
    let out = d.join("planned.toml");
    let p = plan(&root.join("pocket_block.stl"), &out, &opts).unwrap_or_else(|e| panic!("{e}"));
    let kinds = kinds(&p);
    assert_eq!(
        kinds,
        [
            ("face", 1),
            ("pocket", 1),
            ("pocket", 1),
            ("drill", 2),
            ("profile", 1)
        ]
    );
    p.spec.save(&out).unwrap();
    let v = run_and_verify(&out, None, 0.25);
    assert_eq!(v.gouge_count, 0, "gouges {:?}", v.gouges);
    assert_eq!(
        v.leftover_count, 4,
        "one leftover per tab: {:?}",
        v.leftovers
    );
    // The hand-written job cuts the same part: the same stock comes out of both, within
    // the tabs' difference in size and the simulation's resolution.
    let removed = |job: &Job| {
        let out = job.run(&Progress::none()).unwrap();
        simulate(job, &out.toolpath, None, 0.25)
            .report
            .removed_volume_mm3
    };
    let planned = Job::load(&out).unwrap();
    let hand = Job::load(&root.join("pocket_block.toml")).unwrap();
    let (a, b) = (removed(&planned), removed(&hand));
    assert!(
        (a - b).abs() < 0.01 * b,
        "planned removes {a} mm³, the hand-written job {b} mm³"
    );
}

#[test]
fn a_pocket_within_an_area_cuts_only_the_model_pockets_there_and_stops_at_their_floors() {
    let d = dir("within");
    write_stl(&d.join("block.stl"), &feature_block());
    // Pocket A (with its island and stepped pocket) only: B, the slot and the holes are
    // outside the area. The step-downs fall at −4, −7, −10 and −13, yet A's floor
    // (z 12 → −9), the island's top (z 16 → −5) and S's floor (z 8 → −13) are each cut at
    // their own height.
    let text = "machine = \"grbl-3018\"\nmodel = \"block.stl\"\ntools = \"tools.toml\"\n[stock]\nmargin = [2.0, 2.0, 1.0]\n\
         [[operation]]\nkind = \"pocket\"\ntool = 1\ntop = -1.0\nbottom = -13.0\nstepdown = 3.5\n\
         within = { rectangle = [11.0, 11.0, 53.0, 43.0] }\n";
    std::fs::write(d.join("job.toml"), text).unwrap();
    let job = Job::load(&d.join("job.toml")).unwrap();
    let out = job.run(&Progress::none()).unwrap();
    assert!(
        out.reports[0].uncut.is_empty(),
        "{:?}",
        out.reports[0].uncut
    );
    let area = Region::rectangle(DVec2::new(11.0, 11.0), DVec2::new(53.0, 43.0));
    let mut zs = Vec::new();
    for (q, rapid) in out.toolpath.sample(None, 0.05) {
        if !rapid && q.z < -1.0 + 1e-6 {
            assert!(area.contains(q.truncate()), "a cut at {q} outside the area");
            zs.push((q.z * 1000.0).round() as i64);
        }
    }
    zs.sort_unstable();
    zs.dedup();
    for z in [-5000, -9000, -13000] {
        assert!(zs.contains(&z), "no pass at Z {}", z as f64 / 1000.0);
    }
    let o = simulate(&job, &out.toolpath, job.model.as_ref(), 0.25);
    assert_eq!(o.verification.unwrap().gouge_count, 0);
}

#[test]
fn a_filleted_boss_is_planned_with_a_ball_finish_and_cut_to_the_scallop() {
    let d = dir("boss");
    // The boss plate: 60 × 40 × 5, a D20 boss to z 15 whose top edge is rounded R3.
    let mesh = swarf::geom::extrude::filleted_boss_plate(3.0, 96, 8).unwrap();
    write_stl(&d.join("boss.stl"), &mesh);
    let opts = PlanOptions {
        tools: d.join("tools.toml").to_string_lossy().into_owned(),
        ..PlanOptions::default()
    };
    let out = d.join("job.toml");
    let p = plan(&d.join("boss.stl"), &out, &opts).unwrap_or_else(|e| panic!("{e}"));
    let fillets: Vec<_> = p
        .features
        .surfaces
        .iter()
        .filter(|s| s.kind == swarf::plan::features::SurfaceKind::Fillet)
        .collect();
    assert_eq!(fillets.len(), 1, "{:?}", p.features.surfaces);
    // The plate round the boss is a step open to every side; the fillet takes the 6 mm
    // ball (radius 3, no larger than the fillet's).
    let kinds = kinds(&p);
    assert!(kinds.contains(&("steep_shallow", 4)), "{kinds:?}");
    assert_eq!(kinds.last(), Some(&("profile", 1)));
    p.spec.save(&out).unwrap();
    let v = run_and_verify(&out, None, 0.2);
    assert_eq!(v.gouge_count, 0, "gouges {:?}", v.gouges);
    // The only leftovers are the four tabs. On the fillet's steep foot, where it turns
    // vertical into the boss's wall, the vertical cells read a cut a hundredth of a
    // millimetre off sideways as a tenth in height; measured to the surface, as a stock to
    // leave is, those are within the tolerance.
    assert_eq!(v.leftover_count, 4, "{:?}", v.leftovers);
    let outline = Region::rectangle(DVec2::splat(2.0), DVec2::new(62.0, 42.0));
    let tab = tab_height(p.spec.operation.last().unwrap());
    only_tabs_left(&v.leftovers, &outline, -10.5, tab);
}

#[test]
fn the_plan_command_writes_the_job_with_its_margins_and_refuses_negative_ones() {
    let d = dir("cli");
    write_stl(&d.join("pb.stl"), &swarf::geom::extrude::pocket_block(64));
    let run = |margin: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_swarf"))
            .current_dir(&d)
            .args([
                "plan",
                "pb.stl",
                "--machine",
                "grbl-3018",
                "--tools",
                "tools.toml",
            ])
            .args(["-o", "job.toml", "--margin", margin])
            .output()
            .unwrap()
    };
    let ok = run("3,3,1");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("outside profile"));
    let job = Job::load(&d.join("job.toml")).unwrap();
    assert_eq!(job.spec.stock.unwrap().margin, Some([3.0, 3.0, 1.0]));
    let bad = run("-1,2,2");
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("must not be negative"));
    assert_eq!(run("1,2").status.code(), Some(2));
}
