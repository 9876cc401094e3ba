//! Parallel stable radix sorting of 64-bit values, for the sorts of the BVH build and the
//! validity report. The values are held in atomics so that every chunk can scatter into
//! one array at once with plain (relaxed) stores and no unsafe code. A stable sort has one
//! result however the work is split, so it is the same for any number of threads.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Values one task counts and scatters in a pass (a fixed size: nothing depends on the
/// number of threads).
pub const CHUNK: usize = 1 << 16;

/// Bits sorted per pass.
pub const DIGIT_BITS: u32 = 11;

#[inline]
fn load(a: &AtomicU64) -> u64 {
    a.load(Ordering::Relaxed)
}

/// `n` zeros, written in parallel (into memory advised for huge pages: see
/// [`super::bulk`]).
pub fn zeros(n: usize) -> Vec<AtomicU64> {
    super::bulk::collect((0..n).into_par_iter().map(|_| AtomicU64::new(0)))
}

/// Copies `src` into `dst` (as long), in parallel.
pub fn copy(src: &[AtomicU64], dst: &[AtomicU64]) {
    dst.par_iter()
        .zip(src)
        .for_each(|(d, s)| d.store(load(s), Ordering::Relaxed));
}

/// One stable counting pass, in parallel: the values of `src` into `dst` (as long) ordered
/// by `digit` (below `buckets`), ties in the order of `src`. Each chunk counts its digits,
/// the counts give every chunk its place in each bucket, and the chunks scatter at once.
/// Returns false, writing nothing, when every value has the same digit.
pub fn counting_pass(
    src: &[AtomicU64],
    dst: &[AtomicU64],
    buckets: usize,
    digit: impl Fn(u64) -> usize + Sync,
) -> bool {
    let mut starts: Vec<Vec<usize>> = src
        .par_chunks(CHUNK)
        .map(|chunk| {
            let mut counts = vec![0usize; buckets];
            for v in chunk {
                counts[digit(load(v))] += 1;
            }
            counts
        })
        .collect();
    let totals = (0..buckets).map(|d| starts.iter().map(|c| c[d]).sum::<usize>());
    if totals.into_iter().any(|k| k == src.len()) {
        return false;
    }
    // Bucket by bucket, chunk by chunk: where each chunk's share of a bucket begins.
    let mut sum = 0;
    for d in 0..buckets {
        for counts in starts.iter_mut() {
            let k = counts[d];
            counts[d] = sum;
            sum += k;
        }
    }
    src.par_chunks(CHUNK)
        .zip(starts.par_iter_mut())
        .for_each(|(chunk, next)| {
            for v in chunk {
                let v = load(v);
                let d = digit(v);
                dst[next[d]].store(v, Ordering::Relaxed);
                next[d] += 1;
            }
        });
    true
}

/// Sorts the values of `a` stably by their bits `lo..hi` (least significant digit first,
/// [`DIGIT_BITS`] a pass), with `b` (as long) as scratch. Returns true when the sorted
/// values end in `b`, false when in `a`.
pub fn sort_bits(a: &[AtomicU64], b: &[AtomicU64], lo: u32, hi: u32) -> bool {
    debug_assert!(lo <= hi && hi <= 64 && a.len() == b.len());
    let (mut src, mut dst) = (a, b);
    let mut in_b = false;
    let mut shift = lo;
    while shift < hi {
        let bits = DIGIT_BITS.min(hi - shift);
        let mask = (1usize << bits) - 1;
        if counting_pass(src, dst, 1 << bits, |v| (v >> shift) as usize & mask) {
            std::mem::swap(&mut src, &mut dst);
            in_b = !in_b;
        }
        shift += bits;
    }
    in_b
}

/// `values` sorted stably by their bits `lo..hi`.
pub fn sorted_by_bits(values: Vec<AtomicU64>, lo: u32, hi: u32) -> Vec<AtomicU64> {
    let scratch = zeros(values.len());
    if sort_bits(&values, &scratch, lo, hi) {
        scratch
    } else {
        values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn atomics(v: &[u64]) -> Vec<AtomicU64> {
        v.iter().map(|&x| AtomicU64::new(x)).collect()
    }

    fn plain(v: Vec<AtomicU64>) -> Vec<u64> {
        v.into_iter().map(AtomicU64::into_inner).collect()
    }

    #[test]
    fn sorting_some_bits_is_the_stable_comparison_sort_on_them_for_1_and_2_threads() {
        let mut s = 5u64;
        let n = 2 * CHUNK + 999;
        let values: Vec<u64> = (0..n)
            .map(|i| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                // Few distinct values in a third of them (ties to keep in order).
                if i % 3 == 0 {
                    s >> 61 << 20
                } else {
                    s
                }
            })
            .collect();
        // A digit narrower than a pass at the top, bits below `lo` left as they were
        // (ties by bits lo..hi keep their order), and a sort of every bit.
        for (lo, hi) in [(20, 64), (7, 40), (0, 64), (13, 13)] {
            let field = |v: u64| {
                let w = hi - lo;
                if w == 0 {
                    0
                } else {
                    (v >> lo) & (u64::MAX >> (64 - w))
                }
            };
            let mut want = values.clone();
            want.sort_by_key(|&v| field(v));
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got = pool.install(|| plain(sorted_by_bits(atomics(&values), lo, hi)));
                assert_eq!(got, want, "bits {lo}..{hi}, {threads} threads");
            }
        }
    }

    #[test]
    fn a_pass_over_values_of_one_digit_writes_nothing() {
        let src = atomics(&[3, 3, 3]);
        let dst = atomics(&[0, 0, 0]);
        assert!(!counting_pass(&src, &dst, 4, |v| v as usize));
        assert_eq!(plain(dst), vec![0, 0, 0]);
        assert!(counting_pass(
            &atomics(&[2, 1]),
            &atomics(&[0, 0]),
            4,
            |v| v as usize
        ));
    }
}
