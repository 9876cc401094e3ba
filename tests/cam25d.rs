//! 2.5D operations through the job runner: face, drill, profile, pocket, z-level roughing.

use swarf::geom::DVec2;
use swarf::job::{Job, JobOutput};
use swarf::progress::Progress;
use swarf::toolpath::{Move, Toolpath};

const TOOLS: &str = r#"
[[tool]]
number = 1
kind = "flat"
diameter = 6.0
flute_length = 20.0
feed = 800.0
plunge_feed = 200.0
stepdown = 2.0
stepover = 2.4

[[tool]]
number = 2
kind = "drill"
diameter = 5.0
flute_length = 40.0
"#;

fn run(body: &str) -> (Job, JobOutput) {
    let text = format!("machine = \"grbl-3018\"\n{TOOLS}\n{body}");
    let job = Job::parse(&text, std::path::Path::new("test.toml")).expect("job parses");
    let out = job.run(&Progress::none()).expect("job runs");
    (job, out)
}

fn run_err(body: &str) -> swarf::Error {
    let text = format!("machine = \"grbl-3018\"\n{TOOLS}\n{body}");
    match Job::parse(&text, std::path::Path::new("test.toml")) {
        Err(e) => e,
        Ok(job) => job.run(&Progress::none()).expect_err("job must fail"),
    }
}

const STOCK: &str = r#"
[stock]
min = [0.0, 0.0, 0.0]
max = [40.0, 30.0, 10.0]
[origin]
x = "min"
y = "min"
z = "top"
"#;

/// Lowest Z reached by feed moves and the cut depth reached inside the stock.
fn min_feed_z(tp: &Toolpath) -> f64 {
    tp.sample(None, 0.01)
        .iter()
        .filter(|(_, rapid)| !rapid)
        .map(|(p, _)| p.z)
        .fold(f64::INFINITY, f64::min)
}

/// No rapid move goes below `z` except straight down to a feed height above `floor`.
fn rapids_stay_above(tp: &Toolpath, z: f64) {
    for st in tp.walk(None) {
        if let Move::Rapid { to } = st.mv {
            let horizontal = st.from.truncate().distance(to.truncate()) > 1e-9;
            if horizontal {
                assert!(
                    to.z >= z - 1e-9 && st.from.z >= z - 1e-9,
                    "horizontal rapid below {z}: {} -> {to}",
                    st.from
                );
            }
        }
    }
}

#[test]
fn face_job_brings_the_top_down_in_steps_from_outside() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 3.0\nstepdown = 1.0\n"
    ));
    let tp = &out.toolpath;
    assert!((min_feed_z(tp) + 3.0).abs() < 1e-9);
    // Stock is 40 x 30 with the origin at its top front left corner.
    // Every descent below the top happens outside the stock (|x| beyond the edge + r).
    for st in tp.walk(None) {
        if let Move::Linear { to, .. } = st.mv {
            if to.z < st.from.z - 1e-9 && to.z < 0.0 {
                let p = to.truncate();
                let outside = p.x < -3.0 || p.x > 43.0 || p.y < -3.0 || p.y > 33.0;
                assert!(outside, "descent into the stock at {to}");
            }
        }
    }
    let r = &out.reports[0];
    assert!(r.uncut.is_empty() && r.cutting_mm > 3.0 * 40.0 * 30.0 / 2.4);
    // The report's lengths match the canon.
    let l = tp.lengths(None);
    assert!((l.feed - r.cutting_mm - r.air_mm).abs() < 1e-6);
    rapids_stay_above(tp, 2.0);
}

#[test]
fn face_below_the_stock_bottom_is_reported() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 12.0\npattern = \"spiral\"\n"
    ));
    let r = &out.reports[0];
    assert_eq!(r.uncut.len(), 1, "{:?}", r.uncut);
    assert!(r.uncut[0].contains("below the stock bottom"));
    assert!((min_feed_z(&out.toolpath) + 10.0).abs() < 1e-9);
}

