//! Polylines: resampling and simplification.

use glam::{DVec2, DVec3};

/// The closed polyline `pl` at points no further apart than `step`: each side split
/// evenly, from the first vertex round to just before it again.
pub fn resampled(pl: &[DVec2], step: f64) -> Vec<DVec2> {
    let mut out = Vec::with_capacity(pl.len());
    for (i, &a) in pl.iter().enumerate() {
        let b = pl[(i + 1) % pl.len()];
        let n = (a.distance(b) / step).ceil().max(1.0) as usize;
        out.extend((0..n).map(|k| a.lerp(b, k as f64 / n as f64)));
    }
    out
}

/// The points of the path `pts` that Douglas–Peucker keeps within `tol`: the ends, and
/// every point farther than `tol` from the chord of the stretch it lies in.
pub fn simplified(pts: &[DVec3], tol: f64) -> Vec<DVec3> {
    kept(pts, tol).into_iter().map(|i| pts[i]).collect()
}

/// The indices, in order, of the points [`simplified`] keeps.
pub fn kept(pts: &[DVec3], tol: f64) -> Vec<usize> {
    if pts.len() <= 2 {
        return (0..pts.len()).collect();
    }
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0, pts.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (pa, pb) = (pts[a], pts[b]);
        let d = pb - pa;
        let l2 = d.length_squared();
        let (mut far, mut at) = (0.0, a);
        for (i, &q) in pts.iter().enumerate().take(b).skip(a + 1) {
            let t = if l2 > 0.0 {
                ((q - pa).dot(d) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let e = (pa + d * t - q).length();
            if e > far {
                (far, at) = (e, i);
            }
        }
        if far > tol {
            keep[at] = true;
            stack.push((a, at));
            stack.push((at, b));
        }
    }
    (0..pts.len()).filter(|&i| keep[i]).collect()
}
