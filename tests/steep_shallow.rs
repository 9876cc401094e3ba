//! Steep-and-shallow finishing and constant-scallop raster on a dome standing on a plate,
//! whose machined surface is known in closed form.
//!
//! A ball of radius r finishing the dome (radius R, centre c on the plate's top) leaves,
//! where nothing is missed, exactly the envelope of balls whose centres lie on the
//! offset surface C: the sphere of radius R + r about c down to the height of a ball
//! resting on the plate, and the plane r above the plate outside it. So how far a point
//! of the cut stock stands above the ideal surface (normal to it) is its distance to C
//! less r. The ridge between two ball passes whose centres are d apart on a plane is
//! r − √(r² − d²/4), so d = 2·√(2rh − h²) leaves ridges of h (the scallop formula, e.g.
//! Sandvik's "cusp height" h = r − √(r² − (ae/2)²) solved for the step-over ae).

use glam::DVec3;
use swarf::cam::steep_shallow::{SHALLOW_COMMENT, STEEP_COMMENT};
use swarf::cam::{strategy, CamContext, Heights, OperationOutput, Tolerances};
use swarf::geom::generate::hemisphere_on_base;
use swarf::geom::{Mesh, Stock};
use swarf::progress::Progress;
use swarf::sim::verify::{verify, VerifyConfig};
use swarf::sim::{SimConfig, SimTools, Simulation};
use swarf::tool::{Tool, ToolSpec};
use swarf::toolpath::{ArcGeometry, Move, Section, Toolpath};

/// Dome radius, plate top, plate half width, ball radius.
const R: f64 = 10.0;
const PLATE: f64 = 5.0;
const HALF: f64 = 16.0;
const BALL: f64 = 3.0;

fn dome() -> Mesh {
    hemisphere_on_base(R, PLATE, HALF, 128)
}

fn ball() -> Tool {
    let spec: ToolSpec = toml::from_str(&format!(
        "number = 1\nkind = \"ball\"\ndiameter = {}\nflute_length = 20.0\nstepover = 1.0\nstepdown = 1.0",
        2.0 * BALL
    ))
    .unwrap();
    spec.build().unwrap()
}

fn run(kind: &str, mesh: &Mesh, stock: &Stock, params: &str) -> OperationOutput {
    let tool = ball();
    let progress = Progress::none();
    let ctx = CamContext {
        model: Some(mesh),
        drawing: None,
        stock,
        tool: &tool,
        feed: 1000.0,
        plunge_feed: 300.0,
        spindle_rpm: 12000.0,
        heights: Heights {
            clearance_z: PLATE + R + 8.0,
            retract_z: PLATE + R + 2.0,
        },
        tolerances: Tolerances {
            chordal: 0.01,
            arc_fit: 0.01,
        },
        progress: &progress,
    };
    let table: toml::Table = toml::from_str(params).unwrap();
    strategy(kind).unwrap()(&ctx, &table).unwrap()
}

/// Distance from `p` to the centres the ball can take: the sphere of R + r about the
/// dome's centre above the plate-resting height, and that plane outside it.
fn to_centres(p: DVec3) -> f64 {
    let c = DVec3::new(0.0, 0.0, PLATE);
    let zc = PLATE + BALL;
    let rho0 = ((R + BALL).powi(2) - BALL.powi(2)).sqrt();
    let rho = p.truncate().length();
    let circle = (rho - rho0).hypot(p.z - zc);
    let plane = if rho >= rho0 {
        (p.z - zc).abs()
    } else {
        circle
    };
    let d = p - c;
    let on_sphere = c + d * ((R + BALL) / d.length());
    let sphere = if on_sphere.z >= zc {
        (d.length() - (R + BALL)).abs()
    } else {
        circle
    };
    plane.min(sphere)
}

/// How far below the true sphere the faceted dome lies at most: over the facets whose
/// corners are on the sphere, R less the distance from the centre to the facet's plane.
fn facet_sag(mesh: &Mesh) -> f64 {
    let c = DVec3::new(0.0, 0.0, PLATE);
    mesh.triangle_corners()
        .filter(|t| t.iter().all(|q| (q.distance(c) - R).abs() < 1e-9))
        .map(|t| {
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            R - (c - t[0]).dot(n).abs()
        })
        .fold(0.0, f64::max)
}

