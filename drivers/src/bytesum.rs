//! Running byte sums over the bytes a decoder holds, so that checking a
//! candidate record's checksum costs the same whatever length it claims.
//!
//! The 7k checksum is the u32 sum of a record's bytes and PD0's the u16
//! sum (the low half of the same u32 sum). A scanner that resyncs one byte
//! after a bad candidate may examine a candidate every few bytes, each
//! claiming megabytes; summing each directly makes a crafted stream cost
//! the product of the two. Checkpoints every [`BLOCK`] bytes of the stream
//! turn each candidate's sum into two lookups and at most two short runs.

use std::ops::Range;

/// Stream bytes between checkpoints: small enough that the runs summed
/// directly per candidate stay short, large enough that the checkpoints
/// add little to the buffer they index.
pub const BLOCK: usize = 64;

const BLOCK_U64: u64 = BLOCK as u64;

/// Checkpoint sums over one byte stream.
///
/// Offsets are stream offsets, so checkpoints stay valid as the caller
/// drops consumed bytes from the front of its buffer and appends new ones
/// at the back. The one rule: a given stream offset always holds the same
/// byte; a caller that scans unrelated bytes (e.g. a reassembled payload)
/// calls [`ByteSums::reset`] first.
#[derive(Debug, Clone, Default)]
pub struct ByteSums {
    /// Index (stream offset / BLOCK) of the checkpoint in `sums[0]`.
    first: u64,
    /// `sums[i]`: wrapping sum of the stream bytes from checkpoint `first`
    /// to checkpoint `first + i` (so `sums[0] == 0`).
    sums: Vec<u32>,
    /// Bytes read to build checkpoints or to sum runs between them.
    work: u64,
}

impl ByteSums {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets every checkpoint: the next sums are over unrelated bytes.
    pub fn reset(&mut self) {
        self.sums.clear();
    }

    /// Bytes read so far: checkpoint building plus the short runs. Grows
    /// with the input, not with the lengths candidates claim.
    pub fn work(&self) -> u64 {
        self.work
    }

    /// Wrapping u32 sum of `d[range]`, where `d` holds the stream bytes
    /// from stream offset `base` on. A range reaching past `d` is cut at its end.
    pub fn sum(&mut self, d: &[u8], base: u64, range: Range<usize>) -> u32 {
        let (a, b) = (range.start, range.end.min(d.len()));
        if a >= b {
            return 0;
        }
        let end = base + d.len() as u64;
        // Each end goes to its nearer checkpoint, before or after it, as
        // long as that checkpoint's bytes are in `d`: the runs summed
        // directly are then at most half a block each, not a whole one.
        let ka = nearer(base + a as u64, base, end);
        let kb = nearer(base + b as u64, base, end);
        if ka >= kb {
            return self.direct(d.get(a..b));
        }
        // A scanner judging candidates one after another mostly asks for
        // checkpoints already built: only a range reaching past them
        // needs the checks and the building of `cover`.
        let known = match (self.at(ka), self.at(kb)) {
            (Some(ca), Some(cb)) => Some((ca, cb)),
            _ => None,
        };
        let Some((ca, cb)) = known.or_else(|| {
            self.cover(d, base, ka, kb);
            self.at(ka).zip(self.at(kb))
        }) else {
            return self.direct(d.get(a..b));
        };
        // Both checkpoints lie within d (see `nearer`), `ia < ib`.
        let ia = (ka * BLOCK_U64 - base) as usize;
        let ib = (kb * BLOCK_U64 - base) as usize;
        let total = cb.wrapping_sub(ca);
        let total = if ia < a {
            total.wrapping_sub(self.direct(d.get(ia..a)))
        } else {
            total.wrapping_add(self.direct(d.get(a..ia)))
        };
        if ib > b {
            total.wrapping_sub(self.direct(d.get(b..ib)))
        } else {
            total.wrapping_add(self.direct(d.get(ib..b)))
        }
    }

    fn at(&self, k: u64) -> Option<u32> {
        let i = usize::try_from(k.checked_sub(self.first)?).ok()?;
        self.sums.get(i).copied()
    }

    /// Makes checkpoints `ka..=kb` available, building them from `d` as needed.
    fn cover(&mut self, d: &[u8], base: u64, ka: u64, kb: u64) {
        let first_in_d = base.div_ceil(BLOCK_U64);
        let last = self.first + self.sums.len() as u64;
        // `last` is one past the last checkpoint: stale when the bytes
        // after that checkpoint are no longer in `d`, or when asked for
        // offsets before the first one kept.
        if self.sums.is_empty() || self.first > ka || last <= first_in_d {
            self.sums.clear();
            self.sums.push(0);
            self.first = first_in_d;
        } else if self.first < first_in_d {
            // Checkpoints before `d` index bytes already consumed (fewer
            // than all of them, as `last > first_in_d`); dropped once they
            // outnumber the rest, so that small steps cost no copying.
            let gone = usize::try_from(first_in_d - self.first).unwrap_or(usize::MAX);
            let gone = gone.min(self.sums.len() - 1);
            if gone >= self.sums.len() - gone {
                self.sums.drain(..gone);
                self.first = last - self.sums.len() as u64;
            }
        }
        let k = self.first + self.sums.len() as u64 - 1;
        if k >= kb {
            return;
        }
        // Built on through the last whole block held, not only to `kb`:
        // a scanner asks for a checkpoint or two past the last one per
        // candidate, and one long run costs less than many short ones.
        // Every held byte is summed at most once either way.
        let kend = kb.max((base + d.len() as u64) / BLOCK_U64);
        let mut acc = self.sums.last().copied().unwrap_or(0);
        let from = (k * BLOCK_U64 - base) as usize;
        let to = (kend * BLOCK_U64 - base) as usize;
        let run = d.get(from..to).unwrap_or_default();
        self.work += run.len() as u64;
        // One tight loop over whole blocks: a fixed-size sum the compiler
        // unrolls, appended through an exact-size iterator so that no
        // block pays a capacity check.
        self.sums.extend(run.chunks_exact(BLOCK).map(|block| {
            acc = acc.wrapping_add(block.iter().map(|&b| u32::from(b)).sum::<u32>());
            acc
        }));
    }

