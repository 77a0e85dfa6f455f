//! The buffer a decoder holds while a record waits for the rest of its
//! bytes.
//!
//! A 7k record may claim up to the decoder's maximum record length (32 MiB
//! by default), and every byte after its start must be held until it is complete
//! (any later candidate may be the valid one). Held that long, the buffer
//! is megabytes of fresh memory, and on Linux its first touch costs one
//! page fault per 4 KiB, a large share of what a stream of headers that
//! each claim the maximum costs to scan. Asking for
//! transparent huge pages over the buffer turns 512 faults into one. The
//! advice changes no byte and no semantics; where the kernel does not
//! offer huge pages it is refused, and ignored.

/// Held buffers smaller than this stay on ordinary pages: honest streams
/// hold a few kilobytes between reads.
const ADVISE_FROM: usize = 4 << 20;

/// Past [`ADVISE_FROM`] the buffer grows fourfold, each growth copying
/// what is held, but never past [`Held::limit`] unless the bytes held need
/// it: untouched capacity still counts against a strict overcommit limit,
/// as vehicles often set.
const GROWTH: usize = 4;

/// Room for a read beyond what the decoder holds at most.
const SLACK: usize = 4 << 20;

/// Huge page size the advice is aligned to (x86-64 and aarch64 with 4 KiB pages).
#[cfg(target_os = "linux")]
const HUGE_PAGE: usize = 2 << 20;

/// A growable byte buffer that asks for huge pages once it is large.
#[derive(Debug, Default)]
pub(crate) struct Held {
    bytes: Vec<u8>,
    /// Capacity fourfold growth stops at.
    limit: usize,
}

impl Held {
    /// A buffer for a decoder that accepts records up to `max_record` bytes
    /// and so holds at most twice that (its drain policy) plus a read.
    pub(crate) fn for_records_up_to(max_record: usize) -> Self {
        Held { bytes: Vec::new(), limit: max_record.saturating_mul(2).saturating_add(SLACK) }
    }

    pub(crate) fn len(&self) -> usize {
        self.bytes.len()
    }

    pub(crate) fn capacity(&self) -> usize {
        self.bytes.capacity()
    }

    /// Drops the first `n` bytes (all of them when fewer are held).
    pub(crate) fn drop_front(&mut self, n: usize) {
        self.bytes.drain(..n.min(self.bytes.len()));
    }

    pub(crate) fn clear(&mut self) {
        self.bytes.clear();
    }

    pub(crate) fn take(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.bytes)
    }

    pub(crate) fn put(&mut self, bytes: Vec<u8>) {
        self.bytes = bytes;
    }

    /// Appends `more`.
    pub(crate) fn extend(&mut self, more: &[u8]) {
        let need = self.bytes.len() + more.len();
        if need > self.bytes.capacity() && need >= ADVISE_FROM {
            let target = (GROWTH * self.bytes.capacity()).min(self.limit);
            self.grow(need.max(target));
        }
        self.bytes.extend_from_slice(more);
    }

    /// Makes room for `n` bytes in all (at most [`Held::limit`]) in one
    /// growth, when the decoder knows it will hold that many: each growth
    /// on the way there would copy what is held into fresh pages.
    pub(crate) fn expect(&mut self, n: usize) {
        let n = n.min(self.limit);
        if n > self.bytes.capacity() && n >= ADVISE_FROM {
            self.grow(n);
        }
    }

    fn grow(&mut self, capacity: usize) {
        // Grown by hand rather than by `reserve`: a reallocation would
        // copy the bytes into fresh pages before the advice could be
        // given (and the kernel will not move a mapping once advised),
        // so the new buffer is advised first and filled after.
        let mut grown = Vec::with_capacity(capacity);
        advise_huge_pages(&mut grown);
        grown.extend_from_slice(&self.bytes);
        self.bytes = grown;
    }
}

/// Advises huge pages over the whole 2 MiB pages inside `v`'s allocation.
#[cfg(target_os = "linux")]
fn advise_huge_pages(v: &mut Vec<u8>) {
    let start = v.as_mut_ptr() as usize;
    let end = start + v.capacity();
    let from = start.next_multiple_of(HUGE_PAGE);
    let to = end - end % HUGE_PAGE;
    if to > from {
        // SAFETY: [from, to) lies inside the allocation `v` owns, and is
        // page-aligned as madvise requires. MADV_HUGEPAGE only changes how
        // the kernel backs those pages: their contents and the Vec's
        // invariants are untouched. A refusal (EINVAL where THP is not
        // built in) leaves ordinary pages, which is what we had.
        unsafe {
            libc::madvise(from as *mut libc::c_void, to - from, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages(_: &mut Vec<u8>) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_what_it_is_given_across_growth() {
        let mut h = Held::for_records_up_to(1 << 20);
        let mut expected = Vec::new();
        for i in 0..40u32 {
            let chunk: Vec<u8> = (0..(1 << 18)).map(|j| (i as usize * 7 + j) as u8).collect();
            h.extend(&chunk);
            expected.extend_from_slice(&chunk);
        }
        assert!(h.bytes.capacity() >= ADVISE_FROM);
        assert_eq!(h.take(), expected);
    }
}
