//! 2D drawings (DXF, SVG) as input: loaders, chaining, nesting and jobs that take their
//! geometry from a drawing. Every drawing is written here as text; every expected value is
//! derived by hand in the comment beside it.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use swarf::geom::drawing::{self, Drawing, LoadOptions, Shape};
use swarf::geom::region::Segment;
use swarf::geom::DVec2;
use swarf::job::Job;
use swarf::progress::Progress;

/// A DXF file (R2000) with the given header variables, blocks and entities, each a list
/// of `code, value` lines as DXF writes them.
fn dxf(header: &str, blocks: &str, entities: &str) -> String {
    let mut s = String::from("0\nSECTION\n2\nHEADER\n9\n$ACADVER\n1\nAC1015\n");
    s += header;
    s += "0\nENDSEC\n0\nSECTION\n2\nBLOCKS\n";
    s += blocks;
    s += "0\nENDSEC\n0\nSECTION\n2\nENTITIES\n";
    s += entities;
    s += "0\nENDSEC\n0\nEOF\n";
    s
}

fn units(n: i32) -> String {
    format!("9\n$INSUNITS\n70\n{n}\n")
}

fn line(layer: &str, a: [f64; 2], b: [f64; 2]) -> String {
    format!(
        "0\nLINE\n8\n{layer}\n10\n{}\n20\n{}\n30\n0.0\n11\n{}\n21\n{}\n31\n0.0\n",
        a[0], a[1], b[0], b[1]
    )
}

fn circle(layer: &str, c: [f64; 2], r: f64) -> String {
    format!(
        "0\nCIRCLE\n8\n{layer}\n10\n{}\n20\n{}\n30\n0.0\n40\n{r}\n",
        c[0], c[1]
    )
}

fn arc(layer: &str, c: [f64; 2], r: f64, a0: f64, a1: f64) -> String {
    format!(
        "0\nARC\n8\n{layer}\n10\n{}\n20\n{}\n30\n0.0\n40\n{r}\n50\n{a0}\n51\n{a1}\n",
        c[0], c[1]
    )
}

/// An LWPOLYLINE of `(x, y, bulge)` vertices.
fn lwpolyline(layer: &str, closed: bool, v: &[(f64, f64, f64)]) -> String {
    let mut s = format!(
        "0\nLWPOLYLINE\n8\n{layer}\n90\n{}\n70\n{}\n",
        v.len(),
        if closed { 1 } else { 0 }
    );
    for (x, y, b) in v {
        s += &format!("10\n{x}\n20\n{y}\n");
        if *b != 0.0 {
            s += &format!("42\n{b}\n");
        }
    }
    s
}