    fn direct(&mut self, run: Option<&[u8]>) -> u32 {
        let run = run.unwrap_or_default();
        self.work += run.len() as u64;
        if run.len() <= BLOCK {
            // The runs beside checkpoints are at most half a block: a plain
            // loop, without the set-up of the vectorised sum.
            return run.iter().fold(0u32, |acc, &b| acc + u32::from(b));
        }
        sum_bytes(run)
    }
}

/// The checkpoint nearest stream offset `at` among those whose stream
/// offsets lie in `[start, end]` (the bytes held); the one after `at` when
/// neither neighbour does (then the caller sums directly).
fn nearer(at: u64, start: u64, end: u64) -> u64 {
    let before = at / BLOCK_U64;
    let after = at.div_ceil(BLOCK_U64);
    let before_held = before * BLOCK_U64 >= start;
    let after_held = after * BLOCK_U64 <= end;
    match (before_held, after_held) {
        (true, true) if at - before * BLOCK_U64 <= after * BLOCK_U64 - at => before,
        (true, false) => before,
        _ => after,
    }
}

/// Wrapping u32 sum of `bytes`, summed in blocks the compiler vectorises.
pub fn sum_bytes(bytes: &[u8]) -> u32 {
    // Each 64 KiB block sums to < 2^24, so the inner sum cannot overflow and
    // stays a plain widening add.
    bytes
        .chunks(1 << 16)
        .fold(0u32, |acc, block| acc.wrapping_add(block.iter().map(|&b| u32::from(b)).sum::<u32>()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn naive(b: &[u8]) -> u32 {
        b.iter().fold(0u32, |acc, &x| acc.wrapping_add(u32::from(x)))
    }

    proptest! {
        /// Any stream, cut into any chunks and kept in a buffer drained from
        /// the front as a decoder does: every range sum agrees with the direct one.
        #[test]
        fn checkpoint_sums_agree_with_direct_sums(
            stream in proptest::collection::vec(any::<u8>(), 0..3000),
            cuts in proptest::collection::vec(1usize..700, 1..12),
            queries in proptest::collection::vec((any::<u16>(), any::<u16>()), 1..40),
            drains in proptest::collection::vec(0usize..400, 1..12),
        ) {
            let mut sums = ByteSums::new();
            let mut buf: Vec<u8> = Vec::new();
            let mut base = 0u64;
            let mut fed = 0usize;
            let mut step = 0usize;
            while fed < stream.len() {
                let n = cuts[step % cuts.len()].min(stream.len() - fed);
                buf.extend_from_slice(&stream[fed..fed + n]);
                fed += n;
                for (i, &(x, y)) in queries.iter().enumerate().skip(step % 3).step_by(3) {
                    let len = buf.len().max(1);
                    let (a, b) = (usize::from(x) % len, usize::from(y) % (len + 1));
                    let (a, b) = (a.min(b), a.max(b));
                    prop_assert_eq!(sums.sum(&buf, base, a..b), naive(&buf[a..b]), "query {}", i);
                }
                let d = drains[step % drains.len()].min(buf.len());
                buf.drain(..d);
                base += d as u64;
                if step % 5 == 4 {
                    // Forgetting every checkpoint is always allowed: the
                    // lookups that come first must then miss and rebuild.
                    sums.reset();
                }
                step += 1;
            }
        }

        #[test]
        fn sum_bytes_is_the_byte_sum(bytes in proptest::collection::vec(any::<u8>(), 0..200_000)) {
            prop_assert_eq!(sum_bytes(&bytes), naive(&bytes));
        }
    }

    #[test]
    fn work_grows_with_the_input_not_the_ranges() {
        let d: Vec<u8> = (0..1_000_000u32).map(|i| i as u8).collect();
        let mut sums = ByteSums::new();
        for start in (0..d.len() / 2).step_by(8) {
            let got = sums.sum(&d, 0, start..start + d.len() / 2);
            assert_eq!(got, naive(&d[start..start + d.len() / 2]));
        }
        // Checkpoints once over the input, plus at most half a block at
        // each end of every query.
        let queries = (d.len() / 2 / 8) as u64;
        assert!(sums.work() <= d.len() as u64 + queries * BLOCK as u64);
    }
}
