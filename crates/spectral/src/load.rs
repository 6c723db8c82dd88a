//! How many threads a solve should use right now: no more than the cores
//! that other runnable work leaves free.
//!
//! A solve with two threads splits its block solves in two column groups
//! and waits for both; on a machine whose cores are busy with other work the
//! scheduler runs the two halves at different times and the solve ends up
//! slower than on one thread (measured: the Sumner elephant, 13.0 s on one
//! thread against 15.8 s on two with two busy processes on this 2-core
//! machine). So `solve_eigen` asks for at most the idle cores.
//!
//! Reads `procs_running` of /proc/stat (Linux); elsewhere, or when it cannot
//! be read, the requested count is used.

/// Threads to use for a solve that asks for `requested` (≥ 1).
pub fn threads_available(requested: usize) -> usize {
    if requested <= 1 {
        return 1;
    }
    let cores = std::thread::available_parallelism().map_or(requested, |n| n.get());
    let running = std::fs::read_to_string("/proc/stat").ok().and_then(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("procs_running "))
            .and_then(|v| v.trim().parse::<usize>().ok())
    });
    match running {
        // this thread is one of the running ones
        Some(r) => requested
            .min(cores.saturating_sub(r.saturating_sub(1)))
            .max(1),
        None => requested.min(cores).max(1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_stays_one_and_more_is_bounded_by_the_cores() {
        assert_eq!(threads_available(1), 1);
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let t = threads_available(64);
        assert!((1..=cores).contains(&t), "{t} of {cores}");
    }
}