/// The program of one section with the tool.
fn program(out: &OperationOutput) -> Toolpath {
    let mut tp = Toolpath::new("steep_shallow");
    let mut s = Section::new("finish");
    s.tool = Some(1);
    s.push(Move::ToolChange { number: 1 });
    s.moves.extend(out.section.moves.iter().cloned());
    tp.sections.push(s);
    tp
}

/// The simulated stock's thickness above the ideal surface at every cell centre over the
/// plate (negative: cut below it), as (largest, smallest, where the largest is). A
/// point within r of a centre lies inside that ball, r − d below its surface; one farther
/// from every centre lies below the balls (cut too deep) when it is inside the centre
/// surface, else above them (never reached: the ball's whole height is counted).
fn leftover(sim: &Simulation) -> (f64, f64, DVec3) {
    let stock = sim.stock();
    let g = stock.grid;
    let c = DVec3::new(0.0, 0.0, PLATE);
    let (mut hi, mut lo, mut at) = (f64::NEG_INFINITY, f64::INFINITY, DVec3::ZERO);
    for j in 0..g.ny {
        for i in 0..g.nx {
            let q = g.center(i, j);
            if q.x.abs() > HALF || q.y.abs() > HALF {
                continue;
            }
            let Some(top) = stock.top(i, j) else { continue };
            let p = q.extend(top);
            let d = to_centres(p);
            let below = p.z < PLATE + BALL || p.distance(c) < R + BALL;
            let t = match (d <= BALL, below) {
                (true, _) => BALL - d,
                (false, true) => BALL - d,
                (false, false) => BALL + d,
            };
            if t > hi {
                hi = t;
                at = p;
            }
            lo = lo.min(t);
        }
    }
    (hi, lo, at)
}

/// Points along every feed move of `moves` (plunges and links straight down left out),
/// with the part of the program they belong to: `Some(true)` waterline, `Some(false)`
/// raster.
fn feed_points(moves: &[Move], retract: f64) -> Vec<(bool, DVec3, bool)> {
    let mut out = Vec::new();
    let mut pos: Option<DVec3> = None;
    let mut part: Option<bool> = None;
    for (k, m) in moves.iter().enumerate() {
        // A link lifted over the surface (fed under the stock top) is followed by a
        // descent straight down: not a cut.
        let link = m.target().is_some_and(|t| {
            moves[k + 1..]
                .iter()
                .find_map(|n| n.target())
                .is_some_and(|n| n.truncate() == t.truncate() && n.z < t.z)
        });
        match m {
            Move::Comment(c) if c == STEEP_COMMENT => part = Some(true),
            Move::Comment(c) if c == SHALLOW_COMMENT => part = Some(false),
            _ => {}
        }
        let pts: Vec<DVec3> = match (m, pos) {
            (Move::Linear { to, .. }, Some(p)) => {
                (1..=8).map(|k| p.lerp(*to, k as f64 / 8.0)).collect()
            }
            (
                Move::Arc {
                    to,
                    center,
                    plane,
                    dir,
                    extra_turns,
                    ..
                },
                Some(p),
            ) => {
                let g = ArcGeometry::new(p, *to, *center, *plane, *dir, *extra_turns);
                (1..=16).map(|k| g.point_at(k as f64 / 16.0)).collect()
            }
            _ => Vec::new(),
        };
        if let (Some(p), Some(t), Some(w)) = (pos, m.target(), part) {
            let level = (t.z - p.z).abs() < 1e-9;
            let vertical = p.truncate().distance(t.truncate()) < 1e-9;
            if !vertical && !link && p.z < retract - 1e-9 && t.z < retract - 1e-9 {
                out.extend(pts.into_iter().map(|q| (w, q, level)));
            }
        }
        if let Some(t) = m.target() {
            pos = Some(t);
        }
    }
    out
}

