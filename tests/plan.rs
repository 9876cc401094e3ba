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

/// A 6 mm and a 3 mm end mill, a 10 mm drill, a 6 mm ball.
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
name = "3 mm flat"
kind = "flat"
diameter = 3.0
flute_length = 15.0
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

/// Runs the planned job and simulates it at `resolution` against `part` (work
/// coordinates); returns the job and the verification.
fn run_and_verify(
    job_path: &Path,
    part: &Mesh,
    resolution: f64,
) -> (Job, swarf::sim::verify::Verification) {
    let job = Job::load(job_path).unwrap_or_else(|e| panic!("{e}"));
    let out = job.run(&Progress::none()).unwrap_or_else(|e| panic!("{e}"));
    for r in &out.reports {
        assert!(r.uncut.is_empty(), "{}: {:?}", r.name, r.uncut);
    }
    let cfg = SimConfig {
        resolution,
        ..SimConfig::default()
    };
    let o = swarf::sim::run_program(
        "plan",
        &out.toolpath,
        &SimTools::library(&job.tools),
        &job.stock,
        Some(&job.machine),
        Some(part),
        &cfg,
        &VerifyConfig::default(),
        &Progress::none(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    (job, o.verification.expect("verified against the part"))
}

/// Every leftover is a holding tab: at the outline, no higher than the tab above the
/// profile's bottom.
fn only_tabs_left(v: &swarf::sim::verify::Verification, outline: &Region, bottom: f64, tab: f64) {
    for l in &v.leftovers {
        let p = DVec2::new(l.position[0], l.position[1]);
        assert!(
            outline.boundary_distance(p) < 4.0 && l.thickness_mm <= tab + 0.3 + 1e-9,
            "leftover {l:?} is not a tab (outline bottom {bottom})"
        );
    }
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
    std::fs::write(d.join("plate.dxf"), text).unwrap();
    let opts = PlanOptions {
        tools: d.join("tools.toml").to_string_lossy().into_owned(),
        thickness: Some(6.0),
        pocket_depth: Some(3.0),
        ..PlanOptions::default()
    };
    let out = d.join("job.toml");
    let p = plan(&d.join("plate.dxf"), &out, &opts).unwrap_or_else(|e| panic!("{e}"));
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
    let kinds: Vec<(&str, u32)> = p
        .spec
        .operation
        .iter()
        .map(|o| (o.kind.as_str(), o.tool))
        .collect();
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

    // The part: the plate below the pocket floor, and above it the plate without the
    // pocket but with its island; holes through both.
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
    let (_, v) = run_and_verify(&out, &part, 0.2);
    assert_eq!(v.gouge_count, 0, "gouges {:?}", v.gouges);
    let tab = profile.params["tab_height"].as_float().unwrap();
    assert_eq!(
        v.leftover_count, 4,
        "one leftover per tab: {:?}",
        v.leftovers
    );
    only_tabs_left(&v, &outline, -6.5, tab);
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
