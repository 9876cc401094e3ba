//! One waterline level of the bench's hemisphere part, for profiling
//! (`valgrind --tool=callgrind`, `RAYON_NUM_THREADS=1`). Arguments: segments (1000 gives
//! the bench's ~500k triangles), sample, tolerance, and how many times to run the level
//! (0 counts only building the part and its index).
use std::time::Instant;
use swarf::cam::dropcutter::{DropCutter, DropSurface};
use swarf::geom::bvh::Bvh;
use swarf::geom::generate::hemisphere_on_base;
use swarf::tool::Cutter;

fn main() {
    let arg = |i: usize, d: f64| {
        std::env::args()
            .nth(i)
            .and_then(|a| a.parse().ok())
            .unwrap_or(d)
    };
    let (segments, sample, tol) = (arg(1, 1000.0) as usize, arg(2, 0.1), arg(3, 0.001));
    let runs = arg(4, 1.0) as usize;
    let m = hemisphere_on_base(20.0, 5.0, 30.0, segments);
    let b = Bvh::build(&m);
    let s = DropSurface::new(&m, &b, DropCutter::new(&Cutter::ball(6.0)).unwrap()).unwrap();
    for _ in 0..runs {
        let t = Instant::now();
        let loops = swarf::cam::waterline::level_loops(&s, 15.0, sample, tol);
        let n: usize = loops.iter().map(Vec::len).sum();
        eprintln!(
            "{} triangles: {} loops, {n} points in {:.1} ms",
            m.triangles.len(),
            loops.len(),
            t.elapsed().as_secs_f64() * 1e3
        );
    }
}
