//! Foundation tests: mesh loaders and their bad inputs, the validity report, transforms,
//! tool profiles, machine and job files, and the `swarf info` command.

use std::path::{Path, PathBuf};
use swarf::geom::mesh::{box_mesh, sphere_mesh};
use swarf::geom::transform::{anchor_to_origin, Anchor, Axis};
use swarf::geom::{load_mesh_bytes, obj, stl, validate, DVec3, Mesh, Transform};
use swarf::job::Job;
use swarf::machine::Machine;
use swarf::tool::{Cutter, ToolLibrary};
use swarf::ErrorKind;

fn binary_stl(m: &Mesh) -> Vec<u8> {
    let mut v = Vec::new();
    stl::write_binary(m, &mut v).unwrap();
    v
}

fn ascii_stl(m: &Mesh) -> Vec<u8> {
    let mut v = Vec::new();
    stl::write_ascii(m, "part", &mut v).unwrap();
    v
}

fn obj_text(m: &Mesh) -> Vec<u8> {
    let mut v = Vec::new();
    obj::write(m, &mut v).unwrap();
    v
}

fn load(bytes: &[u8], name: &str) -> swarf::Result<Mesh> {
    load_mesh_bytes(bytes, Path::new(name))
}

/// A torus (genus 1) with `n` × `m` quads, outward normals.
fn torus(big_r: f64, r: f64, n: usize, m: usize) -> Mesh {
    let mut v = Vec::new();
    for i in 0..n {
        let u = std::f64::consts::TAU * i as f64 / n as f64;
        for j in 0..m {
            let w = std::f64::consts::TAU * j as f64 / m as f64;
            v.push(DVec3::new(
                (big_r + r * w.cos()) * u.cos(),
                (big_r + r * w.cos()) * u.sin(),
                r * w.sin(),
            ));
        }
    }
    let id = |i: usize, j: usize| ((i % n) * m + j % m) as u32;
    let mut t = Vec::new();
    for i in 0..n {
        for j in 0..m {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh::new(v, t)
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-foundation-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

// ---------------------------------------------------------------- loaders

#[test]
fn binary_stl_round_trip_welds_corners() {
    let b = box_mesh(DVec3::ZERO, DVec3::new(10.0, 20.0, 30.0));
    let m = load(&binary_stl(&b), "box.stl").unwrap();
    assert_eq!(m.triangles.len(), 12);
    assert_eq!(m.vertices.len(), 8);
    assert!((m.volume() - 6000.0).abs() < 1e-9);
    assert!(validate::report(&m).watertight);
}

#[test]
fn binary_stl_whose_header_says_solid_is_still_binary() {
    let b = box_mesh(DVec3::ZERO, DVec3::ONE);
    let mut bytes = binary_stl(&b);
    bytes[..10].copy_from_slice(b"solid part");
    let m = load(&bytes, "box.stl").unwrap();
    assert_eq!(m.triangles.len(), 12);
}

#[test]
fn ascii_stl_round_trip() {
    let s = sphere_mesh(DVec3::new(1.0, 2.0, 3.0), 5.0, 24);
    let m = load(&ascii_stl(&s), "sphere.stl").unwrap();
    assert_eq!(m.triangles.len(), s.triangles.len());
    assert_eq!(m.vertices.len(), s.vertices.len());
    assert!((m.volume() - s.volume()).abs() < 1e-6 * s.volume());
}

#[test]
fn obj_round_trip_and_polygons_and_objects() {
    let b = box_mesh(DVec3::ZERO, DVec3::new(2.0, 2.0, 2.0));
    let m = load(&obj_text(&b), "box.obj").unwrap();
    assert!((m.volume() - 8.0).abs() < 1e-12);
    // A quad face, negative indices, and a second object: all merged and triangulated.
    let text = "o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\no b\nv 5 0 0\nv 6 0 0\nv 6 1 0\nf -3 -2 -1\n";
    let m = load(text.as_bytes(), "two.obj").unwrap();
    assert_eq!(m.triangles.len(), 3);
    assert!((m.area() - 1.5).abs() < 1e-12);
}

#[test]
fn obj_with_texture_and_normal_indices() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\n";
    let m = load(text.as_bytes(), "t.obj").unwrap();
    assert_eq!(m.triangles.len(), 1);
}

#[test]
fn inch_models_scale_to_mm() {
    let d = tmp_dir("inch");
    let p = d.join("cube.stl");
    std::fs::write(&p, binary_stl(&box_mesh(DVec3::ZERO, DVec3::ONE))).unwrap();
    let m = swarf::geom::load_mesh(&p, 25.4).unwrap();
    assert!((m.bounds().max.x - 25.4).abs() < 1e-12);
}

#[test]
fn large_binary_stl_streams_from_disk() {
    let d = tmp_dir("stream");
    let p = d.join("sphere.stl");
    let s = sphere_mesh(DVec3::ZERO, 10.0, 200);
    std::fs::write(&p, binary_stl(&s)).unwrap();
    let m = swarf::geom::load_mesh(&p, 1.0).unwrap();
    assert_eq!(m.triangles.len(), s.triangles.len());
    assert_eq!(m.vertices.len(), s.vertices.len());
}

/// A closed solid under a height field on a regular grid of `step` (n × n cells, walls,
/// a bottom fan): (n + 1)² top vertices, 4n bottom ones and the bottom's centre.
fn grid_solid(n: usize, step: f64) -> Mesh {
    let mut b = swarf::geom::MeshBuilder::new(1e-9);
    let top = |i: usize, j: usize| {
        let (x, y) = (i as f64 * step, j as f64 * step);
        DVec3::new(x, y, 5.0 + (x * 0.7).sin() * (y * 0.5).cos())
    };
    for j in 0..n {
        for i in 0..n {
            b.add_triangle(top(i, j), top(i + 1, j), top(i + 1, j + 1));
            b.add_triangle(top(i, j), top(i + 1, j + 1), top(i, j + 1));
        }
    }
    let ring: Vec<(usize, usize)> = (0..n)
        .map(|i| (i, 0))
        .chain((0..n).map(|j| (n, j)))
        .chain((1..=n).rev().map(|i| (i, n)))
        .chain((1..=n).rev().map(|j| (0, j)))
        .collect();
    let floor = |p: DVec3| DVec3::new(p.x, p.y, 0.0);
    let centre = DVec3::new(n as f64 * step / 2.0, n as f64 * step / 2.0, 0.0);
    for k in 0..ring.len() {
        let (i0, j0) = ring[k];
        let (i1, j1) = ring[(k + 1) % ring.len()];
        let (t0, t1) = (top(i0, j0), top(i1, j1));
        b.add_triangle(floor(t0), floor(t1), t1);
        b.add_triangle(floor(t0), t1, t0);
        b.add_triangle(centre, floor(t1), floor(t0));
    }
    b.finish()
}

/// The STL bytes of `m` with its triangles in a shuffled order.
fn shuffled_stl(m: &Mesh, seed: u64) -> Vec<u8> {
    let mut t = m.triangles.clone();
    let mut s = seed;
    for i in (1..t.len()).rev() {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        t.swap(i, (s >> 33) as usize % (i + 1));
    }
    binary_stl(&Mesh::new(m.vertices.clone(), t))
}

fn assert_same_solid(a: &validate::MeshReport, b: &validate::MeshReport, what: &str) {
    let rel = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs());
    assert!(rel(a.volume_mm3, b.volume_mm3), "{what}: volume");
    assert!(rel(a.area_mm2, b.area_mm2), "{what}: area");
    let strip = |r: &validate::MeshReport| {
        let mut r = r.clone();
        r.volume_mm3 = 0.0;
        r.area_mm2 = 0.0;
        for s in &mut r.shell_details {
            s.volume_mm3 = 0.0;
        }
        r
    };
    assert_eq!(strip(a), strip(b), "{what}");
}

#[test]
fn grid_aligned_stl_loads_the_same_mesh_for_any_thread_count_and_triangle_order() {
    // More triangles than two read batches (2^16), so batches meet in the weld.
    let n = 260;
    let solid = grid_solid(n, 0.1);
    let expected_vertices = (n + 1) * (n + 1) + 4 * n + 1;
    assert_eq!(solid.vertices.len(), expected_vertices);
    let bytes = binary_stl(&solid);
    let in_pool = |threads: usize, bytes: &[u8]| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| load(bytes, "grid.stl").unwrap())
    };
    let one = in_pool(1, &bytes);
    assert_eq!(one.vertices.len(), expected_vertices);
    assert_eq!(one.triangles.len(), 2 * n * n + 12 * n);
    let report = validate::report(&one);
    assert!(report.watertight && report.genus == 0, "{report:?}");
    for threads in [2, 4] {
        assert_eq!(in_pool(threads, &bytes), one, "{threads} threads");
    }
    for seed in [1, 2] {
        let shuffled = in_pool(2, &shuffled_stl(&solid, seed));
        assert_eq!(shuffled.vertices.len(), expected_vertices);
        assert_same_solid(&validate::report(&shuffled), &report, "shuffled");
    }
}