/// The whole operation simulated on a fine dexel stock leaves nothing above the ideal
/// surface thicker than the scallop height (plus the chordal and arc-fit tolerances, the
/// dome's facets and the stock's f32 heights), and gouges nothing: no band between the
/// waterline and the raster is left.
#[test]
fn steep_and_shallow_leave_no_band_above_the_scallop() {
    let mesh = dome();
    let stock = Stock::Box(mesh.bounds());
    let h = 0.05;
    let out = run(
        "steep_shallow",
        &mesh,
        &stock,
        &format!("steep_angle = 45.0\nscallop_height = {h}\nsample = 0.4"),
    );
    let rep = out
        .report
        .steep_shallow
        .as_ref()
        .expect("a steep/shallow report");
    assert!(rep.steep.levels > 5 && rep.shallow.lines > 20, "{rep:?}");
    let refinement = rep.shallow.refinement.expect("constant scallop");
    // The flat-floor step-over of a 3 mm ball for 0.05 mm ridges.
    let w = 2.0 * (2.0 * BALL * h - h * h).sqrt();
    assert!(
        (refinement.base_stepover_mm - w).abs() < 1e-9,
        "{refinement:?}"
    );
    assert!(
        refinement.lines_added > 0,
        "the dome's sides ask for lines in between: {refinement:?}"
    );
    let cfg = SimConfig {
        resolution: 0.1,
        measure_engagement: false,
        ..Default::default()
    };
    let tool = ball();
    let mut sim = Simulation::new(
        &program(&out),
        &SimTools::one(tool.cutter.clone()),
        &stock,
        &cfg,
    )
    .unwrap();
    sim.run(&Progress::none()).unwrap();
    let v = verify(
        &sim,
        &mesh,
        &VerifyConfig {
            gouge_tolerance: 0.02,
            ..Default::default()
        },
    );
    assert_eq!(v.gouge_count, 0, "{:?}", v.gouges.first());
    let sag = facet_sag(&mesh);
    let (hi, lo, at) = leftover(&sim);
    // Chords and arcs stray from the CL surface within the chordal and arc-fit
    // tolerances, either way; the dome's facets lie below the sphere by the sag.
    let allowance = 0.01 + 0.01 + sag + 0.002;
    eprintln!("leftover {hi:.4} at {at}, lowest {lo:.4}, sag {sag:.4}, {rep:?}");
    assert!(
        hi <= h + allowance,
        "{hi:.4} mm left above the ideal surface at {at} (scallop {h} + {allowance:.4})"
    );
    assert!(lo >= -allowance, "cut {lo:.4} mm below the ideal surface");

    // The measure sees a band: a plain raster at the flat-floor step-over, not refined,
    // leaves ridges above the scallop on the dome's sides.
    let plain = run(
        "raster",
        &mesh,
        &stock,
        &format!("stepover = {w}\nsample = 0.4"),
    );
    let mut sim = Simulation::new(
        &program(&plain),
        &SimTools::one(tool.cutter.clone()),
        &stock,
        &cfg,
    )
    .unwrap();
    sim.run(&Progress::none()).unwrap();
    let (plain_hi, _, plain_at) = leftover(&sim);
    assert!(
        plain_hi > h + allowance,
        "an unrefined raster leaves only {plain_hi:.4} mm (at {plain_at})"
    );
}

