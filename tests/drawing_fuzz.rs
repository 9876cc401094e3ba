//! Property tests: the drawing loaders (DXF, SVG) never panic or hang on any bytes, never
//! give a shape with a non-finite or absurd coordinate, and name the file in what they
//! refuse. Inputs are structured (entities and paths from hostile parts) and mutated
//! (valid files cut short or with bytes changed).
//!
//! `SWARF_FUZZ_CASES=N cargo test --no-default-features --test drawing_fuzz` runs N cases
//! per target instead of the CI budget.

mod fuzz_support;

use fuzz_support::{bounded, config};
use proptest::prelude::*;
use std::path::Path;
use std::time::Duration;
use swarf::geom::drawing::{load_bytes, LoadOptions, MAX_COORDINATE};

fn check(bytes: Vec<u8>, name: &'static str) -> Result<(), TestCaseError> {
    let opts = LoadOptions {
        max_shapes: 20_000,
        ..Default::default()
    };
    let r = bounded(name, Duration::from_secs(20), move || {
        load_bytes(&bytes, Path::new(name), &opts)
    });
    match r {
        Ok(d) => {
            for s in &d.shapes {
                for v in &s.vertices {
                    prop_assert!(v.p.is_finite() && v.bulge.is_finite(), "{:?}", s);
                    prop_assert!(v.p.abs().max_element() <= MAX_COORDINATE, "{:?}", s);
                }
            }
            Ok(())
        }
        Err(e) => {
            prop_assert!(!e.message.trim().is_empty(), "{e:?}");
            prop_assert!(e.to_string().contains(name), "{e}");
            Ok(())
        }
    }
}

fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => "-?[0-9]{1,3}(\\.[0-9]{1,3})?",
        1 => prop_oneof![
            Just("nan"), Just("inf"), Just("-inf"), Just("1e308"), Just("1e400"), Just(""),
            Just("-"), Just("0"), Just("1e-320"), Just("99999999999999999999"), Just("x"),
        ].prop_map(str::to_string),
    ]
}

/// One DXF entity from the kinds the loader reads (and some it skips), with random
/// group codes and values.
fn entity() -> impl Strategy<Value = String> {
    let kind = prop_oneof![
        Just("LINE"),
        Just("ARC"),
        Just("CIRCLE"),
        Just("LWPOLYLINE"),
        Just("POLYLINE"),
        Just("VERTEX"),
        Just("SEQEND"),
        Just("SPLINE"),
        Just("ELLIPSE"),
        Just("INSERT"),
        Just("TEXT"),
        Just("HATCH"),
        Just("POINT"),
    ];
    let code = prop_oneof![
        Just(8),
        Just(10),
        Just(20),
        Just(30),
        Just(11),
        Just(21),
        Just(40),
        Just(41),
        Just(42),
        Just(43),
        Just(44),
        Just(45),
        Just(50),
        Just(51),
        Just(62),
        Just(66),
        Just(70),
        Just(71),
        Just(72),
        Just(73),
        Just(90),
        Just(210),
        Just(220),
        Just(230),
        Just(2),
        Just(5),
    ];
    (kind, proptest::collection::vec((code, number()), 0..16)).prop_map(|(k, pairs)| {
        let mut s = format!("0\n{k}\n");
        for (c, v) in pairs {
            let v = match c {
                2 => "B".to_string(),
                5 => "1F".to_string(),
                8 => "L".to_string(),
                _ => v,
            };
            s += &format!("{c}\n{v}\n");
        }
        s
    })
}

fn dxf_text(blocks: Vec<String>, entities: Vec<String>, insunits: u8) -> String {
    let mut s = format!(
        "0\nSECTION\n2\nHEADER\n9\n$ACADVER\n1\nAC1015\n9\n$INSUNITS\n70\n{insunits}\n0\nENDSEC\n0\nSECTION\n2\nBLOCKS\n"
    );
    if !blocks.is_empty() {
        s += "0\nBLOCK\n2\nB\n10\n0\n20\n0\n30\n0\n";
        s += &blocks.concat();
        s += "0\nENDBLK\n";
    }
    s += "0\nENDSEC\n0\nSECTION\n2\nENTITIES\n";
    s += &entities.concat();
    s += "0\nENDSEC\n0\nEOF\n";
    s
}

