//! Even-odd scan conversion of closed polylines: where a horizontal line crosses them, and
//! which nodes of a regular grid lie inside. Pocket rows, the adaptive planner's grid and
//! the rest-machining mask all fill areas this one way.

use glam::DVec2;

/// The x of every crossing of the closed polylines `polys` with the line at `y`, sorted,
/// into `xs` (cleared first). Edges are half-open in y, so a vertex on the line counts
/// once and consecutive pairs of `xs` bound the inside.
pub fn crossings(polys: &[Vec<DVec2>], y: f64, xs: &mut Vec<f64>) {
    xs.clear();
    for pl in polys {
        for k in 0..pl.len() {
            let (a, b) = (pl[k], pl[(k + 1) % pl.len()]);
            if (a.y <= y) != (b.y <= y) {
                xs.push(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
            }
        }
    }
    xs.sort_by(f64::total_cmp);
}

/// Which nodes `first + (i, j)·h` (`i < nx`, `j < ny`, row by row) lie inside `polys`
/// (even-odd; a node on a crossing counts as inside).
pub fn nodes_inside(polys: &[Vec<DVec2>], first: DVec2, h: f64, nx: usize, ny: usize) -> Vec<bool> {
    let mut inside = vec![false; nx * ny];
    let mut xs = Vec::new();
    for j in 0..ny {
        crossings(polys, first.y + j as f64 * h, &mut xs);
        for pair in xs.chunks_exact(2) {
            let i0 = ((pair[0] - first.x) / h).ceil().max(0.0) as usize;
            let i1 = (((pair[1] - first.x) / h).floor() + 1.0).clamp(0.0, nx as f64) as usize;
            for i in i0..i1 {
                inside[j * nx + i] = true;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64) -> Vec<DVec2> {
        vec![
            DVec2::new(x0, y0),
            DVec2::new(x0 + s, y0),
            DVec2::new(x0 + s, y0 + s),
            DVec2::new(x0, y0 + s),
        ]
    }

    #[test]
    fn a_square_with_a_hole_is_crossed_four_times() {
        let polys = vec![square(0.0, 0.0, 10.0), square(3.0, 3.0, 4.0)];
        let mut xs = Vec::new();
        crossings(&polys, 5.0, &mut xs);
        assert_eq!(xs, [0.0, 3.0, 7.0, 10.0]);
        // Through a vertex row: the half-open rule counts each side once.
        crossings(&polys, 0.0, &mut xs);
        assert_eq!(xs, [0.0, 10.0]);
        crossings(&polys, 10.0, &mut xs);
        assert!(xs.is_empty());
    }

    #[test]
    fn grid_nodes_inside_a_square_with_a_hole() {
        // Nodes at 0.5, 1.5, … 9.5: the 10 × 10 square less the 4 × 4 hole's 16 nodes.
        let polys = vec![square(0.0, 0.0, 10.0), square(3.0, 3.0, 4.0)];
        let inside = nodes_inside(&polys, DVec2::splat(0.5), 1.0, 12, 12);
        assert_eq!(inside.iter().filter(|&&b| b).count(), 100 - 16);
        assert!(inside[0] && !inside[4 * 12 + 4] && !inside[10]);
        // A node exactly on the left edge is inside, on the right edge too.
        let inside = nodes_inside(&polys, DVec2::new(0.0, 0.5), 1.0, 12, 1);
        assert_eq!(inside.iter().filter(|&&b| b).count(), 11);
    }
}
