//! 3D finishing benchmarks on generated terrains (analytic heights, never committed).
//!
//! - index build time for 500k- and 2M-triangle terrains;
//! - drop-cutter CL points per second, 6 mm ball on a 0.5 mm grid, on one core (a
//!   one-thread rayon pool) and on all cores;
//! - one waterline level of a 500k-triangle part (hemisphere on a block) at 0.1 mm
//!   sampling.
//!
//! Both terrains span 200 × 200 mm (500k: 0.4 mm quads; 2M: 0.2 mm quads), heights 0–12
//! mm. The CL grid is the 40 × 40 mm window [80, 120]² (81 × 81 = 6561 points).
//!
//! Run with `cargo bench --no-default-features --bench cam3d`.

use divan::counter::ItemsCount;
use divan::Bencher;
use std::sync::LazyLock;
use swarf::cam::dropcutter::{grid_axis, DropCutter, DropSurface};
use swarf::geom::bvh::Bvh;
use swarf::geom::generate::{hemisphere_on_base, terrain, terrain_height};
use swarf::geom::{DVec2, Mesh};
use swarf::tool::Cutter;

fn main() {
    for (name, m, b) in [
        ("500k", &*T500K, &*B500K),
        ("2M", &*T2M, &*B2M),
        ("part 500k", &PART.0, &PART.1),
    ] {
        eprintln!(
            "{name}: {} triangles, mesh {:.1} MB, index {:.1} MB ({:.2}× the mesh)",
            m.triangles.len(),
            m.memory_bytes() as f64 / 1e6,
            b.memory_bytes() as f64 / 1e6,
            b.memory_bytes() as f64 / m.memory_bytes() as f64
        );
    }
    divan::main();
}

static T500K: LazyLock<Mesh> = LazyLock::new(|| terrain(500, 200.0, terrain_height));
static T2M: LazyLock<Mesh> = LazyLock::new(|| terrain(1000, 200.0, terrain_height));
static B500K: LazyLock<Bvh> = LazyLock::new(|| Bvh::build(&T500K));
static B2M: LazyLock<Bvh> = LazyLock::new(|| Bvh::build(&T2M));
/// A hemisphere part of about 500k triangles (r = 20 on a 60 × 60 block).
static PART: LazyLock<(Mesh, Bvh)> = LazyLock::new(|| {
    let m = hemisphere_on_base(20.0, 5.0, 30.0, 1000);
    let b = Bvh::build(&m);
    (m, b)
});

fn grid() -> Vec<DVec2> {
    let xs = grid_axis(80.0, 120.0, 0.5);
    let mut pts = Vec::with_capacity(xs.len() * xs.len());
    for &y in &xs {
        for &x in &xs {
            pts.push(DVec2::new(x, y));
        }
    }
    pts
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn build_index_500k() -> Bvh {
    Bvh::build(&T500K)
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn build_index_2m() -> Bvh {
    Bvh::build(&T2M)
}

fn drop_grid(bencher: Bencher, mesh: &Mesh, bvh: &Bvh, threads: usize) {
    let s = DropSurface::new(mesh, bvh, DropCutter::new(&Cutter::ball(6.0)).unwrap()).unwrap();
    let pts = grid();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    bencher
        .counter(ItemsCount::new(pts.len()))
        .bench(|| pool.install(|| s.drop_many(&pts)));
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn ball6_grid05_500k_one_core(bencher: Bencher) {
    drop_grid(bencher, &T500K, &B500K, 1);
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn ball6_grid05_500k_all_cores(bencher: Bencher) {
    drop_grid(bencher, &T500K, &B500K, 0);
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn ball6_grid05_2m_one_core(bencher: Bencher) {
    drop_grid(bencher, &T2M, &B2M, 1);
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn ball6_grid05_2m_all_cores(bencher: Bencher) {
    drop_grid(bencher, &T2M, &B2M, 0);
}

/// One waterline level (z = 15, 6 mm ball) of the ~500k-triangle hemisphere part at
/// 0.1 mm sampling, crossings placed to 0.001 mm; all cores.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn waterline_level_part_500k_sample01() -> usize {
    let (m, b) = &*PART;
    let s = DropSurface::new(m, b, DropCutter::new(&Cutter::ball(6.0)).unwrap()).unwrap();
    swarf::cam::waterline::level_loops(&s, 15.0, 0.1, 0.001)
        .iter()
        .map(Vec::len)
        .sum()
}

/// The grid of [`waterline_level_part_500k_sample01`] alone (its cut / no-cut answers
/// over the level's area, without tracing or placing the crossings).
#[divan::bench(sample_count = 5, sample_size = 1)]
fn waterline_grid_part_500k_sample01() -> usize {
    let (m, b) = &*PART;
    let s = DropSurface::new(m, b, DropCutter::new(&Cutter::ball(6.0)).unwrap()).unwrap();
    let origin = DVec2::new(-30.0, -30.0);
    swarf::cam::waterline::cut_grid(&s, 15.0, origin, 601, 601, 0.1)
        .iter()
        .filter(|&&v| v)
        .count()
}