// ---------------------------------------------------------------- bad input

#[test]
fn header_declaring_more_triangles_than_the_file_holds() {
    let b = box_mesh(DVec3::ZERO, DVec3::ONE);
    let mut bytes = binary_stl(&b);
    bytes.truncate(bytes.len() - 30);
    // Keep it binary-looking: not "solid", not text.
    let e = load(&bytes, "cut.stl").unwrap_err();
    assert_eq!(e.kind, ErrorKind::Parse);
    assert!(e.message.contains("declares 12 triangles"), "{e}");
    assert_eq!(e.location.byte, Some(80));
    assert_eq!(e.location.file.as_deref(), Some(Path::new("cut.stl")));
}

#[test]
fn header_declaring_two_billion_triangles_allocates_nothing() {
    let mut bytes = vec![0u8; 84 + 50];
    bytes[80..84].copy_from_slice(&2_000_000_000u32.to_le_bytes());
    let e = load(&bytes, "huge.stl").unwrap_err();
    assert!(e.message.contains("2000000000"), "{e}");
}

#[test]
fn ascii_stl_missing_endloop_names_the_line() {
    let text = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendfacet\nendsolid x\n";
    let e = load(text.as_bytes(), "bad.stl").unwrap_err();
    assert_eq!(e.location.line, Some(7), "{e}");
    assert!(e.message.contains("endloop"), "{e}");
}

