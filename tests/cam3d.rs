//! 3D finishing: drop-cutter exactness against closed forms and brute force, the
//! `surface` grid, raster and waterline passes.

use swarf::cam::dropcutter::{Contact, ContactKind, DropCutter, DropSurface};
use swarf::geom::bvh::Bvh;
use swarf::geom::generate::{example_hemisphere, terrain, terrain_height};
use swarf::geom::{DVec2, DVec3, Mesh};
use swarf::tool::{Cutter, CutterShape};

/// A small deterministic generator (xorshift64*), so the random checks are repeatable.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

fn cutters() -> Vec<Cutter> {
    vec![
        Cutter::flat(6.0),
        Cutter::ball(6.0),
        Cutter::bull(6.0, 1.0),
        Cutter::bull(8.0, 2.5),
        Cutter::vbit(6.0, 90.0),
        Cutter::vbit(10.0, 60.0),
        Cutter::new(
            CutterShape::VBit {
                included_angle: 120.0,
                tip_diameter: 1.5,
            },
            6.0,
        ),
        Cutter::drill(5.0, 118.0),
    ]
}

/// Distance of the dome's flattest facet from the sphere's centre, subtracted from the
/// radius: the mesh contains the ball of radius `r - sag` and lies inside the ball of `r`.
fn dome_sag(m: &Mesh, c: DVec3, r: f64) -> f64 {
    let mut min_d = f64::INFINITY;
    for i in 0..m.triangles.len() {
        let p = m.corners(i);
        if p.iter()
            .all(|v| v.z > c.z - 1e-9 && (v.distance(c) - r).abs() < 1e-5)
        {
            let (n, d) = m.face_plane(i);
            min_d = min_d.min(d - n.dot(c));
        }
    }
    r - min_d
}

/// Closed-form tip height over the example hemisphere (sphere radius `rs`) for a ball or
/// flat cutter of radius `rt` at distance `d` from the axis (inside the base).
fn closed_form(ball: bool, rt: f64, rs: f64, d: f64) -> f64 {
    let base = 5.0;
    let dome = if ball {
        if d < rs + rt {
            5.0 + ((rs + rt).powi(2) - d * d).sqrt() - rt
        } else {
            f64::NEG_INFINITY
        }
    } else if d <= rt {
        5.0 + rs
    } else if d - rt < rs {
        5.0 + (rs * rs - (d - rt).powi(2)).sqrt()
    } else {
        f64::NEG_INFINITY
    };
    dome.max(base)
}

#[test]
fn hemisphere_heights_match_the_sphere_within_tessellation() {
    let m = example_hemisphere(256);
    let bvh = Bvh::build(&m);
    let c = DVec3::new(0.0, 0.0, 5.0);
    let sag = dome_sag(&m, c, 20.0);
    // 256 segments, 64 rings: the flattest facet is 3.0 µm inside the sphere.
    assert!(sag > 0.0 && sag < 3.1e-3, "sag {sag}");
    for (ball, d) in [(true, 6.0), (false, 6.0), (true, 3.0), (false, 10.0)] {
        let cutter = if ball {
            Cutter::ball(d)
        } else {
            Cutter::flat(d)
        };
        let s = DropSurface::new(&m, &bvh, DropCutter::new(&cutter).unwrap()).unwrap();
        let rt = d / 2.0;
        let mut worst: f64 = 0.0;
        let mut worst_upper: f64 = 0.0;
        let lim = 30.0 - rt - 0.01;
        let mut y = -lim;
        while y <= lim {
            let mut x = -lim;
            while x <= lim {
                let z = s.drop(DVec2::new(x, y)).z;
                let r = x.hypot(y);
                let hi = closed_form(ball, rt, 20.0, r);
                let lo = closed_form(ball, rt, 20.0 - sag, r);
                assert!(
                    z <= hi + 1e-9 && z >= lo - 1e-9,
                    "ball {ball} d {d} at ({x},{y}): {z} not in [{lo}, {hi}]"
                );
                worst = worst.max(hi - z);
                if hi > 15.0 {
                    worst_upper = worst_upper.max(hi - z);
                }
                x += 0.37;
            }
            y += 0.41;
        }
        // Near the equator a vertical error of the surface is magnified by its slope;
        // on the upper half of the dome it stays within a few sags.
        eprintln!("ball {ball} D{d}: sag {sag:.6}, worst {worst:.6}, above z=15 {worst_upper:.6}");
        assert!(worst < 0.3, "worst {worst}");
        assert!(worst_upper < 4.0 * sag, "upper worst {worst_upper}");
        for (x, y) in [(0.0, 0.0), (5.0, 3.0), (-8.0, 9.0)] {
            let z = s.drop(DVec2::new(x, y)).z;
            let exact = closed_form(ball, rt, 20.0, f64::hypot(x, y));
            assert!(
                (exact - z).abs() <= 1.01 * sag + 1e-9,
                "({x},{y}): {z} vs {exact}"
            );
        }
    }
}