#[test]
fn unknown_operation_keys_are_refused_with_the_line() {
    let e = run_err(&format!(
        "{STOCK}\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 1.0\nstep_down = 1.0\n"
    ));
    assert!(e.message.contains("step_down"), "{e}");
    assert!(e.location.line.is_some());
}

/// Shortest open route from `start` through all `pts` (brute force).
fn best_route(start: DVec2, pts: &[DVec2]) -> f64 {
    fn go(cur: DVec2, left: &mut Vec<DVec2>, acc: f64, best: &mut f64) {
        if acc >= *best {
            return;
        }
        if left.is_empty() {
            *best = acc;
            return;
        }
        for i in 0..left.len() {
            let p = left.swap_remove(i);
            go(p, left, acc + cur.distance(p), best);
            left.push(p);
            let last = left.len() - 1;
            left.swap(i, last);
        }
    }
    let mut best = f64::INFINITY;
    go(start, &mut pts.to_vec(), 0.0, &mut best);
    best
}

#[test]
fn drill_points_are_cycles_in_a_short_order() {
    let pts = [
        [5.0, 5.0],
        [35.0, 25.0],
        [5.0, 25.0],
        [35.0, 5.0],
        [20.0, 15.0],
        [6.0, 6.0],
    ];
    let list: Vec<String> = pts
        .iter()
        .map(|p| format!("[{}, {}]", p[0], p[1]))
        .collect();
    for cycle in ["simple", "dwell", "peck", "chip_break"] {
        let (_, out) = run(&format!(
            "{STOCK}\n[[operation]]\nkind = \"drill\"\ntool = 2\ndepth = 8.0\ncycle = \"{cycle}\"\npeck = 2.0\npoints = [{}]\n",
            list.join(", ")
        ));
        let cycles: Vec<_> = out
            .toolpath
            .moves()
            .filter_map(|m| match m {
                Move::Cycle(c) => Some(*c),
                _ => None,
            })
            .collect();
        assert_eq!(cycles.len(), pts.len());
        for c in &cycles {
            assert_eq!(c.bottom_z, -8.0);
            assert_eq!(c.retract_z, 1.0);
        }
        // Route is at least as short as the order given, and here the best one.
        let route: f64 = cycles.windows(2).map(|w| w[0].at.distance(w[1].at)).sum();
        let given: f64 = pts
            .windows(2)
            .map(|w| DVec2::from_array(w[0]).distance(DVec2::from_array(w[1])))
            .sum();
        assert!(route < given, "{route} vs {given}");
        let best = best_route(DVec2::new(5.0, 5.0), &pts.map(DVec2::from_array));
        assert!(route <= best + 1e-9, "{route} vs best {best}");
        let r = &out.reports[0];
        assert!(r.cutting_mm >= 8.0 * 6.0);
    }
}

#[test]
fn drill_needs_a_depth_for_points() {
    let e = run_err(&format!(
        "{STOCK}\n[[operation]]\nkind = \"drill\"\ntool = 2\npoints = [[1.0, 1.0]]\n"
    ));
    assert!(e.message.contains("depth"), "{e}");
}

#[test]
fn deep_holes_are_limited_to_the_flute_length_and_said_so() {
    let (_, out) = run(&format!(
        "{STOCK}\n[[operation]]\nkind = \"drill\"\ntool = 2\ndepth = 45.0\npoints = [[10.0, 10.0]]\n"
    ));
    let r = &out.reports[0];
    assert!(r.uncut.iter().any(|u| u.contains("flute length")), "{r:?}");
    assert!(
        r.warnings
            .iter()
            .any(|u| u.contains("below the stock bottom")),
        "{r:?}"
    );
    let c = out.toolpath.moves().find_map(|m| match m {
        Move::Cycle(c) => Some(*c),
        _ => None,
    });
    assert_eq!(c.expect("a cycle").bottom_z, -40.0);
}
