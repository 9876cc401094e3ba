//! 2.5D benchmarks: whole pockets through the `pocket` strategy (slicing, offsets, rings
//! or rows, entries, linking), and an outside profile with tabs.
//!
//! - `pocket_block_*`: the pocket of the generated pocket block (40 × 30 with R5 corners,
//!   10 mm deep in 2 mm steps, 6 mm end mill, 2.4 mm stepover), found in the model;
//! - `large_pocket_*`: a 200 × 150 rounded rectangle with three islands, 6 mm deep in
//!   2 mm steps, same tool; `large_pocket_adaptive*`: its adaptive clearing at 10 %
//!   step-over, and that path simulated at 0.25 mm with and without the engagement
//!   certificate.
//!
//! Run with `cargo bench --no-default-features --bench cam25d`.

use swarf::cam::{strategy, CamContext, Heights, Tolerances};
use swarf::geom::{Aabb3, DVec3, Mesh, Stock};
use swarf::progress::Progress;
use swarf::tool::{Tool, ToolSpec};

fn main() {
    divan::main();
}

fn tool() -> Tool {
    let spec: ToolSpec = toml::from_str(
        "number = 1\nkind = \"flat\"\ndiameter = 6.0\nflute_length = 20.0\nstepover = 2.4\nstepdown = 2.0",
    )
    .unwrap();
    spec.build().unwrap()
}

fn run(kind: &str, model: Option<&Mesh>, stock: &Stock, params: &str) -> usize {
    let tool = tool();
    let progress = Progress::none();
    let top = stock.top();
    let ctx = CamContext {
        model,
        drawing: None,
        stock,
        tool: &tool,
        feed: 900.0,
        plunge_feed: 300.0,
        spindle_rpm: 10000.0,
        heights: Heights {
            clearance_z: top + 10.0,
            retract_z: top + 2.0,
        },
        tolerances: Tolerances::default(),
        progress: &progress,
    };
    let table: toml::Table = toml::from_str(params).unwrap();
    let out = strategy(kind).unwrap()(&ctx, &table).unwrap();
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    out.section.moves.len()
}

fn block() -> (Mesh, Stock) {
    let m = swarf::geom::extrude::pocket_block(64);
    let b = m.bounds();
    (m, Stock::Box(b))
}

const LARGE: &str = "region = { rectangle = [0.0, 0.0, 200.0, 150.0], corner_radius = 8.0, island_circles = [[50.0, 50.0, 12.0], [140.0, 90.0, 20.0]], islands = [[[90.0, 20.0], [120.0, 20.0], [120.0, 50.0], [90.0, 50.0]]] }\ndepth = 6.0\n";

fn large_stock() -> Stock {
    Stock::Box(Aabb3::new(
        DVec3::new(-5.0, -5.0, -20.0),
        DVec3::new(205.0, 155.0, 0.0),
    ))
}

#[divan::bench(sample_count = 10)]
fn pocket_block_contour() -> usize {
    let (m, s) = block();
    run(
        "pocket",
        Some(&m),
        &s,
        "depth = 10.0\npattern = \"contour\"",
    )
}

#[divan::bench(sample_count = 10)]
fn pocket_block_zigzag() -> usize {
    let (m, s) = block();
    run("pocket", Some(&m), &s, "depth = 10.0\npattern = \"zigzag\"")
}

#[divan::bench(sample_count = 10)]
fn large_pocket_contour() -> usize {
    run(
        "pocket",
        None,
        &large_stock(),
        &format!("{LARGE}pattern = \"contour\""),
    )
}

#[divan::bench(sample_count = 10)]
fn large_pocket_zigzag() -> usize {
    run(
        "pocket",
        None,
        &large_stock(),
        &format!("{LARGE}pattern = \"zigzag\""),
    )
}

#[divan::bench(sample_count = 10)]
fn pocket_block_outside_profile_with_tabs() -> usize {
    let (m, _) = block();
    let s = Stock::Box(m.bounds().expanded(DVec3::new(3.0, 3.0, 0.0)));
    run(
        "profile",
        Some(&m),
        &s,
        "stepdown = 3.0\ntabs = 4\nfinish = true\nstock_to_leave = 0.3",
    )
}

/// Adaptive clearing of the large pocket at 10 % step-over (0.6 mm, 36.87°).
fn large_adaptive() -> &'static swarf::toolpath::Section {
    static PATH: std::sync::OnceLock<swarf::toolpath::Section> = std::sync::OnceLock::new();
    PATH.get_or_init(|| adaptive_section(&format!("{LARGE}stepover = 0.6")))
}

fn adaptive_section(params: &str) -> swarf::toolpath::Section {
    let tool = tool();
    let progress = Progress::none();
    let stock = large_stock();
    let ctx = CamContext {
        model: None,
        drawing: None,
        stock: &stock,
        tool: &tool,
        feed: 900.0,
        plunge_feed: 300.0,
        spindle_rpm: 10000.0,
        heights: Heights {
            clearance_z: 10.0,
            retract_z: 2.0,
        },
        tolerances: Tolerances::default(),
        progress: &progress,
    };
    let table: toml::Table = toml::from_str(params).unwrap();
    strategy("adaptive").unwrap()(&ctx, &table).unwrap().section
}

#[divan::bench(sample_count = 5)]
fn large_pocket_adaptive() -> usize {
    run(
        "adaptive",
        None,
        &large_stock(),
        &format!("{LARGE}stepover = 0.6"),
    )
}

/// The adaptive path's simulation at 0.25 mm, with or without the engagement certificate.
fn simulate_large_adaptive(certify: bool) -> f64 {
    use swarf::sim::{SimConfig, SimTools, Simulation};
    let tp = swarf::toolpath::Toolpath {
        name: "adaptive".into(),
        sections: vec![large_adaptive().clone()],
    };
    let cfg = SimConfig {
        resolution: 0.25,
        measure_engagement: certify,
        ..Default::default()
    };
    let cutter = tool().cutter;
    let mut sim = Simulation::new(&tp, &SimTools::one(cutter), &large_stock(), &cfg).unwrap();
    sim.run(&Progress::none()).unwrap();
    sim.removed_volume()
}

#[divan::bench(sample_count = 3)]
fn large_pocket_adaptive_sim_plain() -> f64 {
    simulate_large_adaptive(false)
}

#[divan::bench(sample_count = 3)]
fn large_pocket_adaptive_sim_certified() -> f64 {
    simulate_large_adaptive(true)
}