#[test]
fn ascii_stl_truncated_mid_facet() {
    let text = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n";
    let e = load(text.as_bytes(), "trunc.stl").unwrap_err();
    assert!(e.message.contains("ends inside"), "{e}");
}

#[test]
fn nan_and_infinite_coordinates_are_refused() {
    let text = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex nan 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid\n";
    let e = load(text.as_bytes(), "nan.stl").unwrap_err();
    assert_eq!(e.location.line, Some(5));
    let mut bytes = binary_stl(&box_mesh(DVec3::ZERO, DVec3::ONE));
    let off = 84 + 50 * 3 + 12 + 4; // triangle 3, first corner, y
    bytes[off..off + 4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    let e = load(&bytes, "inf.stl").unwrap_err();
    assert!(e.message.contains("triangle 3"), "{e}");
    assert_eq!(e.location.byte, Some(off as u64 - 4)); // the corner's first coordinate
    let e = load(b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "inf.obj").unwrap_err();
    assert_eq!(e.location.line, Some(1));
}

#[test]
fn empty_and_foreign_files() {
    let e = load(b"", "empty.stl").unwrap_err();
    assert!(e.message.contains("empty"), "{e}");
    let e = load(b"PK\x03\x04 this is a zip file, not a mesh", "model.3mf").unwrap_err();
    assert!(e.message.contains("neither STL"), "{e}");
    let e = load(b"hello", "short.stl").unwrap_err();
    assert!(e.message.contains("84-byte header"), "{e}");
}

#[test]
fn obj_face_indexing_missing_vertex_names_the_line() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n";
    let e = load(text.as_bytes(), "bad.obj").unwrap_err();
    assert_eq!(e.location.line, Some(5));
    assert!(e.message.contains("vertex 9"), "{e}");
    let e = load(b"v 0 0 0\nf 1 -5 1\n", "neg.obj").unwrap_err();
    assert_eq!(e.location.line, Some(2));
    let e = load(b"v 0 0 0\nv 1 0 0\nf 1 2\n", "two.obj").unwrap_err();
    assert!(e.message.contains("at least three"), "{e}");
}

