//! Adaptive clearing and the simulator's engagement certificate.
//!
//! The measure (`sim::engagement`): the angle of the front half of the cutter's circle
//! (full radius, at the cutter's bottom edge) that meets stock, as the stock is just
//! before the move. Known answers: a full-width slot meets 180°; a straight cut beside
//! a cleared area at step-over s meets acos(1 − s/R) (the usual radial engagement
//! formula, e.g. Sandvik's "ae/Dc" relation θ = acos(1 − 2 ae/Dc)); air meets 0°.
//!
//! The example "60° at 10 % step-over of a 6 mm tool" does not fit that formula:
//! 10 % of 6 mm is s = 0.6 mm at R = 3, θ = acos(0.8) = 36.87°, and 60° is
//! s = R (1 − cos 60°) = 1.5 mm (25 %). Both are tested.

use glam::{DVec2, DVec3};
use swarf::cam::{strategy, CamContext, Heights, OperationOutput, Tolerances};
use swarf::geom::extrude::{stack, Layer};
use swarf::geom::region::{Contour, Region};
use swarf::geom::{Aabb3, Stock};
use swarf::progress::Progress;
use swarf::sim::engagement::{certificates, Certificate};
use swarf::sim::verify::{verify, VerifyConfig};
use swarf::sim::{SimConfig, SimTools, Simulation};
use swarf::tool::{Cutter, Tool, ToolSpec};
use swarf::toolpath::{Move, Section, Toolpath};

const R: f64 = 3.0;

fn block(x0: f64, y0: f64, x1: f64, y1: f64) -> Stock {
    Stock::Box(Aabb3::new(
        DVec3::new(x0, y0, -6.0),
        DVec3::new(x1, y1, 0.0),
    ))
}

fn simulate(
    sections: Vec<Section>,
    stock: &Stock,
    res: f64,
    limits: Vec<Option<f64>>,
) -> Simulation {
    let tp = Toolpath {
        name: "test".into(),
        sections,
    };
    let cfg = SimConfig {
        resolution: res,
        start: Some(DVec3::new(0.0, 0.0, 20.0)),
        engagement_limits_deg: limits,
        ..Default::default()
    };
    let mut sim = Simulation::new(&tp, &SimTools::one(Cutter::flat(2.0 * R)), stock, &cfg).unwrap();
    sim.run(&Progress::none()).unwrap();
    sim
}

fn section(moves: Vec<Move>) -> Section {
    let mut s = Section::new("moves");
    s.moves = moves;
    s
}

fn lin(x: f64, y: f64, z: f64) -> Move {
    Move::Linear {
        to: DVec3::new(x, y, z),
        feed: 600.0,
    }
}

fn rapid(x: f64, y: f64, z: f64) -> Move {
    Move::Rapid {
        to: DVec3::new(x, y, z),
    }
}

/// Engagement of each move of a one-section program.
fn engagement_of(moves: Vec<Move>, stock: &Stock, res: f64) -> Vec<f64> {
    let sim = simulate(vec![section(moves)], stock, res, Vec::new());
    sim.engagement()
        .unwrap()
        .iter()
        .map(|e| e.engagement_deg)
        .collect()
}

/// A pass along X at `y` from outside the stock through it, at depth 1.
fn pass_along_x(y: f64) -> Vec<Move> {
    vec![
        rapid(-6.0, y, 5.0),
        rapid(-6.0, y, -1.0),
        lin(36.0, y, -1.0),
        rapid(36.0, y, 5.0),
    ]
}

#[test]
fn a_full_width_slot_meets_180_degrees() {
    let e = engagement_of(pass_along_x(10.0), &block(0.0, 0.0, 30.0, 20.0), 0.1);
    assert!((e[2] - 180.0).abs() < 1e-9, "{e:?}");
    // Rapids are not measured.
    assert_eq!(e[0], 0.0);
}

#[test]
fn a_straight_cut_at_stepover_s_meets_acos_of_one_minus_s_over_r() {
    for s in [0.6, 1.5, 2.4] {
        let mut moves = pass_along_x(5.0);
        moves.extend(pass_along_x(5.0 + s));
        let e = engagement_of(moves, &block(0.0, 0.0, 30.0, 20.0), 0.05);
        let expect = (1.0 - s / R).acos().to_degrees();
        assert!(
            (e[6] - expect).abs() <= 2.0,
            "s = {s}: {} against {expect}",
            e[6]
        );
    }
}

#[test]
fn air_and_cleared_material_meet_nothing_and_a_plunge_meets_the_whole_circle() {
    let mut moves = pass_along_x(10.0);
    // The same pass again: all cleared.
    moves.extend(pass_along_x(10.0));
    // Above the stock.
    moves.push(lin(30.0, 10.0, 2.0));
    // Straight down into solid stock.
    moves.push(rapid(20.0, 4.0, 0.5));
    moves.push(lin(20.0, 4.0, -1.0));
    let e = engagement_of(moves, &block(0.0, 0.0, 30.0, 20.0), 0.1);
    assert_eq!(e[6], 0.0, "{e:?}");
    assert_eq!(e[8], 0.0, "{e:?}");
    assert!((e[10] - 360.0).abs() < 1e-9, "{e:?}");
}

