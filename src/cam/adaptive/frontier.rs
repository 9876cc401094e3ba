//! The planner's frontier: the grid nodes the cut path has come near that may still hold
//! material, kept in square buckets of nodes so that the one nearest a point is found by
//! looking outwards from that point's bucket, ring by ring, instead of over them all.

/// Nodes a bucket spans each way, as a power of two.
const SHIFT: usize = 4;

/// Frontier nodes by bucket.
#[derive(Debug, Clone)]
pub(super) struct Frontier {
    /// Buckets across and up.
    bx: usize,
    by: usize,
    buckets: Vec<Vec<u32>>,
}

impl Frontier {
    /// Nodes a bucket spans each way.
    pub(super) const SPAN: usize = 1 << SHIFT;

    /// An empty frontier over a grid of `nx` × `ny` nodes.
    pub(super) fn new(nx: usize, ny: usize) -> Frontier {
        let (bx, by) = (nx.div_ceil(1 << SHIFT), ny.div_ceil(1 << SHIFT));
        Frontier {
            bx,
            by,
            buckets: vec![Vec::new(); bx * by],
        }
    }

    /// Adds node `k`, in column `i` and row `j`.
    pub(super) fn push(&mut self, k: u32, i: usize, j: usize) {
        self.buckets[(j >> SHIFT) * self.bx + (i >> SHIFT)].push(k);
    }

    /// The node with the least `score` (then the lowest), among those `score` gives one,
    /// looking outwards from the bucket of the node in column `i`, row `j` (clamped to
    /// the grid). `keep` says which nodes stay on the frontier; the others are dropped
    /// from the buckets it visits. `lower(r)` bounds from below the score of any node in
    /// a bucket `r` buckets away (in the larger of the two directions): the search stops
    /// at the first ring whose bound exceeds the best score found.
    pub(super) fn nearest(
        &mut self,
        (i, j): (usize, usize),
        mut keep: impl FnMut(u32) -> bool,
        mut score: impl FnMut(u32) -> Option<f64>,
        lower: impl Fn(usize) -> f64,
    ) -> Option<(f64, u32)> {
        let (ci, cj) = (
            (i >> SHIFT).min(self.bx - 1) as i64,
            (j >> SHIFT).min(self.by - 1) as i64,
        );
        let rings = (self.bx.max(self.by)) as i64;
        let mut best: Option<(f64, u32)> = None;
        let mut ring = Vec::new();
        for r in 0..=rings {
            if best.is_some_and(|(b, _)| lower(r as usize) > b) {
                break;
            }
            // The ring's buckets within the grid: its top and bottom rows whole, between
            // them its two ends.
            ring.clear();
            let (i0, i1) = ((ci - r).max(0), (ci + r).min(self.bx as i64 - 1));
            for bj in (cj - r).max(0)..=(cj + r).min(self.by as i64 - 1) {
                if (bj - cj).abs() == r {
                    ring.extend((i0..=i1).map(|bi| (bi, bj)));
                } else {
                    ring.extend(
                        [ci - r, ci + r]
                            .into_iter()
                            .filter(|&bi| bi >= 0 && bi < self.bx as i64)
                            .map(|bi| (bi, bj)),
                    );
                }
            }
            for &(bi, bj) in &ring {
                self.buckets[bj as usize * self.bx + bi as usize].retain(|&k| {
                    let kept = keep(k);
                    if kept {
                        if let Some(s) = score(k) {
                            if best.is_none_or(|(bs, bk)| s.total_cmp(&bs).then(k.cmp(&bk)).is_lt())
                            {
                                best = Some((s, k));
                            }
                        }
                    }
                    kept
                });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The search finds what a scan of every node finds, ties to the lowest node
    /// included, and keeps every node `keep` keeps: random nodes on a 100 × 70 grid
    /// scored by their distance to a query.
    #[test]
    fn the_nearest_is_the_scans_nearest() {
        let (nx, ny) = (100usize, 70usize);
        let mut state = 7u64;
        let mut next = |n: usize| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as usize) % n
        };
        let nodes: Vec<u32> = (0..900).map(|_| next(nx * ny) as u32).collect();
        let mut f = Frontier::new(nx, ny);
        for &k in &nodes {
            let k = k as usize;
            f.push(k as u32, k % nx, k / nx);
        }
        let dead = |k: u32| k.is_multiple_of(7);
        let mut found = 0;
        for _ in 0..200 {
            let (qi, qj) = (next(nx + 20), next(ny + 20));
            // Scores on a lattice, so that ties happen.
            let score = |k: u32| {
                let (i, j) = ((k as usize % nx) as f64, (k as usize / nx) as f64);
                let d2 = (i - qi as f64).powi(2) + (j - qj as f64).powi(2);
                (!k.is_multiple_of(3)).then_some((d2 / 16.0).floor())
            };
            let want = nodes
                .iter()
                .copied()
                .filter(|&k| !dead(k))
                .filter_map(|k| score(k).map(|s| (s, k)))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            // A node r buckets away is at least r − 1 buckets from the query (which
            // may lie off the grid), so its score at least that squared over 16 less 1.
            let lower = |r: usize| {
                let d = (r as f64 - 1.0) * Frontier::SPAN as f64;
                if d > 0.0 {
                    d * d / 16.0 - 1.0
                } else {
                    0.0
                }
            };
            let got = f.nearest((qi, qj), |k| !dead(k), score, lower);
            assert_eq!(got, want, "query ({qi}, {qj})");
            found += usize::from(got.is_some());
        }
        assert_eq!(found, 200);
        // No live node was dropped from a bucket.
        let left: Vec<u32> = f.buckets.iter().flatten().copied().collect();
        assert!(
            left.iter().filter(|&&k| !dead(k)).count()
                == nodes.iter().filter(|&&k| !dead(k)).count()
        );
    }
}