/// A soup of random triangles in [0, 20]² × [0, 10], some steep, some vertical, some tiny.
fn random_soup(rng: &mut Rng, n: usize) -> Mesh {
    let mut corners = Vec::new();
    for i in 0..n {
        let a = DVec3::new(
            rng.range(0.0, 20.0),
            rng.range(0.0, 20.0),
            rng.range(0.0, 10.0),
        );
        let size = if i % 5 == 0 { 0.2 } else { 6.0 };
        let mut b = a + DVec3::new(
            rng.range(-size, size),
            rng.range(-size, size),
            rng.range(-3.0, 3.0),
        );
        let c = a + DVec3::new(
            rng.range(-size, size),
            rng.range(-size, size),
            rng.range(-3.0, 3.0),
        );
        if i % 7 == 0 {
            b = DVec3::new(a.x, a.y, a.z + 2.0); // vertical triangle
        }
        corners.push([a, b, c]);
    }
    Mesh::from_soup(&corners, 0.0)
}

/// Height the cutter's surface imposes from a point of the mesh.
fn lift(c: &Cutter, axis: DVec2, p: DVec3) -> Option<f64> {
    let r = DVec2::new(p.x, p.y).distance(axis);
    c.height_at(r).map(|h| p.z - h)
}

/// Checks a contact independently of the drop-cutter's algebra: its point lies on its
/// triangle and within the radius and gives exactly the height; no sampled point of any
/// triangle under the cutter demands a higher tip.
fn check_contact(m: &Mesh, cutter: &Cutter, axis: DVec2, got: &Contact, samples: usize) {
    if got.is_some() {
        let p = m.corners(got.triangle as usize);
        let (n, d) = m.face_plane(got.triangle as usize);
        assert!((n.dot(got.point) - d).abs() < 1e-9, "contact off the plane");
        let h = lift(cutter, axis, got.point).expect("contact within the radius");
        assert!((h - got.z).abs() < 1e-9, "contact height {h} vs {}", got.z);
        // Inside the triangle: barycentric coordinates in 3D.
        let (e0, e1, q) = (p[1] - p[0], p[2] - p[0], got.point - p[0]);
        let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
        let (d20, d21) = (q.dot(e0), q.dot(e1));
        let den = d00 * d11 - d01 * d01;
        let v = (d11 * d20 - d01 * d21) / den;
        let w = (d00 * d21 - d01 * d20) / den;
        assert!(
            v >= -1e-9 && w >= -1e-9 && v + w <= 1.0 + 1e-9,
            "contact outside"
        );
    }
    // Dense samples on every triangle; the best few are then refined by a pattern search
    // in barycentric coordinates, so the sampled maximum closes in on the true one.
    let point = |p: &[DVec3; 3], u: f64, v: f64| p[0] + u * (p[1] - p[0]) + v * (p[2] - p[0]);
    let eval = |p: &[DVec3; 3], u: f64, v: f64| {
        let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0));
        let (u, v) = if u + v > 1.0 {
            (u / (u + v), v / (u + v))
        } else {
            (u, v)
        };
        lift(cutter, axis, point(p, u, v)).unwrap_or(f64::NEG_INFINITY)
    };
    let mut top = f64::NEG_INFINITY;
    let mut seeds: Vec<(f64, usize, f64, f64)> = Vec::new();
    for i in 0..m.triangles.len() {
        let p = m.corners(i);
        let mut best = (f64::NEG_INFINITY, 0.0, 0.0);
        for a in 0..=samples {
            for b in 0..=samples - a {
                let (u, v) = (a as f64 / samples as f64, b as f64 / samples as f64);
                let h = eval(&p, u, v);
                if h > best.0 {
                    best = (h, u, v);
                }
            }
        }
        for k in 0..3 {
            let n = 20 * samples;
            for j in 0..=n {
                let t = j as f64 / n as f64;
                let (u, v) = match k {
                    0 => (t, 0.0),
                    1 => (1.0 - t, t),
                    _ => (0.0, 1.0 - t),
                };
                let h = eval(&p, u, v);
                if h > best.0 {
                    best = (h, u, v);
                }
            }
        }
        if best.0.is_finite() {
            seeds.push((best.0, i, best.1, best.2));
        }
    }
    seeds.sort_by(|a, b| b.0.total_cmp(&a.0));
    for &(h0, i, mut u, mut v) in seeds.iter().take(6) {
        let p = m.corners(i);
        let mut h = h0;
        let mut step = 1.0 / samples as f64;
        while step > 1e-9 {
            let mut moved = false;
            for (du, dv) in [
                (1.0, 0.0),
                (-1.0, 0.0),
                (0.0, 1.0),
                (0.0, -1.0),
                (1.0, -1.0),
                (-1.0, 1.0),
                (1.0, 1.0),
                (-1.0, -1.0),
            ] {
                let hn = eval(&p, u + du * step, v + dv * step);
                if hn > h {
                    h = hn;
                    u += du * step;
                    v += dv * step;
                    moved = true;
                    break;
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        top = top.max(h);
    }
    assert!(
        top <= got.z + 1e-9,
        "a sampled point needs {top}, got {}",
        got.z
    );
    if top.is_finite() {
        assert!(
            got.z - top < 1e-6,
            "refined samples reach {top}, drop says {}",
            got.z
        );
    }
}

#[test]
fn random_cross_check_against_brute_force_and_sampling() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let soup = random_soup(&mut rng, 120);
    let hemi = example_hemisphere(48);
    let terr = terrain(24, 20.0, terrain_height);
    for (mi, m) in [&soup, &hemi, &terr].into_iter().enumerate() {
        let bvh = Bvh::build(m);
        let b = m.bounds();
        for cutter in cutters() {
            let s = DropSurface::new(m, &bvh, DropCutter::new(&cutter).unwrap()).unwrap();
            for k in 0..400 {
                let axis = DVec2::new(
                    rng.range(b.min.x - 3.0, b.max.x + 3.0),
                    rng.range(b.min.y - 3.0, b.max.y + 3.0),
                );
                let fast = s.drop(axis);
                let slow = s.drop_brute_force(axis);
                assert_eq!(fast.is_some(), slow.is_some());
                if fast.is_some() {
                    assert!(
                        (fast.z - slow.z).abs() <= 1e-9,
                        "mesh {mi} {cutter:?} at {axis}: {} vs {}",
                        fast.z,
                        slow.z
                    );
                }
                if mi == 0 && k % 20 == 0 {
                    check_contact(m, &cutter, axis, &fast, 24);
                }
            }
        }
    }
}

#[test]
fn every_contact_kind_occurs_and_checks_out() {
    let mut rng = Rng(7);
    let m = random_soup(&mut rng, 60);
    let bvh = Bvh::build(&m);
    for cutter in cutters() {
        let s = DropSurface::new(&m, &bvh, DropCutter::new(&cutter).unwrap()).unwrap();
        let mut kinds = std::collections::HashSet::new();
        for _ in 0..300 {
            let axis = DVec2::new(rng.range(2.0, 18.0), rng.range(2.0, 18.0));
            let c = s.drop(axis);
            kinds.insert(c.kind);
        }
        assert!(kinds.contains(&ContactKind::Facet), "{cutter:?}: {kinds:?}");
        assert!(
            kinds.contains(&ContactKind::Edge) || kinds.contains(&ContactKind::Vertex),
            "{cutter:?}: {kinds:?}"
        );
        for _ in 0..3 {
            let axis = DVec2::new(rng.range(2.0, 18.0), rng.range(2.0, 18.0));
            check_contact(&m, &cutter, axis, &s.drop(axis), 16);
        }
    }
}

#[test]
fn batches_are_identical_for_any_thread_count() {
    let m = terrain(64, 30.0, terrain_height);
    let bvh = Bvh::build(&m);
    let s = DropSurface::new(&m, &bvh, DropCutter::new(&Cutter::bull(6.0, 1.0)).unwrap()).unwrap();
    let pts: Vec<DVec2> = (0..2000)
        .map(|i| DVec2::new((i % 50) as f64 * 0.6, (i / 50) as f64 * 0.7))
        .collect();
    let many = s.drop_many(&pts);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| s.drop_many(&pts));
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| s.drop_many(&pts));
    for i in 0..pts.len() {
        assert_eq!(many[i].z.to_bits(), one[i].z.to_bits());
        assert_eq!(many[i].z.to_bits(), three[i].z.to_bits());
        assert_eq!(many[i].z, s.drop(pts[i]).z);
    }
}