/// The mix: no raster pass runs over the dome's steep band (steeper than the threshold,
/// beyond the overlap and the grid's reach), and the waterline's levels climb the whole
/// band in closed circles, each within the scallop width of the next along the wall.
#[test]
fn raster_keeps_off_the_steep_band_and_waterline_covers_it() {
    let mesh = dome();
    let stock = Stock::Box(mesh.bounds());
    let (h, sample, overlap, theta) = (0.05, 0.25, 0.5, 45.0f64);
    let out = run(
        "steep_shallow",
        &mesh,
        &stock,
        &format!(
            "steep_angle = {theta}\nscallop_height = {h}\nsample = {sample}\noverlap = {overlap}"
        ),
    );
    let w = 2.0 * (2.0 * BALL * h - h * h).sqrt();
    // The tip's CL surface over the dome is the sphere of R + r: slope asin(ρ / (R + r)),
    // so it is steeper than θ for ρ in ((R + r) sin θ, ρ0), ρ0 where the ball meets the
    // plate.
    let rho_theta = (R + BALL) * theta.to_radians().sin();
    let rho0 = ((R + BALL).powi(2) - BALL.powi(2)).sqrt();
    // A node's slope comes from its neighbours a sample away and a point belongs to its
    // nearest node: two samples of reach.
    let reach = overlap + 2.0 * sample;
    let pts = feed_points(&out.section.moves, PLATE + R + 2.0);
    let raster: Vec<DVec3> = pts.iter().filter(|p| !p.0).map(|p| p.1).collect();
    assert!(raster.len() > 1000, "{} raster points", raster.len());
    for q in &raster {
        let rho = q.truncate().length();
        assert!(
            rho <= rho_theta + reach || rho >= rho0 - reach,
            "raster point {q} on the steep band (ρ {rho:.3} in {:.3}..{:.3})",
            rho_theta + reach,
            rho0 - reach
        );
    }
    assert!(
        raster.iter().any(|q| q.truncate().length() > rho_theta),
        "the raster reaches into the overlap"
    );

    // Waterline levels whose loops lie on the band.
    let mut levels: Vec<(f64, Vec<DVec3>)> = Vec::new();
    for &(wl, q, level) in &pts {
        if !wl || !level {
            continue;
        }
        match levels.last_mut() {
            Some((z, v)) if (*z - q.z).abs() < 1e-9 => v.push(q),
            _ => levels.push((q.z, vec![q])),
        }
    }
    assert!(levels.windows(2).all(|l| l[1].0 < l[0].0), "levels go down");
    let on_band: Vec<&(f64, Vec<DVec3>)> = levels
        .iter()
        .filter(|(_, v)| {
            v.iter().all(|q| {
                let rho = q.truncate().length();
                rho > rho_theta - reach && rho < rho0 + reach
            })
        })
        .collect();
    assert!(on_band.len() > 5, "{} levels on the band", on_band.len());
    // Every point is a ball tip touching the sphere: on the CL sphere of R + r.
    let centre = DVec3::new(0.0, 0.0, PLATE);
    for (z, v) in &on_band {
        for q in v {
            let d = (q + DVec3::new(0.0, 0.0, BALL)).distance(centre);
            assert!(
                d <= R + BALL + 0.02 && d >= R + BALL - 0.02 - facet_sag(&mesh),
                "level {z}: {q} is {d} from the centre"
            );
        }
        // Closed circles: no angular gap of more than 5°.
        let mut ang: Vec<f64> = v.iter().map(|q| q.y.atan2(q.x).to_degrees()).collect();
        ang.sort_by(f64::total_cmp);
        let gap = ang
            .windows(2)
            .map(|a| a[1] - a[0])
            .fold(360.0 - (ang[ang.len() - 1] - ang[0]), f64::max);
        assert!(gap < 5.0, "level {z}: a gap of {gap:.1}° in the loop");
    }
    // Along the CL sphere, neighbouring levels are within the scallop width, from the
    // top of the band to its foot.
    let phi = |z: f64| ((z + BALL - PLATE) / (R + BALL)).clamp(-1.0, 1.0).asin();
    let zs: Vec<f64> = on_band.iter().map(|l| l.0).collect();
    for pair in zs.windows(2) {
        let along = (R + BALL) * (phi(pair[0]) - phi(pair[1]));
        assert!(
            along <= w * 1.01,
            "levels {pair:?} are {along:.4} mm apart along the wall"
        );
    }
    let top_band = PLATE - BALL + (R + BALL) * theta.to_radians().cos();
    assert!(
        zs[0] >= top_band - w,
        "the highest level {} starts the band (slope θ at z {top_band:.3})",
        zs[0]
    );
    let foot = (R + BALL) * (phi(zs[zs.len() - 1]) - phi(PLATE));
    assert!(
        foot <= w,
        "the lowest level is {foot:.3} mm along the wall above the foot"
    );
    let rep = out.report.steep_shallow.as_ref().unwrap();
    assert!(rep.steep_area_mm2 > 0.0 && rep.shallow_area_mm2 > 0.0);
    // The band's footprint: π (ρ0² − ρθ²), within the grid's cells along both edges.
    let band = std::f64::consts::PI * (rho0 * rho0 - rho_theta * rho_theta);
    let edge = 2.0 * std::f64::consts::PI * (rho0 + rho_theta) * sample;
    assert!(
        (rep.steep_area_mm2 - band).abs() < edge,
        "steep area {} vs {band:.1} ± {edge:.1}",
        rep.steep_area_mm2
    );
}
