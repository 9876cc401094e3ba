//! Known-answer tests of the material-removal simulation, verification and outputs.

use glam::{DVec2, DVec3};
use std::f64::consts::PI;
use swarf::geom::mesh::box_mesh;
use swarf::geom::{Aabb3, Mesh, Stock};
use swarf::progress::Progress;
use swarf::sim::verify::{verify, VerifyConfig};
use swarf::sim::{EventKind, SimConfig, SimTools, Simulation};
use swarf::tool::Cutter;
use swarf::toolpath::{ArcDir, CycleKind, DrillCycle, Move, Plane, Section, Toolpath};

fn program(moves: Vec<Move>) -> Toolpath {
    let mut s = Section::new("test");
    s.source_lines = (0..moves.len() as u32).map(|i| 10 * (i + 1)).collect();
    s.moves = moves;
    Toolpath {
        name: "test".into(),
        sections: vec![s],
    }
}

fn block(x: f64, y: f64, z0: f64) -> Stock {
    Stock::Box(Aabb3::new(DVec3::new(0.0, 0.0, z0), DVec3::new(x, y, 0.0)))
}

fn cfg(res: f64) -> SimConfig {
    SimConfig {
        resolution: res,
        start: Some(DVec3::new(0.0, 0.0, 10.0)),
        ..Default::default()
    }
}

fn simulate(tp: &Toolpath, tool: Cutter, stock: &Stock, res: f64) -> Simulation {
    let mut sim = Simulation::new(tp, &SimTools::one(tool), stock, &cfg(res)).unwrap();
    sim.run(&Progress::none()).unwrap();
    sim
}

