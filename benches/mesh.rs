//! Mesh loading: a generated 2-million-triangle binary STL read from disk, with the peak
//! heap it needs measured by a counting allocator.
//! Run: `cargo bench --no-default-features --bench mesh`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use swarf::geom::{stl, DVec3, Mesh};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let now = CURRENT.fetch_add(l.size(), Ordering::Relaxed) + l.size();
        PEAK.fetch_max(now, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        CURRENT.fetch_sub(l.size(), Ordering::Relaxed);
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// A height-field terrain of `n` × `n` quads (2n² triangles), closed by no walls: the
/// loader's work does not depend on closure.
fn terrain(n: usize) -> Mesh {
    let h = |i: usize, j: usize| {
        let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
        5.0 * (x * 0.07).sin() * (y * 0.05).cos() + 0.3 * (x * 1.3 + y * 0.7).sin()
    };
    let mut v = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            v.push(DVec3::new(i as f64 * 0.1, j as f64 * 0.1, h(i, j)));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut t = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh::new(v, t)
}

fn main() {
    let path = std::env::temp_dir().join("swarf-bench-2m.stl");
    let mesh = terrain(1000);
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