fn read_dxf(text: &str) -> Drawing {
    drawing::load_bytes(text.as_bytes(), Path::new("t.dxf"), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

fn read_svg(text: &str) -> Drawing {
    drawing::load_bytes(text.as_bytes(), Path::new("t.svg"), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

fn region_of(d: &Drawing) -> swarf::geom::region::Region {
    let shapes: Vec<&Shape> = d.shapes.iter().collect();
    Drawing::region(&shapes, 1e-4, &mut Vec::new())
}

/// Largest distance from the points of `f` on [0, 1] (sampled finely) to the shape.
fn max_deviation(s: &Shape, f: impl Fn(f64) -> DVec2) -> f64 {
    let segs: Vec<Segment> = s.segments().collect();
    (0..=2000)
        .map(|i| {
            let p = f(i as f64 / 2000.0);
            segs.iter()
                .map(|g| g.distance_to(p))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn lines_in_any_order_close_a_rectangle_with_its_area_and_perimeter() {
    // 40 × 30, drawn as four LINEs out of order and in mixed directions.
    let e = [
        line("CUT", [40.0, 0.0], [40.0, 30.0]),
        line("CUT", [0.0, 0.0], [40.0, 0.0]),
        line("CUT", [0.0, 30.0], [0.0, 0.0]),
        line("CUT", [0.0, 30.0], [40.0, 30.0]),
    ]
    .concat();
    let d = read_dxf(&dxf(&units(4), "", &e));
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    assert_eq!(d.shapes.len(), 1);
    assert!(d.shapes[0].closed);
    assert_eq!(d.shapes[0].layer, "CUT");
    let r = region_of(&d);
    assert!(close(r.area(), 1200.0, 1e-9), "{}", r.area());
    assert!(close(r.perimeter(), 140.0, 1e-9));
}

#[test]
fn a_bulged_polyline_slot_keeps_its_arcs_exact() {
    // A 20 × 10 rectangle with a half circle of radius 5 on each short side (bulge 1 is a
    // half turn counter-clockwise): area 20·10 + π·5², perimeter 2·20 + 2π·5.
    let e = lwpolyline(
        "0",
        true,
        &[
            (0.0, 0.0, 0.0),
            (20.0, 0.0, 1.0),
            (20.0, 10.0, 0.0),
            (0.0, 10.0, 1.0),
        ],
    );
    let d = read_dxf(&dxf(&units(4), "", &e));
    let r = region_of(&d);
    assert!(close(r.area(), 200.0 + 25.0 * PI, 1e-9), "{}", r.area());
    assert!(close(r.perimeter(), 40.0 + 10.0 * PI, 1e-9));
    // The arc really bulges outwards: (25, 5) is on the boundary, (24.9, 5) inside.
    assert!(r.contains(DVec2::new(24.9, 5.0)) && !r.contains(DVec2::new(25.1, 5.0)));
}

#[test]
fn arcs_and_lines_chain_into_a_rounded_shape_and_units_scale_it() {
    // A 10 × 10 square in inches with its top edge replaced by a half circle of radius 5
    // around (5, 10), drawn as ARC 0°..180°: area (100 + π·25/2) in² = that × 25.4² mm².
    let e = [
        line("0", [0.0, 0.0], [10.0, 0.0]),
        line("0", [10.0, 0.0], [10.0, 10.0]),
        arc("0", [5.0, 10.0], 5.0, 0.0, 180.0),
        line("0", [0.0, 10.0], [0.0, 0.0]),
    ]
    .concat();
    let d = read_dxf(&dxf(&units(1), "", &e));
    assert_eq!(d.shapes.len(), 1, "{:?}", d.warnings);
    let want = (100.0 + 12.5 * PI) * 25.4 * 25.4;
    let r = region_of(&d);
    assert!(close(r.area(), want, 1e-6 * want), "{} vs {want}", r.area());
    assert!(d.units.contains("inch"), "{}", d.units);
}

#[test]
fn an_insert_with_rotation_and_scale_lands_where_its_matrix_says() {
    // Block SQ: the rectangle (0,0)..(10,5), base point (2,1). INSERT at (100,50), scale
    // (2,3), rotation 90°: p ↦ (100,50) + R90·S·(p − (2,1)). Corner (10,5) → (8,4) →
    // (16,12) → (−12,16) → (88,66); corner (0,0) → (−2,−1) → (−4,−3) → (3,−4) → (103,46).
    // Area 10·5·2·3 = 300.
    let block = format!(
        "0\nBLOCK\n8\n0\n2\nSQ\n70\n0\n10\n2.0\n20\n1.0\n30\n0.0\n3\nSQ\n{}0\nENDBLK\n8\n0\n",
        lwpolyline(
            "0",
            true,
            &[
                (0.0, 0.0, 0.0),
                (10.0, 0.0, 0.0),
                (10.0, 5.0, 0.0),
                (0.0, 5.0, 0.0)
            ]
        )
    );
    let insert = "0\nINSERT\n8\nPARTS\n2\nSQ\n10\n100.0\n20\n50.0\n30\n0.0\n41\n2.0\n42\n3.0\n43\n1.0\n50\n90.0\n";
    let d = read_dxf(&dxf(&units(4), &block, insert));
    assert_eq!(d.shapes.len(), 1, "{:?}", d.warnings);
    let s = &d.shapes[0];
    assert_eq!(s.layer, "PARTS", "block layer 0 takes the insert's layer");
    let has = |p: DVec2| s.vertices.iter().any(|v| (v.p - p).length() < 1e-9);
    assert!(has(DVec2::new(88.0, 66.0)), "{:?}", s.vertices);
    assert!(has(DVec2::new(103.0, 46.0)), "{:?}", s.vertices);
    assert!(close(region_of(&d).area(), 300.0, 1e-9));
}

#[test]
fn a_mirrored_insert_flips_its_arcs_and_keeps_them_true() {
    // Block: a circle of radius 2 at (5, 0) and an arc 0°..90° of radius 3 about the
    // origin. INSERT at (0,0) with x scale −1 (a mirror in X): the circle lands at
    // (−5, 0), the arc runs from (−3, 0) to (0, 3), clockwise, still radius 3.
    let block = format!(
        "0\nBLOCK\n8\n0\n2\nM\n70\n0\n10\n0.0\n20\n0.0\n30\n0.0\n3\nM\n{}{}0\nENDBLK\n8\n0\n",
        circle("0", [5.0, 0.0], 2.0),
        arc("0", [0.0, 0.0], 3.0, 0.0, 90.0)
    );
    let insert = "0\nINSERT\n8\nA\n2\nM\n10\n0.0\n20\n0.0\n30\n0.0\n41\n-1.0\n42\n1.0\n43\n1.0\n";
    let d = read_dxf(&dxf(&units(4), &block, insert));
    let c = d
        .shapes
        .iter()
        .find_map(|s| s.circle)
        .expect("the circle stays a circle");
    assert!((c.0 - DVec2::new(-5.0, 0.0)).length() < 1e-12 && close(c.1, 2.0, 1e-12));
    let a = d.shapes.iter().find(|s| s.circle.is_none()).unwrap();
    let seg: Vec<Segment> = a.segments().collect();
    assert_eq!(seg.len(), 1);
    match seg[0] {
        Segment::Arc { a, b, center, ccw } => {
            assert!((a - DVec2::new(-3.0, 0.0)).length() < 1e-12, "{a}");
            assert!((b - DVec2::new(0.0, 3.0)).length() < 1e-12, "{b}");
            assert!(center.length() < 1e-12);
            assert!(!ccw, "a mirror turns counter-clockwise arcs clockwise");
        }
        s => panic!("{s:?}"),
    }
}

#[test]
fn a_spline_is_fitted_within_the_tolerance() {
    // Degree 2, knots 0 0 0 1 1 1: the quadratic Bézier through control points
    // (0,0), (10,20), (20,0), B(t) = (20t, 40t(1−t)).
    let e = "0\nSPLINE\n8\n0\n70\n8\n71\n2\n72\n6\n73\n3\n40\n0.0\n40\n0.0\n40\n0.0\n40\n1.0\n40\n1.0\n40\n1.0\n10\n0.0\n20\n0.0\n30\n0.0\n10\n10.0\n20\n20.0\n30\n0.0\n10\n20.0\n20\n0.0\n30\n0.0\n";
    let d = read_dxf(&dxf(&units(4), "", e));
    assert_eq!(d.shapes.len(), 1, "{:?}", d.warnings);
    let s = &d.shapes[0];
    let dev = max_deviation(s, |t| DVec2::new(20.0 * t, 40.0 * t * (1.0 - t)));
    assert!(dev <= 0.01, "max deviation {dev}");
    assert!(
        s.segments().any(|g| matches!(g, Segment::Arc { .. })),
        "fitted with arcs"
    );
    // A rational quadratic with weights 1, √2/2, 1 is exactly the quarter circle of
    // radius 10 from (10,0) to (0,10): every fitted vertex lies on it.
    let w = std::f64::consts::FRAC_1_SQRT_2;
    let e = format!("0\nSPLINE\n8\n0\n70\n12\n71\n2\n40\n0.0\n40\n0.0\n40\n0.0\n40\n1.0\n40\n1.0\n40\n1.0\n41\n1.0\n41\n{w}\n41\n1.0\n10\n10.0\n20\n0.0\n30\n0.0\n10\n10.0\n20\n10.0\n30\n0.0\n10\n0.0\n20\n10.0\n30\n0.0\n");
    let d = read_dxf(&dxf(&units(4), "", &e));
    let s = &d.shapes[0];
    let dev = max_deviation(s, |t| {
        let a = t * PI / 2.0;
        DVec2::new(10.0 * a.cos(), 10.0 * a.sin())
    });
    assert!(dev <= 0.01, "max deviation {dev}");
    for v in &s.vertices {
        assert!(close(v.p.length(), 10.0, 0.01), "{}", v.p);
    }
}

#[test]
fn a_full_ellipse_closes_with_its_area() {
    // Centre (0,0), major axis (20,0), ratio 0.5: area π·20·10, within the fit tolerance
    // times the perimeter (< 2π·20).
    let e = "0\nELLIPSE\n8\n0\n10\n0.0\n20\n0.0\n30\n0.0\n11\n20.0\n21\n0.0\n31\n0.0\n40\n0.5\n41\n0.0\n42\n6.283185307179586\n";
    let d = read_dxf(&dxf(&units(4), "", e));
    assert_eq!(d.shapes.len(), 1, "{:?}", d.warnings);
    assert!(d.shapes[0].closed);
    let a = region_of(&d).area();
    assert!(close(a, PI * 200.0, 0.01 * 2.0 * PI * 20.0), "{a}");
    let dev = max_deviation(&d.shapes[0], |t| {
        let a = t * 2.0 * PI;
        DVec2::new(20.0 * a.cos(), 10.0 * a.sin())
    });
    assert!(dev <= 0.01, "max deviation {dev}");
}

#[test]
fn nested_shapes_become_islands_and_colours_and_layers_are_kept() {
    // A 40 × 30 outline with a circle of radius 5 inside: area 1200 − 25π.
    let e = format!(
        "{}{}",
        lwpolyline(
            "POCKET",
            true,
            &[
                (0.0, 0.0, 0.0),
                (40.0, 0.0, 0.0),
                (40.0, 30.0, 0.0),
                (0.0, 30.0, 0.0)
            ]
        ),
        circle("POCKET", [20.0, 15.0], 5.0)
            .replace("0\nCIRCLE\n8\nPOCKET\n", "0\nCIRCLE\n8\nPOCKET\n62\n3\n")
    );
    let d = read_dxf(&dxf(&units(4), "", &e));
    let r = region_of(&d);
    assert!(close(r.area(), 1200.0 - 25.0 * PI, 1e-9), "{}", r.area());
    assert!(!r.contains(DVec2::new(22.0, 16.0)) && r.contains(DVec2::new(26.0, 15.0)));
    let c = d.shapes.iter().find(|s| s.circle.is_some()).unwrap();
    assert_eq!(c.color, Some(drawing::Color::Aci(3)));
    assert_eq!(d.layers(), vec!["POCKET"]);
}

#[test]
fn svg_viewbox_and_units_scale_and_y_points_up() {
    // 100 mm × 50 mm page showing the viewBox 0 0 200 100: 0.5 mm per user unit. The
    // rect x 20..120, y 10..50 is 50 × 20 mm; x 10..60 mm, and with Y up from the page's
    // bottom (y_mm = 50 − y/2): y 25..45 mm.
    let svg = r##"<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="50mm" viewBox="0 0 200 100">
      <rect x="20" y="10" width="100" height="40" fill="none" stroke="#ff0000"/></svg>"##;
    let d = read_svg(svg);
    assert_eq!(d.shapes.len(), 1, "{:?}", d.warnings);
    let b = d.bounds();
    assert!((b.min - DVec2::new(10.0, 25.0)).length() < 1e-4, "{b:?}");
    assert!((b.max - DVec2::new(60.0, 45.0)).length() < 1e-4, "{b:?}");
    assert!(close(region_of(&d).area(), 1000.0, 1e-2));
    assert_eq!(d.shapes[0].color, Some(drawing::Color::Rgb([255, 0, 0])));
}

#[test]
fn svg_nested_transforms_compose_and_groups_name_layers() {
    // 1 user unit = 1 mm (100 mm page, viewBox 100). translate(10,0) then scale(2): the
    // 5 × 5 square at (1,1) becomes x 12..22, y (page) 2..12 → y up 88..98. Area 100.
    let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="100mm" viewBox="0 0 100 100">
      <g id="outline" transform="translate(10,0)"><g transform="scale(2)">
        <path d="M 1 1 h 5 v 5 h -5 z"/></g></g></svg>"#;
    let d = read_svg(svg);
    let b = d.bounds();
    assert!((b.min - DVec2::new(12.0, 88.0)).length() < 1e-4, "{b:?}");
    assert!((b.max - DVec2::new(22.0, 98.0)).length() < 1e-4, "{b:?}");
    assert!(close(region_of(&d).area(), 100.0, 1e-3));
    assert_eq!(d.shapes[0].layer, "outline");
}

#[test]
fn an_svg_bezier_is_fitted_within_the_tolerance_and_a_circle_is_recognised() {
    // The cubic from (0,0) with controls (10,30), (30,30) to (40,0), in mm with Y up
    // (y_mm = 100 − y).
    let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="100mm" height="100mm" viewBox="0 0 100 100">
      <path d="M 0 0 C 10 30 30 30 40 0" fill="none" stroke="black"/>
      <circle cx="70" cy="70" r="6"/></svg>"#;
    let d = read_svg(svg);
    let curve = d.shapes.iter().find(|s| !s.closed).expect("the open curve");
    let b = |t: f64| {
        let s = 1.0 - t;
        let p = DVec2::new(0.0, 0.0) * s * s * s
            + DVec2::new(10.0, 30.0) * 3.0 * s * s * t
            + DVec2::new(30.0, 30.0) * 3.0 * s * t * t
            + DVec2::new(40.0, 0.0) * t * t * t;
        DVec2::new(p.x, 100.0 - p.y)
    };
    let dev = max_deviation(curve, b);
    assert!(dev <= 0.01, "max deviation {dev}");
    // usvg writes the circle as four cubics; their fitted arcs share one centre and radius.
    let c = d.shapes.iter().find_map(|s| s.circle).unwrap_or_else(|| {
        let closed: Vec<Vec<Segment>> = d
            .shapes
            .iter()
            .filter(|s| s.closed)
            .map(|s| s.segments().collect())
            .collect();
        panic!("circle not recognised: {closed:?}")
    });
    assert!((c.0 - DVec2::new(70.0, 30.0)).length() < 0.01, "{:?}", c);
    assert!(close(c.1, 6.0, 0.01), "{c:?}");
}

#[test]
fn bad_drawings_get_clear_messages() {
    // Truncated in the middle of an entity.
    let full = dxf(&units(4), "", &line("0", [0.0, 0.0], [1.0, 0.0]));
    let cut = &full[..full.len() / 2 + 3];
    let e = drawing::load_bytes(
        cut.as_bytes(),
        Path::new("cut.dxf"),
        &LoadOptions::default(),
    );
    if let Err(e) = &e {
        assert!(e.to_string().contains("cut.dxf"), "{e}");
    }
    // Unknown entities are skipped with a warning naming them; zero-length lines too.
    let text = format!(
        "{}0\nTEXT\n5\n2F\n8\nNOTES\n10\n0.0\n20\n0.0\n40\n2.0\n1\nhello\n{}",
        line("0", [0.0, 0.0], [0.0, 0.0]),
        line("0", [0.0, 0.0], [5.0, 0.0])
    );
    let d = read_dxf(&dxf(&units(4), "", &text));
    let all = d.warnings.join("\n");
    assert!(all.contains("TEXT") && all.contains("#2F"), "{all}");
    assert!(all.contains("zero-length"), "{all}");
    assert!(all.contains("open chain"), "{all}");
    // Absurd units: a part in light years is refused, naming the entity and the unit.
    let e = drawing::load_bytes(
        dxf(&units(19), "", &line("0", [0.0, 0.0], [1.0, 0.0])).as_bytes(),
        Path::new("far.dxf"),
        &LoadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("far.dxf") && e.contains("LINE") && e.contains("light year"),
        "{e}"
    );
    // A bow tie is read by the non-zero rule with a warning naming it.
    let d = read_dxf(&dxf(
        &units(4),
        "",
        &lwpolyline(
            "BOW",
            true,
            &[
                (0.0, 0.0, 0.0),
                (10.0, 10.0, 0.0),
                (10.0, 0.0, 0.0),
                (0.0, 10.0, 0.0),
            ],
        ),
    ));
    let mut w = Vec::new();
    let r = Drawing::region(&d.shapes.iter().collect::<Vec<_>>(), 1e-3, &mut w);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("BOW") && w[0].contains("(5.000, 5.000)"),
        "{}",
        w[0]
    );
    assert!(close(r.area(), 50.0, 1e-6), "{}", r.area());
    // Not a drawing at all, and a garbage SVG.
    assert!(drawing::load_bytes(b"hello", Path::new("x.dxf"), &LoadOptions::default()).is_err());
    let e = drawing::load_bytes(b"<svg", Path::new("x.svg"), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.svg"), "{e}");
}

// ------------------------------------------------------------------ jobs

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-drawing-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const TOOLS: &str = r#"
[[tool]]
number = 1
kind = "flat"
diameter = 4.0
flute_length = 20.0
feed = 800.0
plunge_feed = 200.0
stepdown = 2.0
stepover = 1.6

[[tool]]
number = 2
kind = "drill"
diameter = 5.0
flute_length = 40.0
"#;

/// The part's drawing: the pocket outline 40 × 30 at (10,10) with an island of radius 6
/// at (30,25) on layer POCKET, two holes D5 and one D8 on layer HOLES, an open text-like
/// stroke on ENGRAVE, and the part's 60 × 50 outline on OUTLINE.
fn part_dxf() -> String {
    let e = [
        lwpolyline(
            "POCKET",
            true,
            &[
                (10.0, 10.0, 0.0),
                (50.0, 10.0, 0.0),
                (50.0, 40.0, 0.0),
                (10.0, 40.0, 0.0),
            ],
        ),
        circle("POCKET", [30.0, 25.0], 6.0),
        circle("HOLES", [4.0, 4.0], 2.5),
        circle("HOLES", [56.0, 46.0], 2.5),
        circle("HOLES", [56.0, 4.0], 4.0),
        line("ENGRAVE", [5.0, 45.0], [20.0, 45.0]),
        arc("ENGRAVE", [20.0, 47.0], 2.0, 270.0, 90.0),
        lwpolyline(
            "OUTLINE",
            true,
            &[
                (0.0, 0.0, 0.0),
                (60.0, 0.0, 0.0),
                (60.0, 50.0, 0.0),
                (0.0, 50.0, 0.0),
            ],
        ),
    ]
    .concat();
    dxf(&units(4), "", &e)
}

fn drawing_job(name: &str, ops: &str) -> Job {
    let dir = tmp_dir(name);
    std::fs::write(dir.join("part.dxf"), part_dxf()).unwrap();
    let text = format!(
        "machine = \"grbl-3018\"\ndrawing = \"part.dxf\"\n{TOOLS}\n[stock]\nmin = [0.0, 0.0, 0.0]\nmax = [60.0, 50.0, 10.0]\n[origin]\nx = \"min\"\ny = \"min\"\nz = \"top\"\n{ops}"
    );
    let path = dir.join("job.toml");
    std::fs::write(&path, &text).unwrap();
    Job::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_pocket_with_an_island_from_a_drawing_cuts_it_without_gouges() {
    let job = drawing_job(
        "pocket",
        "[[operation]]\nkind = \"pocket\"\ntool = 1\nlayer = \"POCKET\"\ndepth = 3.0\n",
    );
    let out = job.run(&Progress::none()).unwrap_or_else(|e| panic!("{e}"));
    // The part: the stock block with the pocket minus the island 3 mm deep (work Z: top 0).
    let pocket =
        swarf::geom::region::Region::rectangle(DVec2::new(10.0, 10.0), DVec2::new(50.0, 40.0))
            .difference(&swarf::geom::region::Region::circle(
                DVec2::new(30.0, 25.0),
                6.0,
            ));
    let base = swarf::geom::region::Region::rectangle(DVec2::ZERO, DVec2::new(60.0, 50.0));
    let part = swarf::geom::extrude::stack(
        &[
            swarf::geom::extrude::Layer {
                z0: -10.0,
                z1: -3.0,
                region: base.clone(),
            },
            swarf::geom::extrude::Layer {
                z0: -3.0,
                z1: 0.0,
                region: base.difference(&pocket),
            },
        ],
        0.005,
    )
    .unwrap();
    let sim = {
        let mut s = swarf::sim::Simulation::new(
            &out.toolpath,
            &swarf::sim::SimTools::library(&job.tools),
            &job.stock,
            &swarf::sim::SimConfig {
                resolution: 0.25,
                ..Default::default()
            },
        )
        .unwrap();
        s.run(&Progress::none()).unwrap();
        s
    };
    let v = swarf::sim::verify::verify(&sim, &part, &Default::default());
    assert_eq!(v.gouge_count, 0, "{:?}", v.gouges);
    // The pocket is cleared: only the four square corners a round tool cannot reach are
    // left thicker than the tolerance.
    assert!(v.leftover_count <= 4, "{:?}", v.leftovers);
    let uncut = &out.reports[0].uncut;
    assert!(uncut.is_empty(), "{uncut:?}");
}

#[test]
fn drill_points_are_the_circle_centres_of_the_chosen_diameter() {
    let job = drawing_job(
        "drill",
        "[[operation]]\nkind = \"drill\"\ntool = 2\nlayer = \"HOLES\"\ndiameter_max = 6.0\ndepth = 5.0\n",
    );
    let out = job.run(&Progress::none()).unwrap_or_else(|e| panic!("{e}"));
    let mut at: Vec<[i64; 2]> = out
        .toolpath
        .sections
        .iter()
        .flat_map(|s| &s.moves)
        .filter_map(|m| match m {
            swarf::toolpath::Move::Cycle(c) => {
                Some([(c.at.x * 1e6).round() as i64, (c.at.y * 1e6).round() as i64])
            }
            _ => None,
        })
        .collect();
    at.sort_unstable();
    // Only the two D5 circles: the D8 one is outside diameter_max.
    assert_eq!(at, vec![[4_000_000, 4_000_000], [56_000_000, 46_000_000]]);
    assert!(
        out.reports[0]
            .warnings
            .iter()
            .any(|w| w.contains("not circles")),
        "{:?}",
        out.reports[0].warnings
    );
}

#[test]
fn profile_outside_and_engrave_follow_the_drawing() {
    let job = drawing_job(
        "profile",
        "[[operation]]\nkind = \"profile\"\ntool = 1\nlayer = \"OUTLINE\"\nside = \"outside\"\nlead_radius = 0.0\ndepth = 4.0\n\
         [[operation]]\nkind = \"engrave\"\ntool = 1\nlayer = \"ENGRAVE\"\ndepth = 0.5\n",
    );
    let out = job.run(&Progress::none()).unwrap_or_else(|e| panic!("{e}"));
    let pts = out.toolpath.sample(None, 0.05);
    // The profile's tool centre runs 2 mm outside the 60 × 50 outline at full depth.
    let deep: Vec<_> = pts
        .iter()
        .filter(|(p, r)| !r && (p.z + 4.0).abs() < 1e-6)
        .collect();
    assert!(!deep.is_empty());
    for (p, _) in &deep {
        let dx = (-p.x).max(p.x - 60.0);
        let dy = (-p.y).max(p.y - 50.0);
        let d = if dx > 0.0 && dy > 0.0 {
            dx.hypot(dy)
        } else {
            dx.max(dy)
        };
        assert!(close(d, 2.0, 0.02), "{p}: {d}");
    }
    // The engraving follows the line y = 45 and the half circle around (20, 47) at −0.5.
    let eng: Vec<_> = pts
        .iter()
        .filter(|(p, r)| !r && (p.z + 0.5).abs() < 1e-6)
        .collect();
    assert!(!eng.is_empty());
    for (p, _) in &eng {
        let on_line = close(p.y, 45.0, 1e-6) && p.x >= 5.0 - 1e-6 && p.x <= 20.0 + 1e-6;
        let on_arc = close((p.truncate() - DVec2::new(20.0, 47.0)).length(), 2.0, 0.01)
            && p.x >= 20.0 - 1e-6;
        assert!(on_line || on_arc, "{p}");
    }
    assert!(out.toolpath.sections.iter().any(|s| s
        .moves
        .iter()
        .any(|m| matches!(m, swarf::toolpath::Move::Arc { .. }))));
}

#[test]
fn a_job_naming_a_missing_layer_says_which_layers_there_are() {
    let job = drawing_job(
        "layer",
        "[[operation]]\nkind = \"pocket\"\ntool = 1\nlayer = \"NOPE\"\ndepth = 1.0\n",
    );
    let e = job.run(&Progress::none()).unwrap_err().to_string();
    assert!(
        e.contains("NOPE") && e.contains("POCKET") && e.contains("HOLES"),
        "{e}"
    );
}