#[test]
fn stock_to_leave_grows_the_cutter_exactly() {
    // A 3 mm-radius ball leaving 1 mm is a 4 mm-radius ball lifted by 1 mm: 1 mm above the
    // dome's top and 1 mm above the base.
    let m = example_hemisphere(128);
    let bvh = Bvh::build(&m);
    let base = DropCutter::new(&Cutter::ball(6.0)).unwrap();
    let (grown, lift, exact) = base.with_stock(1.0);
    assert!(exact);
    let s = DropSurface::new(&m, &bvh, grown).unwrap();
    let z = s.drop(DVec2::ZERO).z + lift;
    assert!((z - (25.0 + 1.0)).abs() < 1e-9, "{z}");
    let z = s.drop(DVec2::new(25.0, 0.0)).z + lift;
    assert!((z - 6.0).abs() < 1e-9, "{z}");
}

/// The example model `examples/NAME` is exactly what the generator writes for `mesh`
/// (set SWARF_REGENERATE=1 to rewrite it), and loads back closed.
fn assert_example_is_generated(name: &str, mesh: &swarf::geom::Mesh) {
    let mut bytes = Vec::new();
    swarf::geom::stl::write_binary(mesh, &mut bytes).unwrap();
    let path = example_dir().join(name);
    if std::env::var_os("SWARF_REGENERATE").is_some() {
        std::fs::write(&path, &bytes).unwrap();
    }
    let stored = std::fs::read(&path).unwrap_or_else(|e| panic!("examples/{name}: {e}"));
    assert!(
        stored == bytes,
        "examples/{name} differs from the generator's output"
    );
    let loaded = swarf::geom::load_mesh(&path, 1.0).unwrap();
    assert_eq!(loaded.triangles.len(), mesh.triangles.len());
    assert!(swarf::geom::validate::report(&loaded).watertight);
}

