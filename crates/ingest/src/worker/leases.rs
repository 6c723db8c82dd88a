//! Lease renewal on a thread of its own: nothing else runs on it, and the
//! store renews over a connection of its own, so neither a slow call of
//! this process nor a long index rebuild makes a lease lapse.

use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use heatseek_store::Store;

/// Renews every lease the store holds for this process every third of
/// `lease`, until dropped (after the last leased task finished).
pub struct LeaseRenewer {
    stop: Arc<(Mutex<bool>, Condvar)>,
    thread: Option<JoinHandle<()>>,
}

impl LeaseRenewer {
    pub fn start(store: Arc<dyn Store>, lease: Duration) -> LeaseRenewer {
        let stop = Arc::new((Mutex::new(false), Condvar::new()));
        let s = stop.clone();
        let thread = std::thread::Builder::new()
            .name("heatseek-leases".into())
            .spawn(move || {
                while !pause(&s, lease / 3) {
                    match store.renew_leases(lease) {
                        Ok(lost) => {
                            for id in lost {
                                tracing::warn!(
                                    task = id,
                                    "lost the lease on a task being processed (it lapsed and \
                                     another worker took it): this process's result will be \
                                     discarded"
                                );
                            }
                        }
                        Err(e) => tracing::warn!(error = %e, "cannot renew leases"),
                    }
                }
            })
            .expect("spawn lease thread");
        LeaseRenewer {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for LeaseRenewer {
    fn drop(&mut self) {
        let (flag, cv) = &*self.stop;
        *flag.lock().unwrap_or_else(|e| e.into_inner()) = true;
        cv.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Waits `d`, or until `stop` is set; returns whether it was.
pub(super) fn pause(stop: &(Mutex<bool>, Condvar), d: Duration) -> bool {
    let (flag, cv) = stop;
    let stopped = flag.lock().unwrap_or_else(|e| e.into_inner());
    if *stopped {
        return true;
    }
    *cv.wait_timeout(stopped, d)
        .unwrap_or_else(|e| e.into_inner())
        .0
}