fn svg_path() -> impl Strategy<Value = String> {
    let cmd = prop_oneof![
        Just("M"),
        Just("m"),
        Just("L"),
        Just("l"),
        Just("H"),
        Just("h"),
        Just("V"),
        Just("v"),
        Just("C"),
        Just("c"),
        Just("S"),
        Just("s"),
        Just("Q"),
        Just("q"),
        Just("T"),
        Just("t"),
        Just("A"),
        Just("a"),
        Just("Z"),
    ];
    proptest::collection::vec((cmd, proptest::collection::vec(number(), 0..8)), 0..12).prop_map(
        |v| {
            v.into_iter()
                .map(|(c, n)| format!("{c} {}", n.join(" ")))
                .collect::<Vec<_>>()
                .join(" ")
        },
    )
}

fn svg_text(paths: Vec<String>, transform: String, view: String, width: String) -> String {
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"50mm\" viewBox=\"{view}\"><g transform=\"{transform}\">"
    );
    for p in paths {
        s += &format!("<path d=\"{p}\"/>");
    }
    s += "<circle cx=\"5\" cy=\"5\" r=\"2\"/><rect x=\"1\" y=\"1\" width=\"3\" height=\"2\" rx=\"1\"/></g></svg>";
    s
}

proptest! {
    #![proptest_config(config(200))]

    #[test]
    fn dxf_from_hostile_entities_and_blocks(
        blocks in proptest::collection::vec(entity(), 0..4),
        entities in proptest::collection::vec(entity(), 0..12),
        insunits in 0u8..30,
    ) {
        check(dxf_text(blocks, entities, insunits).into_bytes(), "fuzz.dxf")?;
    }

    #[test]
    fn dxf_cut_short_or_with_bytes_changed(
        cut in 0usize..2000,
        flips in proptest::collection::vec((0usize..2000, any::<u8>()), 0..6),
    ) {
        let e = "0\nLWPOLYLINE\n8\nA\n90\n3\n70\n1\n10\n0\n20\n0\n42\n0.5\n10\n10\n20\n0\n10\n5\n20\n8\n\
                 0\nCIRCLE\n8\nB\n10\n3\n20\n3\n40\n1\n0\nINSERT\n8\nC\n2\nB\n10\n20\n20\n0\n41\n2\n42\n-1\n50\n30\n";
        let mut b = dxf_text(vec!["0\nARC\n8\n0\n10\n0\n20\n0\n40\n2\n50\n0\n51\n270\n".into()], vec![e.into()], 4).into_bytes();
        for (at, v) in flips {
            let n = b.len();
            b[at % n] = v;
        }
        b.truncate(cut.min(b.len()));
        check(b, "mutated.dxf")?;
    }

    #[test]
    fn svg_paths_with_every_command_and_hostile_numbers(
        paths in proptest::collection::vec(svg_path(), 0..4),
        transform in prop_oneof![
            Just("".to_string()), Just("scale(0)".to_string()), Just("scale(1e30)".to_string()),
            Just("rotate(30) translate(5,5)".to_string()), Just("matrix(1 2 3 4 5 6)".to_string()),
            Just("skewX(89.9)".to_string()),
        ],
        view in prop_oneof![Just("0 0 100 50".to_string()), Just("0 0 0 0".to_string()), Just("0 0 1e-30 1".to_string()), Just("x".to_string())],
        width in prop_oneof![Just("100mm".to_string()), Just("1e30in".to_string()), Just("-5".to_string()), Just("0".to_string())],
    ) {
        check(svg_text(paths, transform, view, width).into_bytes(), "fuzz.svg")?;
    }

    #[test]
    fn svg_cut_short_or_with_bytes_changed(
        cut in 0usize..600,
        flips in proptest::collection::vec((0usize..600, any::<u8>()), 0..6),
    ) {
        let mut b = svg_text(vec!["M 0 0 C 10 30 30 30 40 0 A 5 5 0 1 1 50 10 Z".into()], "rotate(10)".into(), "0 0 100 50".into(), "100mm".into()).into_bytes();
        for (at, v) in flips {
            let n = b.len();
            b[at % n] = v;
        }
        b.truncate(cut.min(b.len()));
        check(b, "mutated.svg")?;
    }
}