#[test]
fn example_hemisphere_stl_is_generated() {
    assert_example_is_generated("hemisphere.stl", &example_hemisphere(192));
}

fn example_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples")
}

/// The example job with lighter parameters, so the test stays quick.
fn light_job() -> swarf::job::Job {
    let text = std::fs::read_to_string(example_dir().join("hemisphere_finish.toml")).unwrap();
    let text = text
        .replace(
            "scallop = 0.01\nmax_slope = 50.0",
            "stepover = 2.5\nsample = 0.75\nmax_slope = 50.0",
        )
        .replace(
            "scallop = 0.01\ntop_z = 19.2",
            "stepdown = 1.5\ntop_z = 19.2",
        )
        .replace("sample = 0.25", "sample = 0.4");
    swarf::job::Job::parse(&text, &example_dir().join("light.toml")).unwrap()
}

/// The feed moves of a section as (from, to) pairs.
fn feeds(s: &swarf::toolpath::Section) -> Vec<(DVec3, DVec3)> {
    let mut out = Vec::new();
    let mut pos: Option<DVec3> = None;
    for m in &s.moves {
        if let swarf::toolpath::Move::Linear { to, .. } = m {
            if let Some(p) = pos {
                out.push((p, *to));
            }
        }
        if let Some(t) = m.target() {
            pos = Some(t);
        }
    }
    out
}