fn p(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

fn lin(x: f64, y: f64, z: f64) -> Move {
    Move::Linear {
        to: p(x, y, z),
        feed: 600.0,
    }
}

fn rapid(x: f64, y: f64, z: f64) -> Move {
    Move::Rapid { to: p(x, y, z) }
}

#[test]
fn slot_volume_is_width_depth_length_plus_end_discs() {
    let res = 0.1;
    let tp = program(vec![
        rapid(20.0, 20.0, 5.0),
        // A shallow ramp in, so the flat end mill does not plunge.
        lin(20.0, 20.0, 0.5),
        lin(80.0, 20.0, -2.0),
        lin(20.0, 20.0, -2.0),
        rapid(20.0, 20.0, 5.0),
    ]);
    let stock = block(100.0, 40.0, -10.0);
    let sim = simulate(&tp, Cutter::flat(6.0), &stock, res);
    let expect = 6.0 * 2.0 * 60.0 + PI * 9.0 * 2.0;
    let removed = sim.removed_volume();
    // Cell-centre sampling: at most half a cell along the outline, times the depth.
    let bound = (2.0 * 60.0 + 2.0 * PI * 3.0) * res * 0.5 * 2.0;
    assert!(
        (removed - expect).abs() < bound,
        "{removed} vs {expect} ± {bound}"
    );
    assert!((removed - expect).abs() / expect < 0.01);
    // The stock lost exactly what the records say.
    let lost = sim.initial_volume() - sim.stock().volume();
    assert!(
        (lost - removed).abs() < 1e-3 * expect,
        "{lost} vs {removed}"
    );
    assert!(sim.events().is_empty(), "{:?}", sim.events());
}

#[test]
fn ball_raster_leaves_the_scallop_height() {
    let (r, s) = (3.0, 1.0);
    let res = 0.05;
    let mut moves = vec![rapid(5.0, 10.025, 5.0)];
    for k in 0..9 {
        let y = 10.025 + k as f64 * s;
        let (x0, x1) = if k % 2 == 0 { (5.0, 35.0) } else { (35.0, 5.0) };
        moves.push(lin(x0, y, -1.0));
        moves.push(lin(x1, y, -1.0));
    }
    let tp = program(moves);
    let stock = block(40.0, 30.0, -5.0);
    let sim = simulate(&tp, Cutter::ball(2.0 * r), &stock, res);
    let g = sim.grid();
    let cell = |x: f64, y: f64| {
        let i = ((x - g.origin.x) / res) as usize;
        let j = ((y - g.origin.y) / res) as usize;
        sim.stock().top(i, j).unwrap()
    };
    let expect = r - (r * r - s * s / 4.0).sqrt();
    for k in 2..6 {
        let y = 10.025 + k as f64 * s;
        let floor = cell(20.0, y);
        let cusp = cell(20.0, y + 0.5 * s);
        assert!((floor + 1.0).abs() < 1e-4, "floor {floor}");
        let h = cusp - floor;
        assert!((h - expect).abs() < 0.1 * expect, "scallop {h} vs {expect}");
    }
}

#[test]
fn drilled_hole_volume() {
    let c = DrillCycle {
        kind: CycleKind::Peck {
            peck: 3.0,
            clearance: 0.254,
        },
        at: DVec2::new(10.0, 10.0),
        clear_z: 10.0,
        retract_z: 2.0,
        bottom_z: -8.0,
        end_z: 10.0,
        feed: 100.0,
    };
    let tp = program(vec![rapid(10.0, 10.0, 10.0), Move::Cycle(c)]);
    let stock = block(20.0, 20.0, -15.0);
    let drill = Cutter::drill(5.0, 118.0);
    let sim = simulate(&tp, drill, &stock, 0.05);
    let r: f64 = 2.5;
    let cone = r / 59f64.to_radians().tan();
    let expect = PI * r * r * (8.0 - cone) + PI * r * r * cone / 3.0;
    let removed = sim.removed_volume();
    assert!(
        (removed - expect).abs() / expect < 0.01,
        "{removed} vs {expect}"
    );
    assert!(
        sim.events().is_empty(),
        "a drill may plunge: {:?}",
        sim.events()
    );
}

#[test]
fn arc_pocket_volume_with_helical_entry() {
    let c = p(25.0, 25.0, 0.0);
    let arc = |x: f64, z: f64, turns: u32| Move::Arc {
        to: p(x, 25.0, z),
        center: c,
        plane: Plane::XY,
        dir: ArcDir::Ccw,
        extra_turns: turns,
        feed: 400.0,
    };
    let tp = program(vec![
        rapid(28.0, 25.0, 2.0),
        lin(28.0, 25.0, 0.0),
        arc(28.0, -3.0, 1), // two helical turns down to -3
        arc(28.0, -3.0, 0), // a level circle at the bottom
        lin(31.0, 25.0, -3.0),
        arc(31.0, -3.0, 0),
        rapid(31.0, 25.0, 5.0),
    ]);
    let stock = block(50.0, 50.0, -10.0);
    let res = 0.1;
    let sim = simulate(&tp, Cutter::flat(6.0), &stock, res);
    let expect = PI * 81.0 * 3.0;
    let removed = sim.removed_volume();
    let bound = 2.0 * PI * 9.0 * res * 0.5 * 3.0;
    assert!((removed - expect).abs() < bound, "{removed} vs {expect}");
    assert!(sim.events().is_empty(), "{:?}", sim.events());
    // The true arc, not chords: the wall sits at radius 9 all round.
    let g = sim.grid();
    for deg in [10.0f64, 55.0, 130.0, 200.0, 290.0] {
        for (rad, cut) in [(8.8, true), (9.2, false)] {
            let q = DVec2::new(25.0, 25.0) + DVec2::from_angle(deg.to_radians()) * rad;
            let i = ((q.x - g.origin.x) / res) as usize;
            let j = ((q.y - g.origin.y) / res) as usize;
            let top = sim.stock().top(i, j).unwrap();
            assert_eq!(top < -2.9, cut, "at {deg}° r {rad}: {top}");
        }
    }
}

#[test]
fn rapid_through_stock_is_flagged_at_its_line() {
    let tp = program(vec![
        rapid(-5.0, 10.0, 5.0),
        rapid(-5.0, 10.0, -1.0),
        rapid(45.0, 10.0, -1.0), // line 30: through the block
        rapid(45.0, 10.0, 5.0),
    ]);
    let stock = block(40.0, 20.0, -5.0);
    let sim = simulate(&tp, Cutter::flat(4.0), &stock, 0.2);
    let ev = sim.events();
    let rc: Vec<_> = ev
        .iter()
        .filter(|e| e.kind == EventKind::RapidCollision)
        .collect();
    assert_eq!(rc.len(), 1, "{ev:?}");
    assert_eq!(rc[0].at.line, Some(30));
    let expect = 40.0 * 4.0 * 1.0;
    assert!((rc[0].volume_mm3 - expect).abs() / expect < 0.05);
}

#[test]
fn plunge_shank_and_holder_contact_are_reported() {
    let mut flat = Cutter::flat(6.0);
    flat.flute_length = 5.0;
    flat.stick_out = 20.0;
    flat.holder = Some((30.0, 40.0));
    let tp = program(vec![
        rapid(20.0, 20.0, 5.0),
        lin(20.0, 20.0, -8.0), // line 20: a straight plunge, 3 mm over the flutes
        lin(40.0, 20.0, -8.0), // line 30: shank rubbing along the slot
        lin(40.0, 20.0, -25.0), // line 40: holder into the top
        rapid(40.0, 20.0, 50.0),
    ]);
    let stock = block(60.0, 40.0, -30.0);
    let sim = simulate(&tp, flat, &stock, 0.2);
    let ev = sim.events();
    let lines = |k: EventKind| -> Vec<u32> {
        ev.iter()
            .filter(|e| e.kind == k)
            .filter_map(|e| e.at.line)
            .collect()
    };
    assert_eq!(lines(EventKind::Plunge), vec![20, 40]);
    assert!(lines(EventKind::ShankContact).contains(&30), "{ev:?}");
    assert_eq!(lines(EventKind::HolderContact), vec![40]);
}

/// A 60 × 40 × 10 block with a 20 × 20 × 5 pocket, as a union of boxes.
fn pocket_part() -> Mesh {
    let mut m = box_mesh(p(0.0, 0.0, -10.0), p(60.0, 40.0, -5.0));
    for (a, b) in [
        (p(0.0, 0.0, -5.0), p(20.0, 40.0, 0.0)),
        (p(40.0, 0.0, -5.0), p(60.0, 40.0, 0.0)),
        (p(20.0, 0.0, -5.0), p(40.0, 10.0, 0.0)),
        (p(20.0, 30.0, -5.0), p(40.0, 40.0, 0.0)),
    ] {
        m.append(&box_mesh(a, b));
    }
    m
}

fn pocket_program(deep_pass: Option<usize>) -> Toolpath {
    let mut moves = vec![rapid(23.0, 13.0, 5.0), lin(23.0, 13.0, 0.0)];
    // Ramp in along the first pass.
    moves.push(lin(37.0, 13.0, -5.0));
    moves.push(lin(23.0, 13.0, -5.0));
    for k in 0..8 {
        let y = 13.0 + 2.0 * k as f64;
        let z = if Some(k) == deep_pass { -5.5 } else { -5.0 };
        moves.push(lin(23.0, y, -5.0));
        moves.push(lin(23.0, y, z));
        moves.push(lin(37.0, y, z));
        moves.push(lin(37.0, y, -5.0));
        moves.push(lin(23.0, y, -5.0));
    }
    // A contour along the walls takes the cusps between passes.
    for (x, y) in [
        (23.0, 13.0),
        (37.0, 13.0),
        (37.0, 27.0),
        (23.0, 27.0),
        (23.0, 13.0),
    ] {
        moves.push(lin(x, y, -5.0));
    }
    moves.push(rapid(23.0, 13.0, 5.0));
    program(moves)
}

#[test]
fn pocket_cut_half_a_millimetre_too_deep_is_a_gouge_at_its_line() {
    let stock = block(60.0, 40.0, -10.0);
    let part = pocket_part();
    let good = simulate(&pocket_program(None), Cutter::flat(6.0), &stock, 0.1);
    let v = verify(&good, &part, &VerifyConfig::default());
    assert_eq!(v.gouge_count, 0, "{:?}", v.gouges);
    // A round tool leaves the four square corners of the pocket, 5 mm tall and, measured
    // from the walls, 3 − 3/√2 = 0.879 mm thick where the R3 arc is farthest from both;
    // the nearest cell centre outside the arc on the diagonal is 0.85 mm from each wall.
    assert_eq!(v.leftover_count, 4, "{:?}", v.leftovers);
    assert!(
        (v.max_leftover_mm - 0.85).abs() < 1e-3,
        "{}",
        v.max_leftover_mm
    );
    assert!(v
        .leftovers
        .iter()
        .all(|l| (l.vertical_mm - 5.0).abs() < 1e-3));

    let tp = pocket_program(Some(3));
    let bad = simulate(&tp, Cutter::flat(6.0), &stock, 0.1);
    let v = verify(&bad, &part, &VerifyConfig::default());
    assert_eq!(v.gouge_count, 1, "{:?}", v.gouges);
    let g = &v.gouges[0];
    assert!((g.depth_mm - 0.5).abs() < 0.02, "{g:?}");
    assert!((g.position[2] + 5.5).abs() < 1e-3, "{g:?}");
    // Pass 3 runs at y = 19 from x = 23 to 37: the gouge lies under it.
    assert!((g.position[1] - 19.0).abs() <= 3.0 && (20.0..=40.0).contains(&g.position[0]));
    // Its moves are the 2nd and 3rd of pass 3 (moves 20 and 21): lines 210 and 220.
    let line = g.cause.and_then(|c| c.line);
    assert!(matches!(line, Some(210) | Some(220)), "{line:?}");
    let area = 14.0 * 6.0 + PI * 9.0;
    assert!((g.area_mm2 - area).abs() / area < 0.1, "{}", g.area_mm2);
}

#[test]
fn parallel_runs_are_deterministic_and_playback_rewinds() {
    let tp = pocket_program(Some(2));
    let stock = block(60.0, 40.0, -10.0);
    let tools = SimTools::one(Cutter::ball(6.0));
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| simulate(&tp, Cutter::ball(6.0), &stock, 0.2));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| simulate(&tp, Cutter::ball(6.0), &stock, 0.2));
    assert_eq!(one.stock().heights(), two.stock().heights());
    assert_eq!(one.records(), two.records());
    // The engagement certificate is a sum over tiles of whole point counts.
    assert!(one.engagement().is_some());
    assert_eq!(one.engagement(), two.engagement());

    let mut c = cfg(0.2);
    c.checkpoint_every = 7;
    let mut play = Simulation::new(&tp, &tools, &stock, &c).unwrap();
    let pr = Progress::none();
    play.run_to(20, &pr).unwrap();
    assert_eq!(play.position(), 20);
    let mut fresh = Simulation::new(&tp, &tools, &stock, &cfg(0.2)).unwrap();
    fresh.run_to(20, &pr).unwrap();
    let at20 = fresh.stock().heights();
    assert_eq!(play.stock().heights(), at20);
    play.run(&pr).unwrap();
    assert_eq!(play.stock().heights(), one.stock().heights());
    play.run_to(20, &pr).unwrap(); // back
    assert_eq!(play.stock().heights(), at20);
    assert_eq!(&play.records()[..20], &fresh.records()[..20]);
    // A jump forward past checkpoints starts from the last one before the target and
    // gives the stock of a straight run.
    let later = play.moves().len() * 2 / 3;
    play.run_to(later, &pr).unwrap();
    fresh.run_to(later, &pr).unwrap();
    assert_eq!(play.stock().heights(), fresh.stock().heights());
    assert_eq!(play.records(), fresh.records());
}

