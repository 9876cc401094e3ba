//! The stages of loading a large binary STL (read + parse + weld, validity report, BVH
//! build), on a 200k-triangle grid-aligned solid like the 2M one of `benches/mesh.rs`.
//! Each stage's result is checked against what the solid must give; the test is also the
//! harness for counting instructions per stage:
//! `STAGE_THREADS=1 valgrind --tool=callgrind <test binary> --test-threads=1`, then
//! `callgrind_annotate --inclusive=yes` on `load_mesh`, `finish`, `report`, `closure`,
//! `Bvh::build`
//! (with one thread the stages run on the test's own thread, so each stage's count is the
//! inclusive count of its function).

use swarf::geom::bvh::Bvh;
use swarf::geom::generate::terrain_solid;
use swarf::geom::{stl, validate, DVec3, Mesh};

/// The closed solid under a height field on an `n` × `n` grid of 0.1 mm
/// ([`terrain_solid`]: top vertices first, row by row, then the floor ring, then the
/// bottom centre), corners rounded to `f32` as an STL holds them.
fn grid_solid(n: usize) -> Mesh {
    let m = terrain_solid(n, n, 0.1, 0.0, |x, y| {
        10.0 + 5.0 * (x * 0.07).sin() * (y * 0.05).cos() + 0.3 * (x * 1.3 + y * 0.7).sin()
    });
    let round = |p: &DVec3| p.as_vec3().as_dvec3();
    Mesh::new(m.vertices.iter().map(round).collect(), m.triangles)
}

/// Runs `f` in a pool of `STAGE_THREADS` threads (2 if unset) that includes this thread.
fn in_stage_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    let threads = std::env::var("STAGE_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .use_current_thread()
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn stages_of_loading_a_200k_triangle_grid_stl_give_the_solid() {
    in_stage_pool(stages);
}

fn stages() {
    let n = 316;
    let solid = grid_solid(n);
    let path = std::env::temp_dir().join(format!("swarf-load-stages-{}.stl", std::process::id()));
    let mut bytes = Vec::new();
    stl::write_binary(&solid, &mut bytes).unwrap();
    std::fs::write(&path, &bytes).unwrap();
    drop(bytes);

    let loaded = swarf::geom::load_mesh(&path, 1.0).unwrap();
    std::fs::remove_file(&path).unwrap();
    // Every distinct corner is one vertex: (n + 1)² on top, 4n on the floor, the centre.
    assert_eq!(loaded.vertices.len(), (n + 1) * (n + 1) + 4 * n + 1);
    assert_eq!(loaded.triangles.len(), 2 * n * n + 12 * n);
    for t in (0..solid.triangles.len()).step_by(97) {
        assert_eq!(loaded.corners(t), solid.corners(t), "triangle {t}");
    }

    let report = validate::report(&loaded);
    assert!(report.watertight && report.genus == 0, "{report:?}");
    let closure = validate::closure(&loaded);
    assert!(
        closure.watertight && closure.boundary_edges == 0,
        "{closure:?}"
    );

    let bvh = Bvh::build(&loaded);
    assert_eq!(bvh.triangle_count(), loaded.triangles.len());
    let b = bvh.bounds().unwrap();
    assert!(b.min.x <= 0.0 && b.max.x >= n as f64 * 0.1 - 1e-4, "{b:?}");
}

/// The thread counts to load with: `STAGE_THREADS` alone if set, else 1 and 2.
fn thread_counts() -> Vec<usize> {
    match std::env::var("STAGE_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        Some(t) => vec![t],
        None => vec![1, 2],
    }
}

#[test]
fn a_grid_stl_with_rows_as_wide_as_the_2m_benchmarks_loads_as_the_sequential_weld() {
    // 1000 cells a row as in `benches/mesh.rs` (a row's 1001 vertices come back about
    // 2000 triangles later, more points than fit a small cache of recent ones), 100 rows:
    // 206,600 triangles. The harness for counting cache misses of the load:
    // `STAGE_THREADS=1 valgrind --tool=callgrind --cache-sim=yes <test binary> rows_as_wide`,
    // then `callgrind_annotate --inclusive=yes` on `read_binary` and `finish`.
    // `STAGE_ROWS=1000` makes it the benchmark's 2M-triangle solid.
    let ny = std::env::var("STAGE_ROWS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let nx = 1000;
    let m = terrain_solid(nx, ny, 0.1, 0.0, |x, y| {
        10.0 + 5.0 * (x * 0.07).sin() * (y * 0.05).cos() + 0.3 * (x * 1.3 + y * 0.7).sin()
    });
    let round = |p: &DVec3| p.as_vec3().as_dvec3();
    let solid = Mesh::new(m.vertices.iter().map(round).collect(), m.triangles);
    let mut bytes = Vec::new();
    stl::write_binary(&solid, &mut bytes).unwrap();
    let path = std::env::temp_dir().join(format!("swarf-wide-rows-{}.stl", std::process::id()));
    std::fs::write(&path, &bytes).unwrap();
    let mut expected = swarf::geom::MeshBuilder::new(swarf::geom::DEFAULT_WELD_TOLERANCE);
    for t in solid.triangle_corners() {
        expected.add_triangle(t[0], t[1], t[2]);
    }
    let expected = expected.finish();
    // Every distinct corner is one vertex: the top grid, the floor ring, the centre.
    assert_eq!(
        expected.vertices.len(),
        (nx + 1) * (ny + 1) + 2 * (nx + ny) + 1
    );
    for threads in thread_counts() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let t = std::time::Instant::now();
        let loaded = pool.install(|| swarf::geom::load_mesh(&path, 1.0)).unwrap();
        eprintln!(
            "{threads} threads: loaded in {:.3} s",
            t.elapsed().as_secs_f64()
        );
        assert_eq!(loaded, expected, "{threads} threads");
    }
    std::fs::remove_file(&path).unwrap();
}
