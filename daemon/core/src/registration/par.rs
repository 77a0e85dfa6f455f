//! A deterministic split of work over threads: the input is cut into
//! chunks of a fixed length (never into one chunk per thread), each chunk is
//! processed on its own, and the results come back in chunk order. So the
//! output depends on the chunk length only, and is bit-identical whatever
//! the number of threads, one included.

use std::cell::Cell;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

thread_local! {
    static SPARED: Cell<usize> = const { Cell::new(0) };
}

/// Work split from this thread from now on leaves `cores` of the machine's
/// cores to other threads. Niceness alone does not keep a lower-priority
/// split from delaying a thread that needs a core now: the on-board
/// worker's start-up and cold searches, split over both cores of a 2-core
/// payload computer, hold up the ping path.
pub fn spare_cores(cores: usize) {
    SPARED.with(|c| c.set(cores));
}

/// Threads to use: what the machine offers less what this thread spares,
/// at least one, at most `MAX_THREADS`.
pub fn threads() -> usize {
    let machine = std::thread::available_parallelism().map_or(1, |n| n.get());
    machine.saturating_sub(SPARED.with(Cell::get)).clamp(1, MAX_THREADS)
}

/// Beyond a few threads the merge and the memory bandwidth dominate. On
/// board the threads are the registration worker's, and inherit its
/// lowered priority (`registration.onboard.worker_nice`).
const MAX_THREADS: usize = 8;

/// `f` applied to each `chunk`-long run of `items` (the last may be
/// shorter), results in chunk order. Runs on the calling thread alone
/// when there is a single chunk or a single thread.
pub fn map_chunks<T, R, F>(items: &[T], chunk: usize, f: F) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(&[T]) -> R + Sync,
{
    map_chunks_with(items, chunk, threads(), f)
}

/// [`map_chunks`] on at most `threads` threads (tests compare thread counts).
pub fn map_chunks_with<T, R, F>(items: &[T], chunk: usize, threads: usize, f: F) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(&[T]) -> R + Sync,
{
    let chunk = chunk.max(1);
    let n = items.len().div_ceil(chunk);
    let threads = threads.clamp(1, n.max(1));
    if threads == 1 {
        return items.chunks(chunk).map(&f).collect();
    }
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<(usize, R)>> = Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                let mut mine = Vec::new();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let a = i * chunk;
                    let Some(part) = items.get(a..(a + chunk).min(items.len())) else { break };
                    mine.push((i, f(part)));
                }
                // A poisoned lock means another worker panicked; the scope
                // re-raises that panic, so what is pushed here is never read.
                if let Ok(mut d) = done.lock() {
                    d.extend(mine);
                }
            });
        }
    });
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_unstable_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_chunk_order_whatever_the_thread_count() {
        let items: Vec<u64> = (0..10_007).collect();
        let sums = |t| map_chunks_with(&items, 100, t, |c| c.iter().sum::<u64>());
        let one = sums(1);
        assert_eq!(one.len(), 101);
        assert_eq!(one.first(), Some(&4950));
        for t in [2, 3, 8] {
            assert_eq!(sums(t), one);
        }
        assert!(map_chunks_with(&items[..0], 100, 4, |c| c.len()).is_empty());
    }
}