#[test]
fn example_job_finishes_the_hemisphere_with_raster_and_waterline() {
    let job = light_job();
    let out = job.run(&swarf::progress::Progress::none()).unwrap();
    assert_eq!(out.reports.len(), 2);
    let mesh = job.model.as_ref().unwrap();
    let bvh = Bvh::build(mesh);
    let s = DropSurface::new(mesh, &bvh, DropCutter::new(&Cutter::ball(6.0)).unwrap()).unwrap();
    let sag = dome_sag(mesh, DVec3::new(0.0, 0.0, 5.0), 20.0) + 1e-5; // f32 STL vertices
    let retract = job.heights.retract_z;

    // Raster: every point of a pass is an exact cutter location, within the sphere's
    // closed form, and no straight move between two of them cuts into the part.
    let raster = &out.toolpath.sections[0];
    let moves = feeds(raster);
    assert!(moves.len() > 500, "{} raster moves", moves.len());
    let mut checked = 0;
    for (a, b) in &moves {
        if a.z >= retract - 1e-9 || b.z >= retract - 1e-9 || a.truncate() == b.truncate() {
            continue; // a descent: fed from the stock top, then plunged
        }
        let z = s.drop(b.truncate()).z;
        assert!(
            (z - b.z).abs() < 1e-9,
            "raster point {b} off the surface ({z})"
        );
        let r = b.truncate().length();
        assert!(b.z <= closed_form(true, 3.0, 20.0, r) + 1e-9);
        assert!(
            b.z >= closed_form(true, 3.0, 20.0 - sag, r) - 1e-9,
            "{b} vs {}",
            closed_form(true, 3.0, 20.0 - sag, r)
        );
        for k in 1..16 {
            let q = a.lerp(*b, k as f64 / 16.0);
            let cl = s.drop(q.truncate()).z;
            assert!(
                cl <= q.z + job.tolerances.chordal + 1e-9,
                "gouge {} at {q}",
                cl - q.z
            );
        }
        checked += 1;
    }
    assert!(checked > 500);

    // Waterline: closed loops top-down, arc-fitted, whose every point is where a 3 mm ball
    // touches the sphere at that level: horizontal radius √(23² − (z − 2)²), within the
    // chordal plus the arc-fit tolerance.
    let wl = &out.toolpath.sections[1];
    let mut last_z = f64::INFINITY;
    let (mut arcs, mut points) = (0, 0);
    let mut pos: Option<DVec3> = None;
    let tol = job.tolerances.chordal + job.tolerances.arc_fit;
    for (k, m) in wl.moves.iter().enumerate() {
        // A link between loops of a level runs above it (fed, under the stock top) and
        // is followed by a descent straight down.
        let link = m.target().is_some_and(|t| {
            wl.moves
                .get(k + 1)
                .and_then(|n| n.target())
                .is_some_and(|n| n.truncate() == t.truncate() && n.z < t.z)
        });
        let samples: Vec<DVec3> = match (m, pos) {
            _ if link => Vec::new(),
            (swarf::toolpath::Move::Linear { to, .. }, Some(p)) => {
                (1..=4).map(|k| p.lerp(*to, k as f64 / 4.0)).collect()
            }
            (
                swarf::toolpath::Move::Arc {
                    to,
                    center,
                    plane,
                    dir,
                    extra_turns,
                    ..
                },
                Some(p),
            ) => {
                arcs += 1;
                let g =
                    swarf::toolpath::ArcGeometry::new(p, *to, *center, *plane, *dir, *extra_turns);
                (1..=16).map(|k| g.point_at(k as f64 / 16.0)).collect()
            }
            _ => Vec::new(),
        };
        let level = pos.is_some_and(|p| m.target().is_some_and(|t| (t.z - p.z).abs() < 1e-12));
        if let Some(t) = m.target() {
            pos = Some(t);
        }
        if !level || samples.is_empty() || samples[0].z >= retract - 1e-9 {
            continue; // rapids, plunges and links between levels
        }
        let z = samples[0].z;
        assert!(z <= last_z + 1e-12, "levels must go down");
        last_z = z;
        assert!((5.0 - 1e-9..=19.2 + 1e-9).contains(&z));
        let hi = (23.0f64.powi(2) - (z - 2.0).powi(2)).sqrt();
        let lo = ((23.0 - sag).powi(2) - (z - 2.0).powi(2)).sqrt();
        for q in samples {
            let rho = q.truncate().length();
            assert!(
                rho <= hi + tol && rho >= lo - tol,
                "z {z}: ρ {rho} not in [{lo}, {hi}]"
            );
            points += 1;
        }
    }
    assert!(
        points > 100 && arcs > 10,
        "{points} waterline points, {arcs} arcs"
    );
    assert!(last_z <= 5.0 + 1e-9, "the lowest level is the block's top");
}

