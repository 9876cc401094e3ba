//! The mesh bench's grid-aligned solid and its binary STL, shared by `benches/mesh.rs` and
//! `examples/load_index.rs`. Include with
//! `#[path = "support/grid_stl.rs"] mod grid_stl;` (from `examples/`:
//! `"../benches/support/grid_stl.rs"`).

use swarf::geom::DVec3;

/// Cells per side of the height field.
pub const GRID: usize = 1000;

/// The closed height-field solid as a triangle soup, corners rounded to `f32` as an STL
/// holds them: the top on a regular 0.1 mm grid, four walls down to z = 0 and a bottom fan
/// from the centre, all facing out.
pub fn grid_solid(n: usize) -> Vec<[DVec3; 3]> {
    let h = 0.1;
    let round = |p: DVec3| p.as_vec3().as_dvec3();
    let top = |i: usize, j: usize| {
        let (x, y) = (i as f64 * h, j as f64 * h);
        round(DVec3::new(
            x,
            y,
            10.0 + 5.0 * (x * 0.07).sin() * (y * 0.05).cos() + 0.3 * (x * 1.3 + y * 0.7).sin(),
        ))
    };
    let mut soup = Vec::with_capacity(2 * n * n + 12 * n);
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (top(i, j), top(i + 1, j), top(i + 1, j + 1), top(i, j + 1));
            soup.push([a, b, c]);
            soup.push([a, c, d]);
        }
    }
    // The boundary counter-clockwise seen from above.
    let ring: Vec<(usize, usize)> = (0..n)
        .map(|i| (i, 0))
        .chain((0..n).map(|j| (n, j)))
        .chain((1..=n).rev().map(|i| (i, n)))
        .chain((1..=n).rev().map(|j| (0, j)))
        .collect();
    let floor = |p: DVec3| DVec3::new(p.x, p.y, 0.0);
    let centre = round(DVec3::new(n as f64 * h / 2.0, n as f64 * h / 2.0, 0.0));
    for k in 0..ring.len() {
        let (t0, t1) = (top(ring[k].0, ring[k].1), {
            let (i, j) = ring[(k + 1) % ring.len()];
            top(i, j)
        });
        soup.push([floor(t0), floor(t1), t1]);
        soup.push([floor(t0), t1, t0]);
        soup.push([centre, floor(t1), floor(t0)]);
    }
    soup
}

/// Where the bench writes the STL of the solid.
pub fn stl_path() -> std::path::PathBuf {
    std::env::temp_dir().join("swarf-bench-grid-2m.stl")
}

/// Writes `soup` as a binary STL at `path` (zero normals, a blank header); returns its size.
pub fn write_stl(soup: &[[DVec3; 3]], path: &std::path::Path) -> usize {
    let mut bytes = Vec::with_capacity(84 + 50 * soup.len());
    bytes.extend_from_slice(&[b' '; 80]);
    bytes.extend_from_slice(&(soup.len() as u32).to_le_bytes());
    for t in soup {
        bytes.extend_from_slice(&[0; 12]);
        for p in t {
            for a in 0..3 {
                bytes.extend_from_slice(&(p[a] as f32).to_le_bytes());
            }
        }
        bytes.extend_from_slice(&[0; 2]);
    }
    std::fs::write(path, &bytes).unwrap();
    bytes.len()
}
