//! 2D geometry benchmarks: slicing a generated 2-million-triangle mesh at 100 levels,
//! offsetting a 10,000-vertex contour, booleans, arc fitting, silhouette, triangulation.
//! Run: `cargo bench --no-default-features --bench geom2d`.

use std::f64::consts::TAU;
use std::sync::LazyLock;
use swarf::geom::arcfit::{fit_path, ArcFitOptions};
use swarf::geom::extrude::heightfield_block;
use swarf::geom::slice::{SliceIndex, SliceOptions};
use swarf::geom::{Contour, DVec2, Mesh, Region};
use swarf::progress::Progress;

/// 1000 × 1000 grid: 2,000,000 top triangles + 12,000 walls and bottom.
static MESH: LazyLock<Mesh> = LazyLock::new(|| {
    heightfield_block(1000, 100.0, 0.0, |x, y| {
        10.0 + 3.0 * (x / 7.0).sin() * (y / 5.0).cos() + 2.0 * (x / 3.0 + y / 11.0).sin()
    })
});

fn levels() -> Vec<f64> {
    (0..100).map(|i| 0.5 + 0.15 * i as f64).collect()
}

/// A wavy closed contour of `n` vertices around (50, 50).
fn wavy(n: usize) -> Region {
    Region::from_contour(Contour::from_points((0..n).map(|i| {
        let a = TAU * i as f64 / n as f64;
        let r = 40.0 + 4.0 * (12.0 * a).sin() + 1.5 * (31.0 * a).cos();
        DVec2::new(50.0 + r * a.cos(), 50.0 + r * a.sin())
    })))
}

fn main() {
    let m = &*MESH;
    let t = std::time::Instant::now();
    let idx = SliceIndex::new(m);
    let t_index = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let s = idx
        .slice_many(&levels(), &SliceOptions::default(), &Progress::none())
        .unwrap();
    let t_slice = t.elapsed().as_secs_f64();
    let loops: usize = s.iter().map(|l| l.region.loops().len()).sum();
    let segs: usize = s.iter().map(|l| l.segments).sum();
    println!(
        "slice {} triangles at {} levels on {} threads: index {:.3} s, slicing {:.3} s; {} crossings, {} loops",
        m.triangles.len(),
        s.len(),
        rayon::current_num_threads(),
        t_index,
        t_slice,
        segs,
        loops
    );
    let r = wavy(10_000);
    let o = r.offset(-2.0);
    println!(
        "offset 10k-vertex contour by -2: {} loops, {} segments, area {:.3} -> {:.3}",
        o.loops().len(),
        o.segment_count(),
        r.area(),
        o.area()
    );
    divan::main();
}

#[divan::bench(sample_count = 5)]
fn slice_2m_triangles_100_levels(b: divan::Bencher) {
    let m = &*MESH;
    let zs = levels();
    b.bench(|| {
        let idx = SliceIndex::new(m);
        idx.slice_many(&zs, &SliceOptions::default(), &Progress::none())
            .unwrap()
            .len()
    });
}

#[divan::bench(sample_count = 5)]
fn slice_index_build_2m(b: divan::Bencher) {
    let m = &*MESH;
    b.bench(|| SliceIndex::new(m).mesh().triangles.len());
}

#[divan::bench(args = [2.0, -2.0], sample_count = 20)]
fn offset_10k_vertex_contour(b: divan::Bencher, d: f64) {
    let r = wavy(10_000);
    b.bench(|| r.offset(d).loops().len());
}

#[divan::bench(sample_count = 20)]
fn union_two_10k_vertex_contours(b: divan::Bencher) {
    let r = wavy(10_000);
    let q = r.translated(DVec2::new(7.0, 3.0));
    b.bench(|| r.union(&q).loops().len());
}

#[divan::bench(sample_count = 20)]
fn arcfit_10k_points_of_an_offset(b: divan::Bencher) {
    let pts = wavy(10_000).offset(3.0).to_polylines(0.001).remove(0);
    b.bench(|| fit_path(&pts, true, &ArcFitOptions::new(0.01)).len());
}

#[divan::bench(sample_count = 10)]
fn triangulate_10k_vertex_region(b: divan::Bencher) {
    let r = wavy(10_000);
    b.bench(|| {
        swarf::geom::triangulate::triangulate(&r, 0.01)
            .unwrap()
            .triangles
            .len()
    });
}

#[divan::bench(sample_count = 3)]
fn silhouette_2m_triangles(b: divan::Bencher) {
    let m = &*MESH;
    b.bench(|| swarf::geom::silhouette::silhouette(m).loops().len());
}