/// The waterline's grid settles whole blocks by grown and shrunk cutters and asks only
/// the rest: every answer must be the one asking at that very point gives, for every
/// cutter shape, on a dome (a smooth boundary) and a random soup (thin slivers, vertical
/// faces, small holes between triangles), at levels through and above the parts.
#[test]
fn waterline_grid_by_blocks_answers_as_every_point_asked() {
    use swarf::cam::waterline::cut_grid;
    let mut rng = Rng(0x005e_ed0f_b10c);
    let meshes = [example_hemisphere(48), random_soup(&mut rng, 300)];
    for m in &meshes {
        let bvh = Bvh::build(m);
        for c in cutters() {
            let s = DropSurface::new(m, &bvh, DropCutter::new(&c).unwrap()).unwrap();
            for (z, sample) in [(3.0, 0.3), (9.5, 0.45), (15.0, 0.25)] {
                let origin = DVec2::new(-27.0, -26.0);
                let (nx, ny) = (((60.0 / sample) as usize), ((58.0 / sample) as usize));
                let got = cut_grid(&s, z, origin, nx, ny, sample);
                let mut wrong = 0;
                let mut inside = 0;
                for j in 0..ny {
                    for i in 0..nx {
                        let p = origin + DVec2::new(i as f64 * sample, j as f64 * sample);
                        let want = s.cuts_at(p, z);
                        inside += usize::from(want);
                        wrong += usize::from(got[j * nx + i] != want);
                    }
                }
                assert_eq!(wrong, 0, "{c:?} at z {z}, sample {sample}");
                if z < 10.0 {
                    assert!(inside > 0, "the level cuts somewhere: {c:?} z {z}");
                }
            }
        }
    }
}

#[test]
fn waterline_loops_are_closed_circles_with_material_on_the_right() {
    use swarf::cam::waterline::level_loops;
    let m = example_hemisphere(128);
    let bvh = Bvh::build(&m);
    let s = DropSurface::new(&m, &bvh, DropCutter::new(&Cutter::flat(4.0)).unwrap()).unwrap();
    // A flat cutter of radius 2 at tip z = 15 touches the sphere's circle of radius
    // √(400 − 100) with its rim: the axis runs on the circle of radius √300 + 2.
    let loops = level_loops(&s, 15.0, 0.2, 0.005);
    assert_eq!(loops.len(), 1);
    let want = 300f64.sqrt() + 2.0;
    let area: f64 = {
        let l = &loops[0];
        (0..l.len())
            .map(|i| l[i].perp_dot(l[(i + 1) % l.len()]))
            .sum::<f64>()
            * 0.5
    };
    assert!(area > 0.0, "material on the left of the raw loop");
    for q in &loops[0] {
        assert!((q.length() - want).abs() < 0.02, "{} vs {want}", q.length());
    }
    assert!(level_loops(&s, 25.5, 0.2, 0.005).is_empty());
}

