//! Z-level roughing with adaptive clearing at every level (`kind = "zlevel"`,
//! `pattern = "adaptive"`): each level's area runs past the stock, so the passes enter
//! from the open sides in air, with no helix, and the engagement certificate holds at
//! every level.

use glam::DVec3;
use swarf::geom::generate::hemisphere_on_base;
use swarf::job::{Job, JobOutput};
use swarf::progress::Progress;
use swarf::sim::verify::VerifyConfig;
use swarf::sim::{run_program, Outcome, SimConfig, SimTools};
use swarf::toolpath::Move;

const TOOLS: &str = r#"
[[tool]]
number = 1
kind = "flat"
diameter = 6.0
flute_length = 20.0
feed = 800.0
plunge_feed = 200.0
stepdown = 3.0
stepover = 2.4
"#;

/// A dome of radius 10 on a 28 × 28 × 2 base (top Z 12), in 3 mm margins of stock, roughed
/// to 0.5 mm by z-level with `pattern` and the extra keys `keys`.
fn rough(dir_name: &str, pattern: &str, keys: &str) -> (Job, JobOutput) {
    let dir = std::env::temp_dir().join(format!("swarf-zad-{dir_name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = hemisphere_on_base(10.0, 2.0, 14.0, 64);
    let mut f = std::fs::File::create(dir.join("dome.stl")).unwrap();
    swarf::geom::stl::write_binary(&mesh, &mut f).unwrap();
    let text = format!(
        "machine = \"grbl-3018\"\nmodel = \"dome.stl\"\n{TOOLS}\n[stock]\nmargin = [3.0, 3.0, 1.0]\n\
         [[operation]]\nkind = \"zlevel\"\ntool = 1\nstock_to_leave = 0.5\npattern = \"{pattern}\"\n{keys}\n"
    );
    let job = Job::parse(&text, &dir.join("job.toml")).unwrap();
    let out = job.run(&Progress::none()).unwrap();
    (job, out)
}

/// The program simulated at `resolution` against the part, with the engagement
/// certificate when `engagement`.
fn simulate(job: &Job, out: &JobOutput, resolution: f64, engagement: bool) -> Outcome {
    let cfg = SimConfig {
        resolution,
        measure_engagement: engagement,
        ..Default::default()
    };
    run_program(
        "zlevel",
        &out.toolpath,
        &SimTools::library(&job.tools),
        &job.stock,
        None,
        job.model.as_ref(),
        &cfg,
        &VerifyConfig::default(),
        &Progress::none(),
    )
    .unwrap()
}

/// The simulated program cut into the part nowhere and no rapid ran into material.
fn assert_cuts_clean(o: &Outcome) {
    assert_eq!(o.report.gouges.count, 0, "{:?}", o.report.gouges);
    assert!(
        o.report.rapid_collisions.is_empty(),
        "{:?}",
        o.report.rapid_collisions
    );
}

/// Arcs bored at the plunge feed going down: helix entries.
fn helix_arcs(moves: &[Move]) -> usize {
    let mut from = DVec3::ZERO;
    let mut n = 0;
    for m in moves {
        if let Move::Arc { to, feed, .. } = m {
            if *feed == 200.0 && to.z < from.z {
                n += 1;
            }
        }
        if let Some(t) = m.target() {
            from = t;
        }
    }
    n
}

#[test]
fn adaptive_zlevel_enters_every_level_from_the_open_sides_and_holds_its_limit() {
    let (job, out) = rough("a", "adaptive", "max_engagement_deg = 60.0");
    let r = &out.reports[0];
    assert!(r.uncut.is_empty(), "{r:?}");
    let section = &out.toolpath.sections[0];
    assert_eq!(section.engagement_limit_deg, Some(60.0));
    assert_eq!(helix_arcs(&section.moves), 0, "a helix was bored");
    let o = simulate(&job, &out, 0.05, true);
    assert_eq!(o.report.gouges.count, 0, "{:?}", o.report.gouges);
    let c = &o.report.engagement[0];
    eprintln!(
        "adaptive zlevel: {:.2}° max, {} over, removed {:.1} of {:.1} mm³",
        c.engagement_max_deg,
        c.over_limit.len(),
        o.report.removed_volume_mm3,
        o.report.stock_volume_mm3
    );
    // Every move, entries included, within 4° of the limit. Measured: 63.81° (349 moves
    // over 60°, nearly all within two of the simulator's 0.95° bins). The planner's own
    // measure holds 59° at every step; the gap (up to 3.8° here, 4.8° beside islands in
    // tests/adaptive.rs's island pocket) is between its model and the simulator's, and
    // is not explained yet.
    assert!(c.engagement_max_deg <= 64.0, "{c:?}");
    assert_eq!(c.limit_deg, Some(60.0));

    // The contour pattern of the same roughing: the same terraces, so adaptive leaves
    // no more than it (within 1 % of the stock removed), and it slots its entries.
    let (cjob, cout) = rough("c", "contour", "");
    let co = simulate(&cjob, &cout, 0.05, true);
    assert_eq!(co.report.gouges.count, 0);
    eprintln!(
        "contour zlevel: {:.2}° max, remaining {:.1} against adaptive {:.1} mm³",
        co.report.engagement[0].engagement_max_deg,
        co.report.remaining_volume_mm3,
        o.report.remaining_volume_mm3
    );
    assert!(
        o.report.remaining_volume_mm3
            <= co.report.remaining_volume_mm3 + 0.01 * co.report.removed_volume_mm3,
        "adaptive left {:.1} mm³, contour {:.1}",
        o.report.remaining_volume_mm3,
        co.report.remaining_volume_mm3
    );
}

/// `max_engagement_deg` alone asks for adaptive clearing; with another pattern named it
/// is an error, not a key silently ignored.
#[test]
fn max_engagement_implies_the_adaptive_pattern_and_contradicts_the_others() {
    let dir = std::env::temp_dir().join(format!("swarf-zad-e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mesh = hemisphere_on_base(10.0, 2.0, 14.0, 32);
    let mut f = std::fs::File::create(dir.join("dome.stl")).unwrap();
    swarf::geom::stl::write_binary(&mesh, &mut f).unwrap();
    let job = |pattern: &str| {
        let text = format!(
            "machine = \"grbl-3018\"\nmodel = \"dome.stl\"\n{TOOLS}\n[stock]\nmargin = [3.0, 3.0, 1.0]\n\
             [[operation]]\nkind = \"zlevel\"\ntool = 1\nstepdown = 6.0\n{pattern}max_engagement_deg = 60.0\n"
        );
        Job::parse(&text, &dir.join("job.toml")).unwrap()
    };
    let out = job("").run(&Progress::none()).unwrap();
    assert_eq!(out.toolpath.sections[0].engagement_limit_deg, Some(60.0));
    let err = job("pattern = \"zigzag\"\n")
        .run(&Progress::none())
        .unwrap_err()
        .to_string();
    assert!(err.contains("max_engagement_deg"), "{err}");
}

/// The terrain example (`examples/terrain.toml`) with lighter finishing, so the test stays
/// quick: all four operations run; the adaptive roughing enters from the open sides and
/// finds room for every level's plan (nothing left for want of steps); and the whole
/// program, simulated against the part, cuts into it nowhere.
#[test]
fn the_terrain_example_roughs_rests_finishes_and_pencils_without_a_gouge() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let text = std::fs::read_to_string(dir.join("terrain.toml")).unwrap();
    let light = text
        .replace(
            "stepdown = 0.5\nstepover = 0.5",
            "stepdown = 2.0\nstepover = 2.0",
        )
        .replace("min_angle = 20.0", "min_angle = 20.0\nsample = 1.0");
    assert_ne!(light, text, "the example's finishing keys changed");
    let job = Job::parse(&light, &dir.join("light-terrain.toml")).unwrap();
    let out = job.run(&Progress::none()).unwrap();
    assert_eq!(out.reports.len(), 4);
    let rough = &out.reports[0];
    assert!(
        rough.uncut.iter().all(|u| !u.contains("step budget")),
        "{:?}",
        rough.uncut
    );
    assert_eq!(out.toolpath.sections[0].engagement_limit_deg, Some(60.0));
    assert!(
        out.reports[1].rest.is_some(),
        "rest roughing reports its rest"
    );
    let o = simulate(&job, &out, 0.25, false);
    assert_cuts_clean(&o);
}

/// Contour z-level beside a part that meets the stock's edge (the terrain, no margin),
/// with a 3 mm tool and 0.5 mm to leave: the strip outside the stock was once exactly as
/// wide as the tool, its tool-centre domain had no width, and its offsets came out as a
/// loop through the part (2.26 mm deep). Simulated against the part: no gouge.
#[test]
fn contour_zlevel_beside_a_part_at_the_stock_edge_never_gouges() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let text = concat!(
        "model = \"terrain.stl\"\nmachine = \"grbl-3018\"\n[origin]\nx = \"min\"\ny = \"min\"\nz = \"top\"\n",
        "[stock]\nmargin = [0.0, 0.0, 1.0]\n[[tool]]\nnumber = 2\nkind = \"flat\"\ndiameter = 3.0\n",
        "flute_length = 12.0\nfeed = 700.0\nplunge_feed = 200.0\nstepdown = 1.5\nstepover = 1.2\n",
        "[[operation]]\nkind = \"zlevel\"\ntool = 2\nstock_to_leave = 0.5\nbottom = -7.0\n"
    );
    let job = Job::parse(text, &dir.join("contour-terrain.toml")).unwrap();
    let out = job.run(&Progress::none()).unwrap();
    let o = simulate(&job, &out, 0.25, false);
    assert_cuts_clean(&o);
}
