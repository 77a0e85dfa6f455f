//! Finding the next DRF start: protocol version 5, any offset field, then
//! the sync pattern (`05 00 ?? ?? FF FF 00 00`).
//!
//! memchr's `memmem` is the search, and it skips bytes with no candidate
//! in them faster than anything here. Its cost per call, though, is set-up
//! that a stream of candidates a few dozen bytes apart pays once per
//! candidate: a scanner rejects one and searches again from the next byte.
//! So the 64 positions after the search's start are tested first at once,
//! one compare per byte value and position, and only a stretch with no
//! candidate in it falls through to `memmem`.

use memchr::arch::all::packedpair::HeuristicFrequencyRank;
use memchr::memmem;

use super::network::NF_LEN;

/// Positions tested at once before the pattern search takes over.
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
const WINDOW: usize = 64;

/// Bytes a window reads: its positions and one more 16-byte lane, of
/// which the pattern needs the first seven.
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
const WINDOW_READ: usize = WINDOW + 16;

/// Byte frequencies for the pattern search in 7k data. memchr's default
/// ranking is tuned for text, where 0x00 is rare and 0xFF the most common
/// byte, so it would search the sync pattern by its two zero bytes. Binary
/// records are full of zeros (a hostile stream of headers most of all) and
/// seldom hold 0xFF 0xFF: ranked this way the search stops once per sync
/// pattern, not at every pair of zeros.
struct SyncRank;

impl HeuristicFrequencyRank for SyncRank {
    fn rank(&self, byte: u8) -> u8 {
        match byte {
            0xFF => 0,
            0x00 => 255,
            _ => 128,
        }
    }
}

/// The search for network frame starts: protocol version 5 and the
/// network frame's own length as its offset field (`05 00 24 00`).
/// Ranked as [`SyncRank`] ranks 7k data, the search stops where both 0x05
/// and 0x24 sit in place; memchr's text ranking would take 0x05 and 0x00,
/// and so stop at every DRF header of a stream read as network frames.
pub(crate) fn network_frame_finder() -> memmem::Finder<'static> {
    memmem::FinderBuilder::new()
        .build_forward_with_ranker(SyncRank, &[5, 0, NF_LEN as u8, 0])
        .into_owned()
}

/// The search for DRF starts.
#[derive(Debug)]
pub(crate) struct DrfSearch {
    sync: memmem::Finder<'static>,
}

impl DrfSearch {
    pub(crate) fn new() -> Self {
        let sync = memmem::FinderBuilder::new()
            .build_forward_with_ranker(SyncRank, &[0xFF, 0xFF, 0x00, 0x00])
            .into_owned();
        Self { sync }
    }

    /// Start of the first DRF candidate at or after `from` in `d`.
    #[inline]
    pub(crate) fn find(&self, d: &[u8], from: usize) -> Option<usize> {
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        if let Some(window) = d.get(from..).and_then(|w| w.first_chunk()) {
            let hits = window_hits(window);
            if hits != 0 {
                return Some(from + hits.trailing_zeros() as usize);
            }
            return self.search(d, from + WINDOW);
        }
        self.search(d, from)
    }

    fn search(&self, d: &[u8], from: usize) -> Option<usize> {
        let mut at = from + 4;
        while let Some(rel) = d.get(at..).and_then(|s| self.sync.find(s)) {
            let start = at + rel - 4;
            if d.get(start..start + 2) == Some(&[5, 0]) {
                return Some(start);
            }
            at += rel + 1;
        }
        None
    }
}

/// Bit `j` set when a DRF start is at `w[j]`, for `j` below [`WINDOW`].
///
/// SSE2 is part of the x86-64 baseline (and required by the cfg), so this
/// needs no feature detection: one
/// compare per byte value over four 16-byte lanes and the lane after them,
/// then the six byte positions of the pattern lined up by shifts.
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
fn window_hits(w: &[u8; WINDOW_READ]) -> u64 {
    use std::arch::x86_64::{
        __m128i, _mm_cmpeq_epi8, _mm_loadu_si128, _mm_movemask_epi8, _mm_set1_epi8,
        _mm_setzero_si128,
    };
    let (mut fives, mut zeros, mut ones) = (0u128, 0u128, 0u128);
    for lane in 0..WINDOW_READ / 16 {
        // SAFETY: this is only built where SSE2 is enabled, so these
        // intrinsics are available; each load reads 16 bytes at `lane * 16`, which
        // lie inside the `WINDOW_READ`-byte array `w` borrows.
        let (f, z, o) = unsafe {
            let v = _mm_loadu_si128(w.as_ptr().add(lane * 16).cast::<__m128i>());
            (
                _mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8(5))),
                _mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_setzero_si128())),
                _mm_movemask_epi8(_mm_cmpeq_epi8(v, _mm_set1_epi8(-1))),
            )
        };
        // movemask sets only the low 16 bits.
        let at = 16 * lane as u32;
        fives |= u128::from(f as u16) << at;
        zeros |= u128::from(z as u16) << at;
        ones |= u128::from(o as u16) << at;
    }
    let hits = fives & (zeros >> 1) & (ones >> 4) & (ones >> 5) & (zeros >> 6) & (zeros >> 7);
    hits as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn naive(d: &[u8], from: usize) -> Option<usize> {
        (from..d.len().saturating_sub(7))
            .find(|&i| matches!(d.get(i..i + 8), Some([5, 0, _, _, 0xFF, 0xFF, 0, 0])))
    }

    proptest! {
        /// Streams made of the pattern's own bytes, so that near misses
        /// and candidates at every distance and window edge are common.
        #[test]
        fn finds_what_a_byte_by_byte_search_finds(
            d in proptest::collection::vec(prop_oneof![Just(5u8), Just(0u8), Just(0xFFu8), any::<u8>()], 0..400),
            from in 0usize..400,
        ) {
            let s = DrfSearch::new();
            prop_assert_eq!(s.find(&d, from), naive(&d, from));
        }
    }

    #[test]
    fn finds_headers_back_to_back_and_at_each_window_edge() {
        let header = [5u8, 0, 60, 0, 0xFF, 0xFF, 0, 0];
        for gap in [0usize, 1, 55, 56, 57, 63, 64, 65, 71, 72, 200] {
            let mut d = vec![0u8; gap];
            d.extend_from_slice(&header);
            d.extend_from_slice(&[0u8; 100]);
            for from in 0..=gap {
                assert_eq!(DrfSearch::new().find(&d, from), Some(gap), "gap {gap} from {from}");
            }
            assert_eq!(DrfSearch::new().find(&d, gap + 1), None);
        }
    }
}
