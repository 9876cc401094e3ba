//! Large buffers (the weld's table and point pool, a mesh's arrays, the BVH's keys and
//! nodes), asked to be backed by transparent huge pages before they are first written.
//!
//! Fresh memory is mapped a page at a time as it is first touched, and each fault costs
//! microseconds (on the 2-core machine of issue 15, about 4 µs per 4 KiB page: some 40,000
//! of them, a sixth of the CPU time, for loading and indexing a 2M-triangle STL). A 2 MiB
//! page takes one fault for 512 of them, and the random probes of the weld's table miss
//! the TLB less. Where the kernel has no huge pages for the asking (not Linux, or
//! `transparent_hugepage` set to `never`) the advice does nothing, and the buffers are
//! plain `Vec`s either way.

use rayon::prelude::*;

/// The huge page size the advice aims at (x86-64 and most aarch64 kernels).
const HUGE_PAGE: usize = 2 << 20;

/// An empty vector with room for `n` items, its memory advised to be backed by huge
/// pages (see the module documentation).
pub fn with_capacity<T>(n: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_spare(&mut v);
    v
}

/// The items of a parallel iterator of known length collected into a vector made by
/// [`with_capacity`] (written in place, in parallel).
pub fn collect<T: Send>(items: impl IndexedParallelIterator<Item = T>) -> Vec<T> {
    let mut v = with_capacity(items.len());
    v.par_extend(items);
    v
}

/// Advises that the spare capacity of `v` (not yet written, as after `reserve`) be backed
/// by huge pages. Only whole huge pages inside it are advised, so nothing else shares the
/// advice; below a huge page of spare room this does nothing.
pub fn advise_spare<T>(v: &mut Vec<T>) {
    let spare = v.spare_capacity_mut();
    let start = spare.as_mut_ptr() as usize;
    let end = start + std::mem::size_of_val(spare);
    let first = start.next_multiple_of(HUGE_PAGE);
    let last = end / HUGE_PAGE * HUGE_PAGE;
    if last > first {
        advise_huge(first, last - first);
    }
}

#[cfg(target_os = "linux")]
fn advise_huge(at: usize, len: usize) {
    // SAFETY: `at..at + len` is a whole number of pages inside one live allocation that the
    // caller holds mutably. MADV_HUGEPAGE changes only how the kernel may back those pages
    // (it never changes their contents, maps or unmaps anything), so no memory Rust can see
    // changes; a failure (huge pages not configured) leaves everything as it was.
    unsafe {
        libc::madvise(at as *mut libc::c_void, len, libc::MADV_HUGEPAGE);
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge(_at: usize, _len: usize) {}

#[cfg(test)]
mod tests {
    #[test]
    fn advised_buffers_are_ordinary_vectors() {
        let mut v: Vec<u64> = super::with_capacity(1 << 20);
        assert!(v.is_empty() && v.capacity() >= 1 << 20);
        v.extend(0..1 << 20);
        assert_eq!(v[12345], 12345);
        let mut small: Vec<u8> = super::with_capacity(10);
        super::advise_spare(&mut small);
        small.push(1);
        assert_eq!(small, [1]);
    }
}
