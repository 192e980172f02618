//! The benches' one thread pool: jobs spread over a few threads, results in the jobs'
//! order (so a table reads the same whatever finished first). Shared by the examples with
//! `#[path = "common/parallel.rs"] mod parallel;`.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Threads to use when a bench is not told: the machine's cores, at most `cap`.
#[allow(dead_code)] // not every bench that shares this file asks the machine
pub fn default_threads(cap: usize) -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(cap))
}

/// Runs `job` on every item on `threads` threads (at least one), results in input order.
pub fn parallel<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    job: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let r = job(item);
                out.lock().expect("a bench thread panicked")[i] = Some(r);
            });
        }
    });
    out.into_inner()
        .expect("a bench thread panicked")
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}