// ---------------------------------------------------------------- validity report

#[test]
fn closed_box_and_sphere_are_genus_zero() {
    for m in [
        box_mesh(DVec3::ZERO, DVec3::ONE),
        sphere_mesh(DVec3::ZERO, 3.0, 32),
    ] {
        let r = validate::report(&m);
        assert!(r.watertight);
        assert_eq!((r.shells, r.euler_characteristic, r.genus), (1, 2, 0));
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    }
}

#[test]
fn torus_is_genus_one() {
    let t = torus(10.0, 3.0, 48, 24);
    let r = validate::report(&t);
    assert!(r.watertight);
    assert_eq!((r.euler_characteristic, r.genus), (0, 1));
    let exact = 2.0 * std::f64::consts::PI.powi(2) * 10.0 * 9.0;
    assert!((r.volume_mm3 - exact).abs() < 0.02 * exact);
}

#[test]
fn two_shells_are_counted_apart() {
    let mut m = box_mesh(DVec3::ZERO, DVec3::ONE);
    m.append(&torus(10.0, 2.0, 16, 8));
    let r = validate::report(&m);
    assert_eq!(r.shells, 2);
    assert_eq!(r.euler_characteristic, 2);
    assert_eq!(r.genus, 1);
}

#[test]
fn open_mesh_reports_its_boundary_loop() {
    let mut m = box_mesh(DVec3::ZERO, DVec3::ONE);
    m.triangles.truncate(11);
    let r = validate::report(&m);
    assert!(!r.watertight);
    assert_eq!(r.boundary_edges, 3);
    assert_eq!(r.boundary_loops, 1);
    assert!(r.warnings.iter().any(|w| w.contains("open")));
    assert_eq!(r.shell_details[0].genus, None);
}

#[test]
fn non_manifold_edge_is_found() {
    let mut m = box_mesh(DVec3::ZERO, DVec3::ONE);
    // A fin on the edge between vertices 0 and 1.
    m.vertices.push(DVec3::new(0.5, -1.0, -1.0));
    m.triangles.push([0, 1, 8]);
    let r = validate::report(&m);
    assert_eq!(r.non_manifold_edges, 1);
    assert!(!r.watertight);
}

#[test]
fn flipped_triangle_is_inconsistent() {
    let mut m = box_mesh(DVec3::ZERO, DVec3::ONE);
    m.triangles[0].swap(1, 2);
    let r = validate::report(&m);
    assert_eq!(r.inconsistent_edges, 3);
    assert!(!r.watertight);
}

#[test]
fn degenerate_and_duplicate_triangles() {
    let mut m = box_mesh(DVec3::ZERO, DVec3::ONE);
    m.triangles.push([0, 0, 1]);
    m.triangles.push(m.triangles[2]);
    m.vertices.push(DVec3::new(0.5, 0.0, 0.0)); // collinear with 0 and 1
    m.triangles.push([0, 1, 8]);
    let r = validate::report(&m);
    assert_eq!(r.degenerate_triangles, 2);
    assert_eq!(r.duplicate_triangles, 1);
}

#[test]
fn inward_facing_mesh_has_negative_volume_and_a_warning() {
    let mut m = box_mesh(DVec3::ZERO, DVec3::ONE);
    for t in &mut m.triangles {
        t.swap(1, 2);
    }
    let r = validate::report(&m);
    assert!(r.volume_mm3 < 0.0);
    assert!(r.warnings.iter().any(|w| w.contains("inwards")));
}

// ---------------------------------------------------------------- transforms

#[test]
fn rotations_and_mirrors_keep_volume() {
    let b = box_mesh(DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0));
    for t in [
        Transform::rotation(Axis::X, 90.0),
        Transform::rotation(Axis::Y, 37.0),
        Transform::mirror(Axis::Y),
        Transform::rotation(Axis::Z, 90.0).then(&Transform::mirror(Axis::X)),
    ] {
        let mut m = b.clone();
        m.transform(&t.matrix);
        assert!((m.volume() - 6.0).abs() < 1e-9, "{t:?}");
        assert!(validate::report(&m).watertight);
    }
    let mut m = b.clone();
    m.transform(&Transform::rotation(Axis::X, 90.0).matrix);
    let bb = m.bounds();
    assert_eq!(bb.min, DVec3::new(0.0, -3.0, 0.0));
    assert_eq!(bb.max, DVec3::new(1.0, 0.0, 2.0));
}

