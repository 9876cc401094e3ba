//! Mesh loading: a generated 2-million-triangle binary STL read from disk, with the peak
//! heap it needs measured by a counting allocator.
//! Run: `cargo bench --no-default-features --bench mesh`.

use std::sync::atomic::Ordering;
use swarf::geom::stl;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::{CURRENT, PEAK};

fn main() {
    let path = std::env::temp_dir().join("swarf-bench-2m.stl");
    // 1000 × 1000 quads of 0.1 mm: 2 million triangles.
    let mesh = swarf::geom::generate::terrain(1000, 100.0, |x, y| {
        5.0 * (x * 0.07).sin() * (y * 0.05).cos() + 0.3 * (x * 1.3 + y * 0.7).sin()
    });
    let mut bytes = Vec::new();
    stl::write_binary(&mesh, &mut bytes).unwrap();
    std::fs::write(&path, &bytes).unwrap();
    let raw = bytes.len();
    drop(bytes);
    drop(mesh);

    let base = CURRENT.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let t = std::time::Instant::now();
    let m = swarf::geom::load_mesh(&path, 1.0).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let peak = PEAK.load(Ordering::Relaxed) - base;
    println!(
        "load 2M-triangle binary STL: {} triangles, {} vertices, {:.3} s, peak heap {:.1} MB = {:.2}× the {:.1} MB file",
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

#[divan::bench(sample_count = 5)]
fn load_2m_triangle_stl(b: divan::Bencher) {
    let path = std::env::temp_dir().join("swarf-bench-2m.stl");
    b.bench(|| swarf::geom::load_mesh(&path, 1.0).unwrap().triangles.len());
}

#[divan::bench(sample_count = 3)]
fn validity_report_2m(b: divan::Bencher) {
    let m = swarf::geom::load_mesh(&std::env::temp_dir().join("swarf-bench-2m.stl"), 1.0).unwrap();
    b.bench(|| swarf::geom::validate::report(&m).edges);
}
