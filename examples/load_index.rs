//! Load + index of the mesh bench's 2,012,000-triangle grid-aligned binary STL (issue 15),
//! for profiling: `geom::load_mesh` then `Bvh::build`, as `load_and_index_grid_stl` times
//! them, each run's times and minor page faults printed. Writes the STL first when it is
//! missing (`$TMPDIR/swarf-bench-grid-2m.stl`, the bench's file).
//! Arguments: runs (default 1; the bench's samples follow a first load, after which the
//! allocator reuses pages, so later runs fault less), then `load` to stop after the load
//! or `write` to only write the STL.
//! Instructions: `RAYON_NUM_THREADS=1 valgrind --tool=callgrind target/release/examples/load_index`;
//! page faults of the whole process: `/usr/bin/time -v target/release/examples/load_index`.
use std::time::Instant;
use swarf::geom::bvh::Bvh;

#[path = "../benches/support/grid_stl.rs"]
mod grid_stl;

/// Minor page faults of this process so far (Linux; 0 elsewhere).
fn minor_faults() -> u64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Field 10, counted after the command name, which is in parentheses.
    let after = stat.rsplit_once(')').map_or("", |(_, s)| s);
    after
        .split_whitespace()
        .nth(7)
        .and_then(|f| f.parse().ok())
        .unwrap_or(0)
}

fn main() {
    let runs: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1);
    let stage = std::env::args().nth(2).unwrap_or_default();
    let path = grid_stl::stl_path();
    if stage == "write" || !path.exists() {
        grid_stl::write_stl(&grid_stl::grid_solid(grid_stl::GRID), &path);
        if stage == "write" {
            return;
        }
    }
    for _ in 0..runs {
        let (f0, t) = (minor_faults(), Instant::now());
        let m = swarf::geom::load_mesh(&path, 1.0).unwrap();
        let (f1, loaded) = (minor_faults(), t.elapsed());
        let nodes = if stage == "load" {
            0
        } else {
            Bvh::build(&m).node_count()
        };
        let (f2, total) = (minor_faults(), t.elapsed());
        eprintln!(
            "{} triangles, {} vertices, {nodes} nodes: load {:.1} ms ({} faults), \
             load + index {:.1} ms ({} faults)",
            m.triangles.len(),
            m.vertices.len(),
            loaded.as_secs_f64() * 1e3,
            f1 - f0,
            total.as_secs_f64() * 1e3,
            f2 - f0
        );
    }
}