// ------------------------------------------------------------------ strategies

fn tool() -> Tool {
    let spec: ToolSpec = toml::from_str(
        "number = 1\nkind = \"flat\"\ndiameter = 6.0\nflute_length = 20.0\nstepover = 2.4\nstepdown = 2.0",
    )
    .unwrap();
    spec.build().unwrap()
}

fn run(kind: &str, stock: &Stock, params: &str) -> OperationOutput {
    let tool = tool();
    let progress = Progress::none();
    let ctx = CamContext {
        model: None,
        drawing: None,
        stock,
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
    strategy(kind).unwrap()(&ctx, &table).unwrap()
}

/// The helix entries: centres and radii of the arcs the linker bores at the plunge feed.
fn helices(moves: &[Move]) -> Vec<(DVec2, f64)> {
    let mut out = Vec::new();
    let mut from = DVec3::ZERO;
    for m in moves {
        if let Move::Arc {
            to, center, feed, ..
        } = m
        {
            if *feed == 300.0 && to.z < from.z {
                out.push((center.truncate(), to.truncate().distance(center.truncate())));
            }
        }
        if let Some(t) = m.target() {
            from = t;
        }
    }
    out
}

/// The certificate of an operation's section, with the moves of its helix entries (both
/// ends on a helix circle) set apart.
fn certify(out: &OperationOutput, stock: &Stock, res: f64, limit: f64) -> (Certificate, f64) {
    certify_where(out, stock, res, limit, |_| true)
}

/// [`certify`], the largest engagement taken over the moves outside the helix entries
/// that start and end where `keep` says.
fn certify_where(
    out: &OperationOutput,
    stock: &Stock,
    res: f64,
    limit: f64,
    keep: impl Fn(DVec3) -> bool,
) -> (Certificate, f64) {
    let sim = simulate(vec![out.section.clone()], stock, res, vec![Some(limit)]);
    let cert = certificates(&sim, &[Some(limit)]).remove(0);
    let entries = helices(&out.section.moves);
    let on_entry = |p: DVec3| {
        entries
            .iter()
            .any(|(c, r)| (p.truncate().distance(*c) - r).abs() < 1e-6)
    };
    let per = sim.engagement().unwrap();
    let mut outside_entry: f64 = 0.0;
    for (k, m) in out.section.moves.iter().enumerate() {
        let from = DVec3::from_array(sim.moves()[k].from);
        let to = m.target().unwrap_or(from);
        if !(on_entry(from) && on_entry(to)) && keep(from) && keep(to) {
            outside_entry = outside_entry.max(per[k].engagement_deg);
        }
    }
    (cert, outside_entry)
}

const SQUARE: &str = "region = { rectangle = [0.0, 0.0, 24.0, 24.0] }\ndepth = 1.0\n";

#[test]
fn adaptive_clearing_of_a_square_pocket_holds_60_degrees() {
    let stock = block(-2.0, -2.0, 26.0, 26.0);
    let out = run(
        "adaptive",
        &stock,
        &format!("{SQUARE}max_engagement_deg = 60.0"),
    );
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let (cert, outside) = certify(&out, &stock, 0.05, 60.0);
    eprintln!("60°: {outside}° outside the entry, {cert:?}");
    assert!(outside <= 62.0, "{outside}° outside the entry: {cert:?}");
}

/// What holds today: the contour pocket's entry reads a full-width slot (180°), adaptive
/// clearing of the same part stays below that outside its helix, over half of its moves lie within
/// the limit and 85 % within 10° of it.
#[test]
fn adaptive_clearing_of_a_square_pocket_stays_below_the_contour_pockets_slot() {
    let stock = block(-2.0, -2.0, 26.0, 26.0);
    let out = run(
        "adaptive",
        &stock,
        &format!("{SQUARE}max_engagement_deg = 60.0"),
    );
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let (cert, outside) = certify(&out, &stock, 0.05, 60.0);
    let measured: usize = cert.histogram_10deg.iter().sum();
    let within = |bins: usize| -> usize { cert.histogram_10deg.iter().take(bins).sum() };
    assert!(2 * within(6) >= measured, "{cert:?}");
    assert!(100 * within(7) >= 85 * measured, "{cert:?}");
    let pocket = run("pocket", &stock, SQUARE);
    let (pc, _) = certify(&pocket, &stock, 0.05, 60.0);
    // The contour pocket's entry is a full-width slot.
    assert!(pc.engagement_max_deg >= 179.0, "{pc:?}");
    assert!(!pc.over_limit.is_empty());
    assert!(outside < 180.0, "{outside}°");
}

#[test]
fn adaptive_clearing_at_ten_percent_stepover_holds_36_87_degrees() {
    let stock = block(-2.0, -2.0, 22.0, 22.0);
    let params = "region = { rectangle = [0.0, 0.0, 20.0, 20.0] }\ndepth = 1.0\nstepover = 0.6";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let limit = (1.0f64 - 0.6 / R).acos().to_degrees();
    let (cert, outside) = certify(&out, &stock, 0.05, limit);
    eprintln!("36.87°: {outside}° outside the entry, {cert:?}");
    assert!(
        outside <= limit + 2.0,
        "{outside}° against {limit}°: {cert:?}"
    );
}

/// A 48 × 32 pocket, 1 mm deep, round a D10 island and an 8 × 10 one 9 mm apart: every
/// move outside the helix holds the limit within the open sides' 3° (the simulator read
/// 74.3° here, half way along a step whose ends the planner held: the tool left the wall's
/// material while grazing a cusp ahead, and the planner now asks the poses along such
/// steps); the simulated stock, checked against the part, is not cut into anywhere and is
/// left only in the pocket's square corners. The planner's
/// domain boundary was once sampled by chords 0.06 mm off the arcs that round the
/// islands, and the chords cut into the island: the rectangle's corner lost 0.05 mm.
#[test]
fn adaptive_clearing_round_two_islands_holds_its_limit_never_cuts_into_them_and_leaves_only_the_corners(
) {
    let stock = block(-2.0, -2.0, 50.0, 34.0);
    let params =
        "region = { rectangle = [0.0, 0.0, 48.0, 32.0], island_circles = [[14.0, 16.0, 5.0]], \
                  islands = [[[28.0, 11.0], [36.0, 11.0], [36.0, 21.0], [28.0, 21.0]]] }\n\
                  depth = 1.0\nmax_engagement_deg = 60.0";
    let out = run("adaptive", &stock, params);
    let (cert, outside) = certify(&out, &stock, 0.05, 60.0);
    eprintln!(
        "two islands: {outside}° outside the entry, {} moves over 60°",
        cert.over_limit.len()
    );
    assert!(outside <= 63.0, "{outside}° outside the entry: {cert:?}");
    let islands = Region::circle(DVec2::new(14.0, 16.0), 5.0).union(&Region::rectangle(
        DVec2::new(28.0, 11.0),
        DVec2::new(36.0, 21.0),
    ));
    let part = pocket_part(&stock, DVec2::new(48.0, 32.0), &islands);
    let sim = simulate(vec![out.section.clone()], &stock, 0.1, Vec::new());
    let v = verify(&sim, &part, &VerifyConfig::default());
    assert_eq!(v.gouge_count, 0, "{:?}", v.gouges);
    // Nothing is left but the four square corners (the domain keeps a fillet of 1.5 R
    // there): the walls' scallops between the nodes the fronts reach are taken off by
    // the wall runs at the end.
    let corners = [(0.0, 0.0), (48.0, 0.0), (48.0, 32.0), (0.0, 32.0)];
    assert_eq!(v.leftover_count, 4, "{:?}", v.leftovers);
    for l in &v.leftovers {
        let p = DVec2::new(l.position[0], l.position[1]);
        assert!(
            corners
                .iter()
                .any(|&(x, y)| p.distance(DVec2::new(x, y)) < 2.0),
            "{l:?} is not a corner"
        );
    }
}

/// The part of the island tests: `stock` with a pocket 1 mm deep over (0, 0)–`size`
/// round `islands`.
fn pocket_part(stock: &Stock, size: DVec2, islands: &Region) -> swarf::geom::Mesh {
    let b = stock.bounds();
    let all = Region::rectangle(b.min.truncate(), b.max.truncate());
    let pocket = Region::from_contour(Contour::rectangle(DVec2::ZERO, size)).difference(islands);
    stack(
        &[
            Layer {
                z0: -6.0,
                z1: -1.0,
                region: all.clone(),
            },
            Layer {
                z0: -1.0,
                z1: 0.0,
                region: all.difference(&pocket),
            },
        ],
        0.005,
    )
    .unwrap()
}

/// A neck of 8 mm between a D8 island and the wall leaves the 6 mm tool's centre a
/// channel of 2 mm, narrower than the domain's opening (2 × 0.5 R = 3 mm). The fronts
/// reach into it from both sides and leave the cusps the opening's fillets leave, no
/// larger than the pocket's corners' (4.3 mm² each), on the wall and on the island.
#[test]
fn adaptive_clearing_through_a_neck_narrower_than_its_opening_leaves_only_cusps() {
    let stock = block(-2.0, -2.0, 42.0, 30.0);
    let params =
        "region = { rectangle = [0.0, 0.0, 40.0, 28.0], island_circles = [[12.0, 14.0, 4.0]] }\n\
                  depth = 1.0\nmax_engagement_deg = 60.0";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let part = pocket_part(
        &stock,
        DVec2::new(40.0, 28.0),
        &Region::circle(DVec2::new(12.0, 14.0), 4.0),
    );
    let sim = simulate(vec![out.section.clone()], &stock, 0.1, Vec::new());
    let v = verify(&sim, &part, &VerifyConfig::default());
    assert_eq!(v.gouge_count, 0, "{:?}", v.gouges);
    let corners = [(0.0, 0.0), (40.0, 0.0), (40.0, 28.0), (0.0, 28.0)];
    let corner_area = v.leftovers[0].area_mm2;
    let (mut at_corners, mut in_neck) = (0, 0);
    for l in &v.leftovers {
        let p = DVec2::new(l.position[0], l.position[1]);
        if corners
            .iter()
            .any(|&(x, y)| p.distance(DVec2::new(x, y)) < 2.0)
        {
            at_corners += 1;
            assert!((l.area_mm2 - corner_area).abs() < 0.1, "{l:?}");
        } else {
            assert!(
                p.x < 8.0 && (p.y - 14.0).abs() < 2.0 && l.area_mm2 < 1.5 * corner_area,
                "{l:?} is neither a corner nor a cusp in the neck"
            );
            in_neck += 1;
        }
    }
    assert_eq!((at_corners, in_neck), (4, 2), "{:?}", v.leftovers);
}

/// The simulated stock's top at every cell centre in the box `xs` × `ys`.
fn tops_within(sim: &Simulation, xs: (f64, f64), ys: (f64, f64)) -> Vec<(DVec2, f64)> {
    let g = sim.grid();
    let ((i0, i1), (j0, j1)) = (g.x_range(xs.0, xs.1), g.y_range(ys.0, ys.1));
    let cells = (i0..i1).flat_map(|i| (j0..j1).map(move |j| (i, j)));
    cells
        .map(|(i, j)| (g.center(i, j), sim.stock().top(i, j).unwrap()))
        .collect()
}

/// A slot 7 mm wide and 35 mm long off a 35 × 40 pocket: wider than the 6 mm tool but
/// narrower than the 9 mm the domain's corner rounding needs, so the rounding takes its
/// tool-centre strip out whole. It is straight, so loops as wide as the strip cut it from
/// its mouth: the simulation finds its floor cut from end to end (but for the fillets of
/// its far corners) and its walls untouched, within 2° of the limit at 0.05 mm, and
/// nothing is reported uncut.
#[test]
fn adaptive_clearing_cuts_a_straight_slot_too_narrow_to_turn_in_by_loops_within_its_limit() {
    let stock = block(0.0, 0.0, 80.0, 50.0);
    let params = "region = { polygon = [[5.0, 5.0], [40.0, 5.0], [40.0, 21.5], [75.0, 21.5], \
                  [75.0, 28.5], [40.0, 28.5], [40.0, 45.0], [5.0, 45.0]] }\n\
                  depth = 2.0\nmax_engagement_deg = 60.0";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let sim = simulate(vec![out.section.clone()], &stock, 0.25, Vec::new());
    for (at, top) in tops_within(&sim, (40.0, 72.0), (21.75, 28.25)) {
        assert!((top + 2.0).abs() < 1e-6, "at {at:?}: top {top}");
    }
    // The walls and the far end stand: no cell beyond them is touched.
    let beyond = [
        ((41.0, 76.0), (20.0, 21.4)),
        ((41.0, 76.0), (28.6, 30.0)),
        ((75.1, 78.0), (20.0, 30.0)),
    ];
    for (xs, ys) in beyond {
        for (at, top) in tops_within(&sim, xs, ys) {
            assert!(top > -1e-9, "the wall is cut at {at:?}: top {top}");
        }
    }
    loops_hold_60_degrees(&out, &stock, "straight slot by loops");
}

/// The certificate at 0.05 mm of a 60° path cut by loops: outside the helix within 2°.
fn loops_hold_60_degrees(out: &OperationOutput, stock: &Stock, what: &str) {
    let (_, worst) = certify(out, stock, 0.05, 60.0);
    eprintln!("{what}: {worst:.2}° outside the helix at 0.05 mm");
    assert!(worst <= 62.0, "{what}: {worst}");
}

/// A keyway, 40 × 7 mm and nothing else: no domain at all once the corners are rounded,
/// so the loops start from a helix at one end. The simulation removes the slot's volume
/// but for the fillets of its four corners (40 × 7 × 2 − 4 (1 − π/4) R² × 2) within 2 %,
/// within 2° of the limit at 0.05 mm outside the helix, and nothing is reported uncut.
#[test]
fn adaptive_clearing_cuts_a_keyway_from_a_helix_by_loops() {
    let stock = block(0.0, 0.0, 60.0, 30.0);
    let params =
        "region = { rectangle = [10.0, 10.0, 50.0, 17.0] }\ndepth = 2.0\nmax_engagement_deg = 60.0";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    assert!(!helices(&out.section.moves).is_empty());
    let sim = simulate(vec![out.section.clone()], &stock, 0.1, Vec::new());
    let want = (40.0 * 7.0 - 4.0 * (1.0 - std::f64::consts::FRAC_PI_4) * R * R) * 2.0;
    let got = sim.removed_volume();
    assert!(
        (got - want).abs() < 0.02 * want,
        "removed {got} mm³, want {want}"
    );
    eprintln!("keyway by loops: removed {got:.1} of {want:.1} mm³");
    loops_hold_60_degrees(&out, &stock, "keyway by loops");
}

/// An arc-shaped slot 7 mm wide, its middle 20 mm about (40, 10) from 30° to 150°, on its
/// own (a clamp's adjusting slot): loops along the arc from a helix at one end. The
/// simulation removes the slot's volume but for the fillets of its four corners (the
/// sector's 120°/2 (23.5² − 16.5²) less 4 (1 − π/4) R², times the depth) within 2 %, within
/// 2° of the limit at 0.05 mm outside the helix, and nothing is reported uncut.
#[test]
fn adaptive_clearing_cuts_an_arc_slot_by_loops_along_it() {
    let stock = block(0.0, 0.0, 80.0, 40.0);
    let (c, deg) = (DVec2::new(40.0, 10.0), |a: f64| a.to_radians());
    let arc = |r: f64, rev: bool| -> Vec<String> {
        let mut a: Vec<f64> = (0..=60).map(|k| deg(30.0 + 2.0 * k as f64)).collect();
        if rev {
            a.reverse();
        }
        a.iter()
            .map(|&t| {
                let p = c + r * DVec2::from_angle(t);
                format!("[{:.6}, {:.6}]", p.x, p.y)
            })
            .collect()
    };
    let mut pts = arc(23.5, false);
    pts.extend(arc(16.5, true));
    let params = format!(
        "region = {{ polygon = [{}] }}\ndepth = 2.0\nmax_engagement_deg = 60.0",
        pts.join(", ")
    );
    let out = run("adaptive", &stock, &params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let sim = simulate(vec![out.section.clone()], &stock, 0.1, Vec::new());
    let sector = deg(120.0) / 2.0 * (23.5f64.powi(2) - 16.5f64.powi(2));
    let want = (sector - 4.0 * (1.0 - std::f64::consts::FRAC_PI_4) * R * R) * 2.0;
    let got = sim.removed_volume();
    eprintln!("arc slot by loops: removed {got:.1} of {want:.1} mm³");
    assert!(
        (got - want).abs() < 0.02 * want,
        "removed {got} mm³, want {want}"
    );
    loops_hold_60_degrees(&out, &stock, "arc slot by loops");
}

/// The same slot bent through a right angle half way (an L: 23.5 mm along X from the
/// pocket, then 23.5 mm down): loops along its middle line, its corner rounded about the
/// strip's inner corner. The simulation finds its floor cut along both legs and its walls
/// untouched, within 2° of the limit at 0.05 mm, and nothing is reported uncut (the cusp
/// in the bend's outer corner is one of the corner cusps the report leaves unnamed).
#[test]
fn adaptive_clearing_cuts_a_slot_bent_through_a_right_angle_by_loops_along_its_middle() {
    let stock = block(0.0, 0.0, 80.0, 50.0);
    let params = "region = { polygon = [[5.0, 5.0], [40.0, 5.0], [40.0, 21.5], [63.5, 21.5], \
                  [63.5, 5.0], [70.5, 5.0], [70.5, 28.5], [40.0, 28.5], [40.0, 45.0], \
                  [5.0, 45.0]] }\n\
                  depth = 2.0\nmax_engagement_deg = 60.0";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let sim = simulate(vec![out.section.clone()], &stock, 0.25, Vec::new());
    // (The bend's outer corner keeps a cusp: the loops round the corner's rounded middle
    // line reach 0.4 mm less far into it than a cutter in the corner would.)
    let legs = [
        ((40.0, 66.5), (21.75, 28.25)),
        ((63.75, 70.25), (8.5, 24.5)),
    ];
    for (xs, ys) in legs {
        for (at, top) in tops_within(&sim, xs, ys) {
            assert!((top + 2.0).abs() < 1e-6, "at {at:?}: top {top}");
        }
    }
    let beyond = [
        ((41.0, 63.4), (19.0, 21.4)),
        ((41.0, 72.0), (28.6, 30.0)),
        ((70.6, 72.0), (5.0, 28.4)),
        ((63.6, 70.4), (3.0, 4.9)),
    ];
    for (xs, ys) in beyond {
        for (at, top) in tops_within(&sim, xs, ys) {
            assert!(top > -1e-9, "the wall is cut at {at:?}: top {top}");
        }
    }
    loops_hold_60_degrees(&out, &stock, "bent slot by loops");
}

/// Adaptive clearing at 60° of the 35 × 40 pocket (on an 80 × 50 block) with the slot
/// whose sides run `slot` (from the pocket's right side, x = 40, out and back to it) off
/// that side, 2 mm deep: nothing is reported uncut, and the simulation at 0.1 mm
/// removes the pocket and the slot but for their corners' fillets and cusps, within 2 %
/// of their volume.
fn cut_slot_off_the_pocket(slot: &[DVec2], what: &str) -> OperationOutput {
    let stock = block(0.0, 0.0, 80.0, 50.0);
    let mut poly = vec![DVec2::new(5.0, 5.0), DVec2::new(40.0, 5.0)];
    poly.extend(slot);
    poly.extend([DVec2::new(40.0, 45.0), DVec2::new(5.0, 45.0)]);
    let list: Vec<String> = poly
        .iter()
        .map(|p| format!("[{:.6}, {:.6}]", p.x, p.y))
        .collect();
    let params = format!(
        "region = {{ polygon = [{}] }}\ndepth = 2.0\nmax_engagement_deg = 60.0",
        list.join(", ")
    );
    let out = run("adaptive", &stock, &params);
    assert!(
        out.report.uncut.is_empty(),
        "{what}: {:?}",
        out.report.uncut
    );
    let want = 2.0 * Region::from_polylines([poly]).area();
    let sim = simulate(vec![out.section.clone()], &stock, 0.1, Vec::new());
    let got = sim.removed_volume();
    eprintln!("{what}: removed {got:.1} of {want:.1} mm³");
    assert!(
        got > 0.98 * want && got < want,
        "{what}: removed {got} of {want}"
    );
    out
}

/// A slot 7 mm wide off the pocket, 15 mm along X and then 20 mm on at 45° down: loops
/// along its middle line cut it within 2° of the limit at 0.05 mm, nothing is reported
/// uncut, and the simulation removes the pocket and the slot but for their corners' fillets
/// and cusps (within 2 % of their volume).
#[test]
fn adaptive_clearing_cuts_a_slot_bent_through_45_degrees_by_loops_along_its_middle() {
    let (d, n) = (
        DVec2::new(1.0, -1.0).normalize(),
        DVec2::new(1.0, 1.0).normalize(),
    );
    let (v, h) = (DVec2::new(55.0, 25.0), 3.5);
    // The sides' corners: where each side of the first leg meets the same side of the
    // second (y = 25 ± h against the line through v ± h n along d).
    let meet = |side: f64| {
        let p = v + side * h * n;
        p + d * ((25.0 + side * h - p.y) / d.y)
    };
    let end = v + 20.0 * d;
    let slot = [
        DVec2::new(40.0, 21.5),
        meet(-1.0),
        end - h * n,
        end + h * n,
        meet(1.0),
        DVec2::new(40.0, 28.5),
    ];
    let out = cut_slot_off_the_pocket(&slot, "45° bent slot by loops");
    loops_hold_60_degrees(&out, &block(0.0, 0.0, 80.0, 50.0), "45° bent slot by loops");
}

/// A slot 7 mm wide off the pocket whose middle winds as 25 + 5 sin(2π (x − 40) / 34)
/// (a cam track, curved down to a 5.9 mm radius): loops along its middle line cut it,
/// nothing is reported uncut, the simulation removes the pocket and the slot but for
/// their corners' fillets and cusps (within 2 % of their volume), and the loops in the
/// slot hold the limit within 2° at 0.05 mm.
#[test]
fn adaptive_clearing_cuts_a_curved_slot_by_loops_along_its_middle() {
    let (a, k) = (5.0, std::f64::consts::TAU / 34.0);
    let side = |s: f64| -> Vec<DVec2> {
        (0..=340)
            .map(|i| {
                let x = 40.0 + 0.1 * i as f64;
                let n = DVec2::new(-a * k * (k * (x - 40.0)).cos(), 1.0).normalize();
                DVec2::new(x, 25.0 + a * (k * (x - 40.0)).sin()) + s * 3.5 * n
            })
            .filter(|p| p.x >= 40.0)
            .collect()
    };
    let mut slot = side(-1.0);
    slot.extend(side(1.0).into_iter().rev());
    let out = cut_slot_off_the_pocket(&slot, "curved slot by loops");
    let stock = block(0.0, 0.0, 80.0, 50.0);
    let (_, worst) = certify_where(&out, &stock, 0.05, 60.0, |p| p.x > 40.5);
    eprintln!("curved slot by loops: {worst:.2}° in the slot at 0.05 mm");
    assert!(worst <= 62.0, "{worst}");
}

/// A slot off the pocket with a branch (a T: 35 mm along X, a 7 mm branch up from its
/// middle): no single middle line runs along it, so it is not looped; the report names
/// it, where it is and about how much material it holds, and the simulation finds the
/// branch whole.
#[test]
fn adaptive_clearing_names_a_branching_slot_too_narrow_to_turn_in_and_leaves_it() {
    let stock = block(0.0, 0.0, 80.0, 50.0);
    let params = "region = { polygon = [[5.0, 5.0], [40.0, 5.0], [40.0, 21.5], [75.0, 21.5], \
                  [75.0, 28.5], [62.5, 28.5], [62.5, 45.0], [55.5, 45.0], [55.5, 28.5], \
                  [40.0, 28.5], [40.0, 45.0], [5.0, 45.0]] }\n\
                  depth = 2.0\nmax_engagement_deg = 60.0";
    let out = run("adaptive", &stock, params);
    let [named] = &out.report.uncut[..] else {
        panic!("one area named: {:?}", out.report.uncut)
    };
    assert!(
        named.contains("slot, neck or corner narrower than 9.0 mm"),
        "{named}"
    );
    let after = |key: &str| &named[named.find(key).unwrap() + key.len()..];
    let num = |s: &str| -> f64 { s[..s.find([',', ')', ' ']).unwrap()].parse().unwrap() };
    let near = after("near (");
    let (x, y) = (num(near), num(&near[near.find(", ").unwrap() + 2..]));
    let area = num(after("about "));
    assert!(
        (45.0..72.0).contains(&x) && (20.0..45.0).contains(&y),
        "{named}"
    );
    // The slot and its branch hold 35 × 7 + 16.5 × 7 = 360.5 mm², less the mouth the
    // tool reaches.
    assert!((280.0..361.0).contains(&area), "{named}");
    let sim = simulate(vec![out.section.clone()], &stock, 0.25, Vec::new());
    for (at, top) in tops_within(&sim, (56.0, 62.0), (32.0, 44.0)) {
        assert!(top > -1e-6, "cut at {at:?}: top {top}");
    }
}

/// The section carries the limit it was planned to, so a simulation given no limits of
/// its own checks it: the report names the moves over 60° (the helix entry among them)
/// and every one outside the entry is within the test's 2°.
#[test]
fn the_simulation_checks_an_adaptive_section_against_its_own_limit() {
    let stock = block(-2.0, -2.0, 26.0, 26.0);
    let out = run(
        "adaptive",
        &stock,
        &format!("{SQUARE}max_engagement_deg = 60.0"),
    );
    assert_eq!(out.section.engagement_limit_deg, Some(60.0));
    let tp = Toolpath {
        name: "test".into(),
        sections: vec![out.section.clone()],
    };
    let cfg = SimConfig {
        resolution: 0.05,
        start: Some(DVec3::new(0.0, 0.0, 20.0)),
        ..Default::default()
    };
    let o = swarf::sim::run_program(
        "test",
        &tp,
        &SimTools::one(Cutter::flat(2.0 * R)),
        &stock,
        None,
        None,
        &cfg,
        &VerifyConfig::default(),
        &Progress::none(),
    )
    .unwrap();
    let c = &o.report.engagement[0];
    assert_eq!(c.limit_deg, Some(60.0));
    assert!(
        !c.over_limit.is_empty(),
        "the helix entry meets more than 60°"
    );
    let entries = helices(&out.section.moves);
    let on_entry = |p: [f64; 3]| {
        entries
            .iter()
            .any(|(c, r)| (DVec2::new(p[0], p[1]).distance(*c) - r).abs() < 1e-6)
    };
    for m in &c.over_limit {
        assert!(
            on_entry(m.at.from) || m.engagement_deg <= 62.0,
            "{m:?} is over the limit outside the entry"
        );
    }
}

/// A realistic certificate run: adaptive clearing of a 60 × 40 pocket round an island,
/// simulated at 0.25 mm with and without the meter. The meter only reads the stock, so
/// both runs cut the same stock. (Also the case to count instructions on: the meter's cost is the
/// second run's over the first's.)
#[test]
fn the_meter_reads_the_stock_and_changes_nothing_it_cuts() {
    let stock = block(-3.0, -3.0, 63.0, 43.0);
    let params = "region = { rectangle = [0.0, 0.0, 60.0, 40.0], corner_radius = 5.0, \
                  island_circles = [[30.0, 20.0, 6.0]] }\ndepth = 2.0\nstepover = 0.6";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    let tp = Toolpath {
        name: "adaptive".into(),
        sections: vec![out.section.clone()],
    };
    let simulate_with = |measure: bool| {
        let cfg = SimConfig {
            resolution: 0.25,
            measure_engagement: measure,
            ..Default::default()
        };
        let tools = SimTools::one(tool().cutter);
        let mut sim = Simulation::new(&tp, &tools, &stock, &cfg).unwrap();
        sim.run(&Progress::none()).unwrap();
        sim
    };
    let plain = simulate_with(false);
    let measured = simulate_with(true);
    assert!(plain.engagement().is_none());
    assert!(plain.removed_volume() > 0.9 * (60.0 * 40.0 - 36.0 * std::f64::consts::PI) * 2.0);
    assert_eq!(plain.removed_volume(), measured.removed_volume());
    assert_eq!(plain.stock().heights(), measured.stock().heights());
    let cert = certificates(&measured, &[None]).remove(0);
    // At 0.25 mm the ring's points are 360° / 76 = 4.7° apart: 99 % of the moves read
    // below 40° (the step-over's 36.87° and a point).
    let measured_moves: usize = cert.histogram_10deg.iter().sum();
    let below_40: usize = cert.histogram_10deg.iter().take(4).sum();
    assert!(100 * below_40 >= 99 * measured_moves, "{cert:?}");
}

/// Open sides: a region running 7 mm past every side of a 24 × 24 block (the tool-centre
/// domain 4 mm past it, farther than R) is entered from air beside the stock, with no
/// helix; every move holds the limit (there is no entry exempt from it), and the block
/// is cleared to the floor. The simulator reads up to 62.86° here (three of its 0.95° bins
/// over the limit) where the square pockets read 60.95°: the passes circle a convex core,
/// and the fitted arcs' tangents stray from the planned chords' headings (at an arc-fit
/// tolerance of 0.002 mm a third fewer moves read over 61°), so the bound here is 3°.
#[test]
fn adaptive_clearing_past_the_stock_enters_from_the_open_sides_without_a_helix() {
    let stock = block(0.0, 0.0, 24.0, 24.0);
    let params =
        "region = { rectangle = [-7.0, -7.0, 31.0, 31.0] }\ndepth = 1.0\nmax_engagement_deg = 60.0";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    assert!(helices(&out.section.moves).is_empty(), "a helix was bored");
    let (cert, outside) = certify(&out, &stock, 0.05, 60.0);
    eprintln!("open sides: {outside}°, {cert:?}");
    assert!(cert.engagement_max_deg <= 63.0, "{cert:?}");
    assert_eq!(outside, cert.engagement_max_deg);
    // 1 mm of the 24 × 24 block: 576 mm³, all of it removed (to the grid's cells).
    let sim = simulate(vec![out.section.clone()], &stock, 0.05, vec![Some(60.0)]);
    assert!(
        (sim.removed_volume() - 576.0).abs() < 0.5,
        "{} mm³ removed of 576",
        sim.removed_volume()
    );
}

/// The bench pocket (`benches/cam25d.rs`, `large_pocket_adaptive`) at half size: 100 × 75
/// with R8 corners round three islands, 10 % step-over, one level. Everything the tool
/// reaches is cut (nothing reported), from one helix (the pocket is one connected
/// region), and the path stays over the stock. Also the case to count the planner's
/// instructions on.
#[test]
fn adaptive_clearing_of_the_half_size_bench_pocket_reaches_everything_from_one_helix() {
    let stock = block(-2.5, -2.5, 102.5, 77.5);
    let params = "region = { rectangle = [0.0, 0.0, 100.0, 75.0], corner_radius = 8.0, \
                  island_circles = [[25.0, 25.0, 6.0], [70.0, 45.0, 10.0]], \
                  islands = [[[45.0, 10.0], [60.0, 10.0], [60.0, 25.0], [45.0, 25.0]]] }\n\
                  depth = 2.0\nstepover = 0.6";
    let out = run("adaptive", &stock, params);
    assert!(out.report.uncut.is_empty(), "{:?}", out.report.uncut);
    // A helix of several turns is several arcs about one centre.
    let mut centres: Vec<DVec2> = helices(&out.section.moves).iter().map(|h| h.0).collect();
    centres.dedup_by(|a, b| a.distance(*b) < 1e-9);
    assert_eq!(centres.len(), 1, "{centres:?}");
    let b = stock.bounds();
    for m in &out.section.moves {
        let p = m.target().unwrap();
        assert!(
            p.x >= b.min.x && p.x <= b.max.x && p.y >= b.min.y && p.y <= b.max.y,
            "{m:?}"
        );
    }
}

/// The pieces of a face are fitted on the thread pool: the section is the same move for
/// move on one thread and on two.
#[test]
fn adaptive_clearing_is_the_same_on_one_thread_and_on_two() {
    let stock = block(-2.0, -2.0, 50.0, 34.0);
    let params =
        "region = { rectangle = [0.0, 0.0, 48.0, 32.0], island_circles = [[14.0, 16.0, 5.0]] }\n\
                  depth = 2.0\nstepover = 0.6";
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run("adaptive", &stock, params).section.moves)
    };
    let one = on(1);
    assert!(one.len() > 100, "{}", one.len());
    assert_eq!(one, on(2));
}