#[test]
fn place_on_stock_puts_the_chosen_corner_at_zero() {
    let t = anchor_to_origin(
        DVec3::new(10.0, 20.0, 0.0),
        DVec3::new(30.0, 60.0, 25.0),
        [Anchor::Min, Anchor::Min, Anchor::Max],
    );
    assert_eq!(t.apply(DVec3::new(10.0, 20.0, 25.0)), DVec3::ZERO);
    let t = anchor_to_origin(
        DVec3::ZERO,
        DVec3::new(30.0, 60.0, 25.0),
        [Anchor::Center, Anchor::Center, Anchor::Min],
    );
    assert_eq!(t.apply(DVec3::new(15.0, 30.0, 0.0)), DVec3::ZERO);
    assert_eq!(t.inverse().apply(DVec3::ZERO), DVec3::new(15.0, 30.0, 0.0));
}

// ---------------------------------------------------------------- tools

#[test]
fn tool_profiles_match_their_geometry() {
    let bull = Cutter::bull(10.0, 2.0);
    assert_eq!(bull.height_at(3.0), Some(0.0));
    assert!((bull.height_at(5.0).unwrap() - 2.0).abs() < 1e-12);
    assert!((bull.height_at(4.0).unwrap() - (2.0 - 3f64.sqrt())).abs() < 1e-12);
    let drill = Cutter::drill(10.0, 90.0);
    assert!((drill.height_at(5.0).unwrap() - 5.0).abs() < 1e-12);
    let v = swarf::tool::Cutter::new(
        swarf::tool::CutterShape::VBit {
            included_angle: 60.0,
            tip_diameter: 1.0,
        },
        6.0,
    );
    assert_eq!(v.height_at(0.5), Some(0.0));
    assert!((v.height_at(3.0).unwrap() - 2.5 / 30f64.to_radians().tan()).abs() < 1e-12);
    assert_eq!(Cutter::flat(6.0).height_at(3.0), Some(0.0));
    assert_eq!(Cutter::flat(6.0).height_at(3.5), None);
    for c in [Cutter::flat(6.0), Cutter::ball(6.0), bull, drill, v] {
        // Profiles rise monotonically from the tip.
        let mut last = -1.0;
        for i in 0..=100 {
            let h = c.height_at(c.radius() * i as f64 / 100.0).unwrap();
            assert!(h >= last);
            last = h;
        }
    }
}

#[test]
fn short_cutter_forms() {
    assert_eq!(
        Cutter::parse_short("bull:6:1").unwrap(),
        Cutter::bull(6.0, 1.0)
    );
    assert_eq!(
        Cutter::parse_short("vbit:6:90").unwrap(),
        Cutter::vbit(6.0, 90.0)
    );
    assert!(Cutter::parse_short("bull:6:4").is_err());
    assert!(Cutter::parse_short("saw:6").is_err());
    assert!(Cutter::parse_short("flat:x").is_err());
}

#[test]
fn tool_library_parses_and_rejects_bad_tools() {
    let lib = ToolLibrary::parse(
        "[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = 6\nfeed = 800\n\n[[tool]]\nnumber = 2\nkind = \"ball\"\ndiameter = 3\nstepover = 0.3\n",
        None,
    )
    .unwrap();
    assert_eq!(lib.tools.len(), 2);
    assert_eq!(lib.get(1).unwrap().cutting.feed, 800.0);
    assert_eq!(lib.get(2).unwrap().cutting.stepover, 0.3);

    let dup = "[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = 6\n\n[[tool]]\nnumber = 1\nkind = \"ball\"\ndiameter = 3\n";
    let e = ToolLibrary::parse(dup, Some(Path::new("tools.toml"))).unwrap_err();
    assert!(e.message.contains("used twice"), "{e}");
    assert_eq!(e.location.line, Some(6));

    let unknown = "[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = 6\ncolour = \"red\"\n";
    let e = ToolLibrary::parse(unknown, Some(Path::new("tools.toml"))).unwrap_err();
    assert!(e.message.contains("colour"), "{e}");
    assert_eq!(e.location.line, Some(5));

    let wrong = "[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = \"six\"\n";
    let e = ToolLibrary::parse(wrong, None).unwrap_err();
    assert_eq!(e.location.line, Some(4), "{e}");

    let bad_bull = "[[tool]]\nnumber = 3\nkind = \"bull\"\ndiameter = 6\n";
    let e = ToolLibrary::parse(bad_bull, None).unwrap_err();
    assert!(e.message.contains("corner_radius"), "{e}");
}