#[test]
fn memory_budget_refuses_or_coarsens() {
    let tp = pocket_program(None);
    let stock = block(60.0, 40.0, -10.0);
    let tools = SimTools::one(Cutter::flat(6.0));
    let mut c = cfg(0.01); // 24 M cells
    c.memory_budget = 16 << 20;
    c.coarsen = false;
    let e = Simulation::new(&tp, &tools, &stock, &c).unwrap_err();
    assert!(e.to_string().contains("budget"), "{e}");
    c.coarsen = true;
    let sim = Simulation::new(&tp, &tools, &stock, &c).unwrap();
    assert!(sim.plan.resolution > 0.01);
    assert!(sim.plan.bytes <= c.memory_budget);
    assert!(sim.plan.message.as_deref().unwrap().contains("coarsened"));
    let used = sim.memory_bytes() as f64;
    assert!(
        (used - sim.plan.bytes as f64).abs() / used < 0.1,
        "{used} vs {}",
        sim.plan.bytes
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let stock = block(10.0, 10.0, -5.0);
    let tp = program(vec![rapid(1.0, 1.0, f64::NAN)]);
    assert!(Simulation::new(&tp, &SimTools::one(Cutter::flat(2.0)), &stock, &cfg(0.5)).is_err());
    let tp = program(vec![rapid(1.0, 1.0, 1.0)]);
    let e = Simulation::new(&tp, &SimTools::default(), &stock, &cfg(0.5)).unwrap_err();
    assert!(e.to_string().contains("tool"), "{e}");
    let tp = program(vec![Move::ToolChange { number: 7 }, rapid(1.0, 1.0, 1.0)]);
    let e = Simulation::new(&tp, &SimTools::default(), &stock, &cfg(0.5)).unwrap_err();
    assert!(e.to_string().contains("T7"), "{e}");
    let mut c = cfg(0.5);
    c.resolution = -1.0;
    assert!(Simulation::new(&tp, &SimTools::one(Cutter::flat(2.0)), &stock, &c).is_err());
}

#[test]
fn stock_mesh_is_closed_and_holds_the_remaining_volume() {
    let tp = pocket_program(None);
    let stock = block(60.0, 40.0, -10.0);
    let sim = simulate(&tp, Cutter::flat(6.0), &stock, 0.25);
    let m = swarf::sim::output::stock_mesh(&sim);
    let rep = swarf::geom::validate::report(&m);
    assert!(rep.watertight && rep.non_manifold_edges == 0 && rep.inconsistent_edges == 0);
    let json = serde_json::to_value(&rep).unwrap();
    let v = m.volume();
    let expect = sim.stock().volume();
    assert!(
        (v - expect).abs() / expect < 0.01,
        "{v} vs {expect}: {json}"
    );
    let mut bytes = Vec::new();
    swarf::geom::stl::write_binary(&m, &mut bytes).unwrap();
    let back = swarf::geom::stl::parse_binary(&bytes, 1e-6).unwrap();
    assert_eq!(back.triangles.len(), m.triangles.len());
}

#[test]
fn pictures_show_gouges_in_red() {
    let stock = block(60.0, 40.0, -10.0);
    let bad = simulate(&pocket_program(Some(3)), Cutter::flat(6.0), &stock, 0.2);
    let v = verify(&bad, &pocket_part(), &VerifyConfig::default());
    let img = swarf::sim::render::render(bad.stock(), Some(&v), 200);
    assert_eq!((img.width, img.height), (400, 200));
    let red = img
        .pixels
        .chunks(3)
        .filter(|c| c[0] > 150 && c[1] < 80 && c[2] < 80)
        .count();
    assert!(red > 100, "{red} red pixels");
    // The top view's centre column at y = 19 mm is red; the untouched corner is grey.
    let dir = std::env::temp_dir().join("swarf-sim-test.png");
    img.write_png(&dir).unwrap();
    let data = std::fs::read(&dir).unwrap();
    assert_eq!(&data[1..4], b"PNG");
    let _ = std::fs::remove_file(&dir);
}

#[test]
fn swarf_sim_reads_gcode_and_writes_report_picture_and_stl() {
    let dir = std::env::temp_dir().join(format!("swarf-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let nc = dir.join("slot.nc");
    // A slot, then a rapid through the stock on line 9.
    std::fs::write(
        &nc,
        "G21 G90 G17\nG0 Z5\nG0 X10 Y10\nG1 Z-1 F200\nG1 X30 F600\nG0 Z5\nG0 X-5 Y15\nG0 Z-0.5\nG0 X45 Y15\nG0 Z5\nM30\n",
    )
    .unwrap();
    let report = dir.join("r.json");
    let png = dir.join("s.png");
    let stl = dir.join("s.stl");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_swarf"))
        .args(["sim", nc.to_str().unwrap(), "--machine", "grbl-3018"])
        .args([
            "--stock",
            "0,0,-5,40,20,0",
            "--tool",
            "ball:4",
            "--resolution",
            "0.2",
        ])
        .args([
            "--report",
            report.to_str().unwrap(),
            "--png",
            png.to_str().unwrap(),
        ])
        .args(["--stl", stl.to_str().unwrap(), "--png-size", "100"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("line 9: rapid into material"), "{stdout}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    for key in [
        "removed_volume_mm3",
        "gouges",
        "rapid_collisions",
        "time_s",
        "naive_time_s",
        "resolution_mm",
        "memory_bytes",
    ] {
        assert!(!r[key].is_null(), "{key} missing: {r}");
    }
    assert_eq!(r["rapid_collisions"].as_array().unwrap().len(), 1);
    assert_eq!(r["rapid_collisions"][0]["line"], 9);
    assert!(r["time_s"].as_f64().unwrap() > 0.0 && r["naive_time_s"].as_f64().unwrap() > 0.0);
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    assert!(std::fs::metadata(&stl).unwrap().len() > 84);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The golden program: a wavy 3 mm ball raster of 0.1 mm moves (collinear in XY, curved
/// in Z), a diagonal run of exactly collinear micro-moves, then a 2 mm flat end mill's
/// steep micro-move descent, an XY arc and a helix, on a 10 × 10 × 4 mm block.
fn golden_program() -> (Toolpath, SimTools) {
    let mut moves = vec![Move::ToolChange { number: 1 }, rapid(0.0, 0.0, 2.0)];
    let wave = |x: f64, y: f64| -1.0 + 0.6 * (0.9 * x).sin() * (0.7 * y).cos();
    for row in 0..26 {
        let y = row as f64 * 0.4;
        for k in 0..=100 {
            let i = if row % 2 == 0 { k } else { 100 - k };
            let x = i as f64 * 0.1;
            moves.push(lin(x, y, wave(x, y)));
        }
    }
    moves.push(rapid(1.0, 1.0, 2.0));
    moves.push(lin(1.0, 1.0, -2.0));
    for k in 1..=80 {
        let t = k as f64 / 80.0;
        moves.push(lin(1.0 + 8.0 * t, 1.0 + 7.0 * t, -2.0 - 0.5 * t));
    }
    moves.push(rapid(9.0, 8.0, 2.0));
    moves.push(Move::ToolChange { number: 2 });
    moves.push(rapid(2.0, 8.0, 2.0));
    for k in 1..=30 {
        moves.push(lin(2.0 + 0.01 * k as f64, 8.0, -0.1 * k as f64));
    }
    moves.push(Move::Arc {
        to: p(5.3, 5.0, -3.0),
        center: p(2.3, 5.0, -3.0),
        plane: Plane::XY,
        dir: ArcDir::Cw,
        extra_turns: 0,
        feed: 600.0,
    });
    moves.push(Move::Arc {
        to: p(5.3, 5.0, -3.5),
        center: p(5.0, 5.0, -3.5),
        plane: Plane::XY,
        dir: ArcDir::Ccw,
        extra_turns: 1,
        feed: 600.0,
    });
    moves.push(rapid(5.3, 5.0, 2.0));
    let tools = SimTools {
        default: None,
        numbered: vec![(1, Cutter::ball(3.0)), (2, Cutter::flat(2.0))],
    };
    (program(moves), tools)
}

/// Every `GOLDEN_STEP`th cell's top height in each direction (and the removed volume) is
/// kept in `tests/data/sim_golden.txt`, computed by the simulator before long programs
/// were made cheaper.
const GOLDEN_STEP: usize = 4;

fn golden_samples(sim: &Simulation) -> Vec<f64> {
    let g = sim.grid();
    let mut out = vec![sim.removed_volume()];
    for j in (0..g.ny).step_by(GOLDEN_STEP) {
        for i in (0..g.nx).step_by(GOLDEN_STEP) {
            out.push(sim.stock().top(i, j).unwrap_or(f64::NAN));
        }
    }
    out
}

fn golden_run() -> Simulation {
    let (tp, tools) = golden_program();
    let mut sim = Simulation::new(&tp, &tools, &block(10.0, 10.0, -4.0), &cfg(0.1)).unwrap();
    sim.run(&Progress::none()).unwrap();
    sim
}

/// Regenerates the golden file: `cargo test --no-default-features --test sim
/// write_golden -- --ignored` (only when a change of results is intended).
#[test]
#[ignore]
fn write_golden() {
    let text: Vec<String> = golden_samples(&golden_run())
        .iter()
        .map(|v| format!("{v:.5}"))
        .collect();
    std::fs::write(
        concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/sim_golden.txt"),
        text.join("\n") + "\n",
    )
    .unwrap();
}

#[test]
fn golden_program_cuts_the_stock_it_cut_before() {
    let want: Vec<f64> = include_str!("data/sim_golden.txt")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let sim = golden_run();
    // The raster's micro-moves are coalesced where its wave allows.
    assert!(
        sim.sweep_count() * 3 < sim.move_count() * 2,
        "{} sweeps for {} moves",
        sim.sweep_count(),
        sim.move_count()
    );
    let got = golden_samples(&sim);
    assert_eq!(got.len(), want.len());
    let removed = (got[0], want[0]);
    // Coalesced micro-moves may move each column's cut by the coalescing tolerance
    // (resolution / 20 = 0.005 mm) over the 100 mm² block.
    assert!((removed.0 - removed.1).abs() < 0.005 * 100.0, "{removed:?}");
    let mut worst = 0.0f64;
    for (k, (g, w)) in got[1..].iter().zip(&want[1..]).enumerate() {
        assert_eq!(g.is_nan(), w.is_nan(), "sample {k}");
        if !w.is_nan() {
            worst = worst.max((g - w).abs());
        }
    }
    assert!(worst <= 0.0051, "a sampled height moved by {worst} mm");
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// The golden program fed move by move to a streamed simulation, as `swarf sim` feeds it.
fn golden_streamed(c: &SimConfig) -> Simulation {
    let (tp, tools) = golden_program();
    let mut sim = Simulation::streaming(&tools, &block(10.0, 10.0, -4.0), c).unwrap();
    let pr = Progress::none();
    for st in tp.walk(c.start) {
        let line = tp.sections[st.section].source_lines.get(st.index).copied();
        sim.feed(st.mv, st.from, line, &pr).unwrap();
    }
    sim.finish(&pr).unwrap();
    sim
}

#[test]
fn results_are_the_same_for_one_two_and_four_threads() {
    let runs: Vec<Simulation> = [1, 2, 4]
        .into_iter()
        .map(|n| in_pool(n, golden_run))
        .collect();
    for r in &runs[1..] {
        assert_eq!(r.stock().heights(), runs[0].stock().heights());
        assert_eq!(r.records(), runs[0].records());
        assert_eq!(r.removed_volume(), runs[0].removed_volume());
    }
    let streamed: Vec<Simulation> = [1, 2, 4]
        .into_iter()
        .map(|n| in_pool(n, || golden_streamed(&cfg(0.1))))
        .collect();
    for s in &streamed {
        assert_eq!(s.stock().heights(), runs[0].stock().heights());
        assert_eq!(s.removed_volume(), streamed[0].removed_volume());
        assert_eq!(s.events(), streamed[0].events());
    }
}

#[test]
fn a_streamed_program_cuts_what_the_program_in_memory_cuts() {
    let whole = golden_run();
    // Small batches: the program is cut in about 40 of them.
    let mut c = cfg(0.1);
    c.stream_batch = 70;
    let streamed = golden_streamed(&c);
    assert_eq!(streamed.stock().heights(), whole.stock().heights());
    assert_eq!(streamed.move_count(), whole.move_count());
    assert_eq!(streamed.sweep_count(), whole.sweep_count());
    let (a, b) = (streamed.removed_volume(), whole.removed_volume());
    assert!((a - b).abs() < 1e-9 * b, "{a} vs {b}");
    // The flat end mill's steep micro-move descent is a plunge on the same lines.
    let lines = |s: &Simulation| -> Vec<(EventKind, Option<u32>)> {
        s.events().iter().map(|e| (e.kind, e.at.line)).collect()
    };
    assert!(lines(&whole).iter().any(|e| e.0 == EventKind::Plunge));
    assert_eq!(lines(&streamed), lines(&whole));
    // A streamed simulation cannot play back.
    let mut s = streamed;
    assert!(s.run_to(3, &Progress::none()).is_err());
}

#[test]
fn coalescing_merges_collinear_micro_moves_and_keeps_the_cut() {
    // 1000 moves of 0.01 mm along one straight diagonal line are one sweep; the same
    // cut with coalescing off leaves the same stock (the chords are the moves' line).
    let mut moves = vec![rapid(2.0, 2.0, 1.0), lin(2.0, 2.0, -1.0)];
    for k in 1..=1000 {
        let t = k as f64 / 1000.0;
        moves.push(lin(2.0 + 6.0 * t, 2.0 + 4.0 * t, -1.0 - t));
    }
    let tp = program(moves);
    let stock = block(10.0, 10.0, -4.0);
    let tools = SimTools::one(Cutter::ball(2.0));
    let run = |tol: Option<f64>| {
        let mut c = cfg(0.1);
        c.coalesce_tolerance = tol;
        let mut sim = Simulation::new(&tp, &tools, &stock, &c).unwrap();
        sim.run(&Progress::none()).unwrap();
        sim
    };
    let merged = run(None);
    let apart = run(Some(0.0));
    assert_eq!(apart.sweep_count(), 1002);
    assert!(
        merged.sweep_count() <= 2 + 1000usize.div_ceil(64),
        "{}",
        merged.sweep_count()
    );
    let worst = merged
        .stock()
        .heights()
        .iter()
        .zip(apart.stock().heights())
        .map(|(a, b)| (a.unwrap_or(9.0) - b.unwrap_or(9.0)).abs())
        .fold(0.0f32, f32::max);
    // Apart, each sweep leaves what is under the removal threshold (1e-4 mm).
    assert!(worst < 1.5e-4, "{worst}");
    // The run's removal is recorded on its first move.
    let first = merged.sweeps()[2].mv as usize;
    assert!(merged.records()[first].removed_mm3 > 0.0);
    assert_eq!(merged.records()[first + 1].removed_mm3, 0.0);
}

#[test]
fn a_bend_beyond_the_tolerance_is_not_coalesced() {
    // Two straight halves meeting at a kink 0.5 mm deep (far over resolution / 20 =
    // 0.025 mm at 0.5 mm): two sweeps, and each half's micro-moves merge.
    let mut moves = vec![rapid(0.0, 5.0, 0.0)];
    for k in 1..=20 {
        let x = k as f64 * 0.25;
        let z = -0.2 * (if k <= 10 { x } else { 5.0 - x });
        moves.push(lin(x, 5.0, z));
    }
    let tp = program(moves);
    let mut sim = Simulation::new(
        &tp,
        &SimTools::one(Cutter::ball(2.0)),
        &block(10.0, 10.0, -4.0),
        &cfg(0.5),
    )
    .unwrap();
    sim.run(&Progress::none()).unwrap();
    let lines: Vec<(u32, u32)> = sim.sweeps().iter().map(|s| (s.mv, s.last_mv)).collect();
    assert_eq!(lines, vec![(0, 0), (1, 10), (11, 20)]);
}

#[test]
fn streamed_memory_does_not_grow_with_the_program() {
    // 4 and 16 batches' worth of short moves over a coarse stock: the simulation holds
    // the same after both.
    let tools = SimTools::one(Cutter::flat(1.0));
    let stock = block(20.0, 20.0, -2.0);
    let mut c = cfg(0.5);
    c.with_verification = true;
    c.stream_batch = 1024;
    let held = |moves: usize| {
        let mut sim = Simulation::streaming(&tools, &stock, &c).unwrap();
        let pr = Progress::none();
        let mut from = p(0.0, 0.0, 10.0);
        for k in 0..moves {
            let t = k as f64 * 0.37;
            let to = p(10.0 + 8.0 * t.cos(), 10.0 + 8.0 * (1.3 * t).sin(), -0.5);
            sim.feed(
                &Move::Linear { to, feed: 600.0 },
                from,
                Some(k as u32 + 1),
                &pr,
            )
            .unwrap();
            from = to;
        }
        sim.finish(&pr).unwrap();
        assert_eq!(sim.move_count(), moves);
        sim.memory_bytes()
    };
    let batch = c.stream_batch;
    let (small, large) = (held(4 * batch), held(16 * batch));
    assert!(
        large <= small + small / 10,
        "{small} bytes after {} moves, {large} after {}",
        4 * batch,
        16 * batch
    );
}

#[test]
fn the_streamed_reading_gives_the_canon_of_the_whole_reading() {
    use swarf::gcode::{interpret, interpret_reader, Diagnostic, Dialect, Options};
    /// Each move with its line and start, and the number of diagnostics.
    struct Collect(Vec<(u32, DVec3, Move)>, usize);
    impl swarf::gcode::ngc::Sink for Collect {
        fn block(&mut self, line: u32, from: DVec3, moves: &[Move]) {
            let mut p = from;
            for m in moves {
                self.0.push((line, p, m.clone()));
                if let Some(t) = m.target() {
                    p = t;
                }
            }
        }
        fn diagnostic(&mut self, _: Diagnostic) {
            self.1 += 1;
        }
    }
    let text = "G21 G90\nG0 X1 Y1 Z5\nG1 Z-1 F300\nG2 X5 Y1 I2 J0\nG1 X5 Y8 Q3\n\
                #1=2\nG1 X[#1*3] Y2\nM6 T2\nG1 X0 Y0\nM30\n";
    for dialect in [Dialect::Generic, Dialect::LinuxCnc] {
        let opts = Options::new(dialect);
        let whole = interpret(text, &opts).unwrap();
        let mut got = Collect(Vec::new(), 0);
        let lines = interpret_reader(text.as_bytes(), &opts, &mut got).unwrap();
        assert_eq!(lines, whole.lines, "{dialect:?}");
        assert_eq!(got.1, whole.diagnostics.len(), "{dialect:?}");
        let walk = whole.toolpath.walk(Some(opts.start));
        assert_eq!(got.0.len(), walk.len(), "{dialect:?}");
        for ((line, from, m), st) in got.0.iter().zip(&walk) {
            let want = whole.toolpath.sections[st.section].source_lines[st.index];
            assert_eq!((*line, *from, m), (want, st.from, st.mv), "{dialect:?}");
        }
    }
}

#[test]
fn the_time_planned_move_by_move_is_the_time_planned_for_the_program() {
    use swarf::sim::{planner, Estimator, PlannerConfig};
    let (tp, _) = golden_program();
    let machine = swarf::machine::Machine::load("grbl-3018").unwrap();
    let cfg = PlannerConfig::from_machine(&machine);
    let start = p(0.0, 0.0, 10.0);
    let whole = planner::estimate_with(&tp, &cfg, Some(start));
    let mut e = Estimator::new(&cfg, start);
    for m in tp.moves() {
        e.push(m);
    }
    let streamed = e.finish();
    assert_eq!(streamed.blocks, whole.blocks);
    assert_eq!(streamed.tool_changes, whole.tool_changes);
    assert!(
        (streamed.time_s - whole.time_s).abs() < 1e-9,
        "{streamed:?} vs {whole:?}"
    );
    assert!((streamed.naive_time_s - whole.naive_time_s).abs() < 1e-9);
    // One section before the second tool change and one after it, as the interpreter
    // splits a program.
    assert_eq!(streamed.section_time_s.len(), 2);
    let total: f64 = streamed.section_time_s.iter().sum();
    assert!(
        (total - whole.time_s).abs() < 1e-6,
        "{total} vs {}",
        whole.time_s
    );
}