#[test]
fn bad_operation_parameters_are_errors_not_panics() {
    let text = std::fs::read_to_string(example_dir().join("hemisphere_finish.toml")).unwrap();
    for (from, to) in [
        ("angle = 45.0", "angle = 45.0\nwobble = 1"),
        ("scallop = 0.01\nmax_slope = 50.0", "stepover = 100.0"),
        (
            "scallop = 0.01\nmax_slope = 50.0",
            "scallop = 0.01\nstepover = 1.0",
        ),
        ("max_slope = 50.0", "max_slope = 120.0"),
        ("sample = 0.25", "sample = -1.0"),
        ("bottom_z = 5.0", "bottom_z = 50.0"),
    ] {
        let t = text.replacen(from, to, 1);
        let job = swarf::job::Job::parse(&t, &example_dir().join("bad.toml")).unwrap();
        let e = job.run(&swarf::progress::Progress::none()).unwrap_err();
        assert!(e.location.line.is_some(), "{e}");
    }
}

#[test]
fn surface_command_writes_the_grid() {
    let dir = std::env::temp_dir().join(format!("swarf-cam3d-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("hemi.stl");
    let mesh = example_hemisphere(64);
    let mut f = std::fs::File::create(&model).unwrap();
    swarf::geom::stl::write_binary(&mesh, &mut f).unwrap();
    drop(f);
    let csv = dir.join("cl.csv");
    let exe = env!("CARGO_BIN_EXE_swarf");
    let run = |args: &[&str]| std::process::Command::new(exe).args(args).output().unwrap();
    let o = run(&[
        "surface",
        model.to_str().unwrap(),
        "--cutter",
        "bull",
        "--diameter",
        "6",
        "--corner-radius",
        "1",
        "--step",
        "0.7",
        "--bounds",
        "-10,-5.5,10,5",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,y,z"));
    let rows: Vec<[f64; 3]> = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|t| t.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    // x = -10 + 0.7 i ≤ 10: 29 columns; y = -5.5 + 0.7 j ≤ 5: 16 rows.
    assert_eq!(rows.len(), 29 * 16);
    let loaded = swarf::geom::load_mesh(&model, 1.0).unwrap();
    let bvh = Bvh::build(&loaded);
    let s = DropSurface::new(
        &loaded,
        &bvh,
        DropCutter::new(&Cutter::bull(6.0, 1.0)).unwrap(),
    )
    .unwrap();
    for (k, r) in rows.iter().enumerate() {
        let (i, j) = (k % 29, k / 29);
        assert!((r[0] - (-10.0 + 0.7 * i as f64)).abs() < 1e-6);
        assert!((r[1] - (-5.5 + 0.7 * j as f64)).abs() < 1e-6);
        let z = s.drop(DVec2::new(r[0], r[1])).z;
        assert!((r[2] - z).abs() < 1e-6, "{r:?} vs {z}");
    }
    // Bad input: a message and exit status 1, never a panic.
    for args in [
        vec!["--cutter", "bull", "--diameter", "6", "--step", "1"],
        vec!["--cutter", "vbit", "--diameter", "6", "--step", "1"],
        vec!["--cutter", "ball", "--diameter", "6", "--step", "0"],
        vec![
            "--cutter",
            "ball",
            "--diameter",
            "6",
            "--step",
            "1",
            "--bounds",
            "1,2,3",
        ],
        vec!["--cutter", "spoon", "--diameter", "6", "--step", "1"],
    ] {
        let mut a = vec!["surface", model.to_str().unwrap()];
        a.extend(args);
        a.extend(["--csv", csv.to_str().unwrap()]);
        let o = run(&a);
        assert_eq!(o.status.code(), Some(1), "{a:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("error"));
    }
    let o = run(&[
        "surface",
        "/nonexistent.stl",
        "--cutter",
        "ball",
        "--diameter",
        "6",
        "--step",
        "1",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn example_terrain_stl_is_generated() {
    assert_example_is_generated("terrain.stl", &swarf::geom::generate::example_terrain());
}