// ---------------------------------------------------------------- machines

#[test]
fn machines_ship_four_classes() {
    let ids: Vec<_> = swarf::machine::BUILTIN.iter().map(|(id, _)| *id).collect();
    assert!(ids.len() >= 4);
    let m = Machine::load("grbl-3018").unwrap();
    assert_eq!(m.serial.unwrap().rx_buffer, 128);
    assert!(!m.has_tool_changer());
    let vmc = Machine::load("fanuc-vmc").unwrap();
    assert!(vmc.has_tool_changer());
    let router = Machine::load("grblhal-router-800").unwrap();
    let (lo, hi) = router.envelope();
    assert!((hi - lo).x >= 800.0 && (hi - lo).z >= 100.0);
}

#[test]
fn machine_file_errors_name_the_line() {
    let text = swarf::machine::BUILTIN[0].1.replace(
        "junction_deviation = 0.01",
        "junction_deviation = 0.01\nturbo = true",
    );
    let e = Machine::parse(&text, "x", Some(Path::new("m.toml"))).unwrap_err();
    assert!(e.message.contains("turbo"), "{e}");
    assert!(e.location.line.is_some());
    let text = swarf::machine::BUILTIN[0]
        .1
        .replace("min = -300.0", "min = 10.0");
    let e = Machine::parse(&text, "x", None).unwrap_err();
    assert!(e.message.contains("axis x"), "{e}");
    let e = Machine::load("no-such-machine").unwrap_err();
    assert!(e.hint.as_deref().unwrap().contains("grbl-3018"));
}

// ---------------------------------------------------------------- jobs

fn write_job(dir: &Path, job: &str) -> PathBuf {
    std::fs::write(
        dir.join("part.stl"),
        binary_stl(&box_mesh(
            DVec3::new(-40.0, -30.0, 0.0),
            DVec3::new(40.0, 30.0, 25.0),
        )),
    )
    .unwrap();
    let p = dir.join("job.toml");
    std::fs::write(&p, job).unwrap();
    p
}

const JOB: &str = r#"
name = "block"
model = "part.stl"
machine = "grbl-3018"

[[tool]]
number = 1
kind = "flat"
diameter = 6

[[tool]]
number = 2
kind = "drill"
diameter = 5

[stock]
margin = [5, 5, 1]

[origin]
x = "left"
y = "front"
z = "top"

[[operation]]
kind = "laser_engrave"
tool = 1
"#;

#[test]
fn job_places_model_and_stock_in_work_coordinates() {
    let d = tmp_dir("job");
    let job = Job::load(&write_job(&d, JOB)).unwrap();
    let sb = job.stock.bounds();
    assert_eq!(sb.min, DVec3::new(0.0, 0.0, -26.0));
    assert_eq!(sb.max, DVec3::new(90.0, 70.0, 0.0));
    let mb = job.model.as_ref().unwrap().bounds();
    assert_eq!(mb.min, DVec3::new(5.0, 5.0, -26.0));
    assert_eq!(mb.max, DVec3::new(85.0, 65.0, -1.0));
    assert_eq!(job.heights.clearance_z, 10.0);
    assert_eq!(job.tools.tools.len(), 2);
    assert_eq!(job.operations[0].line, 24);
    // The setup transform maps model points to where the model now is.
    assert_eq!(
        job.setup.apply(DVec3::new(-40.0, -30.0, 25.0)),
        DVec3::new(5.0, 5.0, -1.0)
    );
}

