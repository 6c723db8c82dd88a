//! Fault points, for the crash and fault tests of the real binary.
//!
//! `HEATSEEK_TEST_FAULT=<point>` stops the process at that point of its
//! work: it prints `fault point <point> reached` on stderr and waits for
//! ever, so that a test can kill it exactly there (SIGKILL between a
//! computation and its commit, say). `HEATSEEK_TEST_FAULT=<point>:hold`
//! stops there each time until a line arrives on stdin, so that a test can
//! do something (stop the database) while the process is there and then
//! let it go on: `go` lets this one time pass, `free` this one and every
//! later one. Unset, as everywhere but in tests, a point costs one read of
//! a cached value.
//!
//! Points: `task.leased` (an ingest task taken, nothing computed),
//! `commit.before` (computed, not yet written), `commit.stored` (written
//! and acknowledged by the store, not yet in this process's indexes).

use std::io::BufRead;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, OnceLock};

/// The configured point and whether it only holds (see the module).
fn configured() -> &'static Option<(String, bool)> {
    static FAULT: OnceLock<Option<(String, bool)>> = OnceLock::new();
    FAULT.get_or_init(|| {
        let v = std::env::var("HEATSEEK_TEST_FAULT").ok()?;
        let v = v.trim();
        if v.is_empty() {
            return None;
        }
        Some(match v.strip_suffix(":hold") {
            Some(p) => (p.to_string(), true),
            None => (v.to_string(), false),
        })
    })
}

/// Stops here if `HEATSEEK_TEST_FAULT` names this point.
pub fn point(name: &str) {
    static FREE: AtomicBool = AtomicBool::new(false);
    static STDIN: Mutex<()> = Mutex::new(());
    let Some((point, hold)) = configured() else {
        return;
    };
    if point != name || FREE.load(Ordering::SeqCst) {
        return;
    }
    eprintln!("fault point {name} reached");
    if !*hold {
        loop {
            std::thread::park();
        }
    }
    // One holder reads at a time; each line releases one.
    let _one = STDIN.lock().unwrap_or_else(|e| e.into_inner());
    if FREE.load(Ordering::SeqCst) {
        return;
    }
    let mut line = String::new();
    let _ = std::io::stdin().lock().read_line(&mut line);
    if line.trim() == "free" || line.is_empty() {
        FREE.store(true, Ordering::SeqCst);
    }
    eprintln!("fault point {name} released");
}
