//! The half-size bench pocket's adaptive path (`tests/adaptive.rs`: 100 × 75, R8 corners,
//! three islands, 6 mm flat, step-over 0.6, one 2 mm level) simulated at 0.25 mm, with or
//! without the engagement certificate, for profiling (`valgrind --tool=callgrind`,
//! `RAYON_NUM_THREADS=1`). Arguments: `plain`, `certified` or `load` (reads the path and
//! stops: the fixed cost to subtract), and a file that caches the planned path (JSON,
//! planned and written when missing; `/tmp/swarf_half_pocket.json` by default).
use std::time::Instant;
use swarf::cam::{strategy, CamContext, Heights, Tolerances};
use swarf::geom::{Aabb3, DVec3, Stock};
use swarf::progress::Progress;
use swarf::sim::{SimConfig, SimTools, Simulation};
use swarf::tool::ToolSpec;
use swarf::toolpath::{Section, Toolpath};

fn main() {
    let mode = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "certified".into());
    let cache = std::env::args()
        .nth(2)
        .unwrap_or_else(|| "/tmp/swarf_half_pocket.json".into());
    let certify = match mode.as_str() {
        "plain" => false,
        "certified" => true,
        "load" => false,
        other => panic!("mode {other}: give plain, certified or load"),
    };
    let stock = Stock::Box(Aabb3::new(
        DVec3::new(-2.5, -2.5, -6.0),
        DVec3::new(102.5, 77.5, 0.0),
    ));
    let spec: ToolSpec = toml::from_str(
        "number = 1\nkind = \"flat\"\ndiameter = 6.0\nflute_length = 20.0\nstepover = 2.4\nstepdown = 2.0",
    )
    .unwrap();
    let tool = spec.build().unwrap();
    let section: Section = match std::fs::read(&cache) {
        Ok(bytes) => serde_json::from_slice(&bytes).unwrap(),
        Err(_) => {
            let progress = Progress::none();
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
            let params = "region = { rectangle = [0.0, 0.0, 100.0, 75.0], corner_radius = 8.0, \
                  island_circles = [[25.0, 25.0, 6.0], [70.0, 45.0, 10.0]], \
                  islands = [[[45.0, 10.0], [60.0, 10.0], [60.0, 25.0], [45.0, 25.0]]] }\n\
                  depth = 2.0\nstepover = 0.6";
            let table: toml::Table = toml::from_str(params).unwrap();
            let s = strategy("adaptive").unwrap()(&ctx, &table).unwrap().section;
            std::fs::write(&cache, serde_json::to_vec(&s).unwrap()).unwrap();
            s
        }
    };
    let tp = Toolpath {
        name: "adaptive".into(),
        sections: vec![section],
    };
    if mode == "load" {
        // The fixed cost (reading the path), to subtract from the others.
        eprintln!("load: {} moves", tp.sections[0].moves.len());
        return;
    }
    let cfg = SimConfig {
        resolution: 0.25,
        measure_engagement: certify,
        ..Default::default()
    };
    let t = Instant::now();
    let mut sim = Simulation::new(&tp, &SimTools::one(tool.cutter), &stock, &cfg).unwrap();
    sim.run(&Progress::none()).unwrap();
    let max = sim
        .engagement()
        .map(|e| e.iter().map(|m| m.engagement_deg).fold(0.0, f64::max));
    eprintln!(
        "{mode}: {} moves, {:.3} mm³ removed, engagement max {max:?}, {:.1} ms",
        tp.sections[0].moves.len(),
        sim.removed_volume(),
        t.elapsed().as_secs_f64() * 1e3
    );
}
