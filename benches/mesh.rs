//! Mesh loading, measured in parts: binary STL read from disk (parse + weld), the weld
//! alone on three kinds of input, the validity report and the BVH build, on about two
//! million triangles each. The peak heap of one load is measured by a counting allocator.
//!
//! The STL is the case that was slow: a closed solid under a smooth height field sampled
//! on a regular 0.1 mm grid (1000 × 1000 cells, walls and a fan bottom: 2,012,000
//! triangles), so every vertex lies on the grid.
//! `plan_grid_stl` is the whole of `swarf plan` on it.
//! Run: `cargo bench --no-default-features --bench mesh`.

use std::sync::atomic::Ordering;
use swarf::geom::{bvh::Bvh, validate, DVec3, Mesh};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::{CURRENT, PEAK};
#[path = "support/grid_stl.rs"]
mod grid_stl;
use grid_stl::{grid_solid, stl_path, write_stl, GRID};

/// A fixed-seed generator of numbers in [0, 1).
fn random(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Two million triangles whose corners are drawn at random from a million random points:
/// shared vertices with no locality at all.
fn random_soup() -> Vec<[DVec3; 3]> {
    let mut rnd = random(7);
    let points: Vec<DVec3> = (0..1_000_000)
        .map(|_| DVec3::new(rnd(), rnd(), rnd()) * 100.0)
        .collect();
    let mut pick = || points[(rnd() * points.len() as f64) as usize];
    (0..2_000_000).map(|_| [pick(), pick(), pick()]).collect()
}

fn soup_of(m: &Mesh) -> Vec<[DVec3; 3]> {
    m.triangle_corners().collect()
}

fn sphere_soup() -> Vec<[DVec3; 3]> {
    // 1416 around, 708 rings: 2,001,408 triangles.
    soup_of(&swarf::geom::mesh::sphere_mesh(DVec3::ZERO, 50.0, 1416))
}

fn main() {
    let raw = write_stl(&grid_solid(GRID), &stl_path());
    let base = CURRENT.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let t = std::time::Instant::now();
    let m = swarf::geom::load_mesh(&stl_path(), 1.0).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let peak = PEAK.load(Ordering::Relaxed) - base;
    println!(
        "load grid-aligned binary STL: {} triangles, {} vertices, {:.3} s, peak heap {:.1} MB = {:.2}× the {:.1} MB file",
        m.triangles.len(),
        m.vertices.len(),
        secs,
        peak as f64 / 1e6,
        peak as f64 / raw as f64,
        raw as f64 / 1e6
    );
    drop(m);
    divan::main();
}

fn load() -> Mesh {
    swarf::geom::load_mesh(&stl_path(), 1.0).unwrap()
}

/// Parse + weld of the grid-aligned STL from the file.
#[divan::bench(sample_count = 5)]
fn load_grid_stl(b: divan::Bencher) {
    b.bench(|| load().triangles.len());
}

/// Parse + weld + index: what a CAM command waits for before it starts.
#[divan::bench(sample_count = 5)]
fn load_and_index_grid_stl(b: divan::Bencher) {
    b.bench(|| Bvh::build(&load()).node_count());
}

/// The weld alone, on soups of about two million triangles each.
#[divan::bench(args = ["grid", "grid shuffled", "sphere", "random"], sample_count = 5)]
fn weld(b: divan::Bencher, kind: &str) {
    let soup = match kind {
        "grid" => grid_solid(GRID),
        "grid shuffled" => {
            let mut s = grid_solid(GRID);
            let mut rnd = random(11);
            for i in (1..s.len()).rev() {
                s.swap(i, (rnd() * (i + 1) as f64) as usize);
            }
            s
        }
        "sphere" => sphere_soup(),
        _ => random_soup(),
    };
    b.bench(|| {
        Mesh::from_soup(&soup, swarf::geom::DEFAULT_WELD_TOLERANCE)
            .vertices
            .len()
    });
}

#[divan::bench(sample_count = 3)]
fn validity_report_grid(b: divan::Bencher) {
    let m = load();
    b.bench(|| validate::report(&m).edges);
}

#[divan::bench(sample_count = 5)]
fn bvh_build_grid(b: divan::Bencher) {
    let m = load();
    b.bench(|| Bvh::build(&m).node_count());
}

/// `swarf plan` on the 2M-triangle solid, whole: the job's setup loaded (the STL read,
/// welded, placed on its stock), features recognised, operations planned, and the
/// planned job loaded once more to check it.
#[divan::bench(sample_count = 3)]
fn plan_grid_stl(b: divan::Bencher) {
    let dir = std::env::temp_dir();
    let tools = dir.join("swarf-bench-plan-tools.toml");
    std::fs::write(
        &tools,
        "[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = 6.0\nflute_length = 30.0\n\
         [[tool]]\nnumber = 2\nkind = \"ball\"\ndiameter = 6.0\nflute_length = 30.0\n",
    )
    .unwrap();
    let opts = swarf::plan::PlanOptions {
        tools: tools.to_string_lossy().into_owned(),
        ..swarf::plan::PlanOptions::default()
    };
    let out = dir.join("swarf-bench-plan.toml");
    b.bench(|| swarf::plan::plan(&stl_path(), &out, &opts).unwrap());
}