#[test]
fn job_with_unknown_operation_kind_names_it() {
    let d = tmp_dir("unknown-op");
    let job = Job::load(&write_job(&d, JOB)).unwrap();
    let e = job.run(&swarf::progress::Progress::none()).unwrap_err();
    assert!(e.message.contains("laser_engrave"), "{e}");
    assert_eq!(e.location.line, Some(24));
}

#[test]
fn job_bad_inputs_are_located() {
    let d = tmp_dir("bad-jobs");
    write_job(&d, JOB);
    let cases: Vec<(String, &str, Option<usize>)> = vec![
        (
            JOB.replace("name = \"block\"", "name = \"block\"\nspeed = 3"),
            "speed",
            Some(3),
        ),
        (
            JOB.replace("diameter = 6", "diameter = \"6\""),
            "diameter",
            Some(9),
        ),
        (
            JOB.replace("tool = 1\n", "tool = 7\n"),
            "tool 7 is not defined",
            Some(24),
        ),
        (
            JOB.replace("number = 2", "number = 1"),
            "used twice",
            Some(11),
        ),
        (
            JOB.replace("machine = \"grbl-3018\"", "machine = \"cnc-9000\""),
            "no machine named",
            Some(4),
        ),
        (JOB.replace("z = \"top\"", "z = \"up\""), "not a side", None),
        (
            JOB.replace("kind = \"laser_engrave\"\n", ""),
            "`kind` is missing",
            Some(24),
        ),
        (
            JOB.replace("margin = [5, 5, 1]", "margin = [5, -5, 1]"),
            "negative",
            None,
        ),
    ];
    for (text, needle, line) in cases {
        let e = Job::parse(&text, &d.join("job.toml")).unwrap_err();
        assert!(
            e.to_string().contains(needle),
            "expected `{needle}` in: {e}"
        );
        if line.is_some() {
            assert_eq!(e.location.line, line, "{e}");
        }
        assert!(e.location.file.is_some(), "{e}");
    }
    // A model that does not exist names the model file.
    let e = Job::parse(&JOB.replace("part.stl", "missing.stl"), &d.join("job.toml")).unwrap_err();
    assert!(e.to_string().contains("missing.stl"), "{e}");
}

#[test]
fn job_rotated_setup_and_inch_units() {
    let d = tmp_dir("rotated");
    let text = JOB
        .replace(
            "machine = \"grbl-3018\"",
            "machine = \"grbl-3018\"\nunits = \"inch\"",
        )
        .replace(
            "[stock]\nmargin = [5, 5, 1]",
            "[setup]\nrotate = [{ axis = \"z\", degrees = 90 }]\n\n[stock]\nmargin = [0, 0, 0]",
        );
    let job = Job::load(&write_job(&d, &text)).unwrap();
    let s = job.stock.bounds().size();
    assert!(
        (s - DVec3::new(60.0 * 25.4, 80.0 * 25.4, 25.0 * 25.4)).length() < 1e-9,
        "{s}"
    );
}

// ---------------------------------------------------------------- the command

fn swarf(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_swarf"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn info_json_has_the_documented_keys() {
    let d = tmp_dir("info");
    let p = d.join("torus.stl");
    std::fs::write(&p, binary_stl(&torus(10.0, 3.0, 32, 16))).unwrap();
    let out = swarf(&["info", p.to_str().unwrap(), "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "triangles",
        "vertices",
        "bbox",
        "volume_mm3",
        "area_mm2",
        "watertight",
        "shells",
        "euler_characteristic",
        "genus",
        "non_manifold_edges",
        "boundary_edges",
        "degenerate_triangles",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["genus"], 1);
    assert_eq!(v["watertight"], true);
    assert_eq!(v["triangles"], 32 * 16 * 2);
}

#[test]
fn exit_codes_bad_input_one_usage_two() {
    let d = tmp_dir("exit");
    let p = d.join("bad.stl");
    std::fs::write(&p, b"solid x\nfacet\n").unwrap();
    let out = swarf(&["info", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.stl") && err.contains("line"), "{err}");
    assert_eq!(swarf(&["info"]).status.code(), Some(2));
    assert_eq!(swarf(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(swarf(&["info", "/no/such/file.stl"]).status.code(), Some(1));
}
