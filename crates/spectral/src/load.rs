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
    threads_for(requested, cores, running)
}

/// The rule of [`threads_available`]: of `cores`, those that the `running`
/// threads (the caller's included; unknown: none counted) leave idle, at
/// least 1 and at most `requested`.
pub fn threads_for(requested: usize, cores: usize, running: Option<usize>) -> usize {
    let idle = match running {
        Some(r) => cores.saturating_sub(r.saturating_sub(1)),
        None => cores,
    };
    requested.min(idle).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_solve_takes_the_cores_other_work_leaves() {
        // (requested, cores, running incl. the caller) → threads
        for (req, cores, running, want) in [
            (2, 2, Some(1), 2), // idle machine
            (2, 2, Some(2), 1), // one busy loop beside the caller
            (2, 2, Some(3), 1), // two busy loops: at least one thread
            (8, 16, Some(4), 8),
            (8, 16, Some(12), 5),
            (4, 2, None, 2), // unknown load: the cores
            (1, 16, Some(1), 1),
        ] {
            assert_eq!(
                threads_for(req, cores, running),
                want,
                "{req} {cores} {running:?}"
            );
        }
        assert_eq!(threads_available(1), 1);
    }
}
