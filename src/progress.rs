//! Progress reporting and cancellation for long work (slicing, finishing passes,
//! simulation, streaming). The library reports; the command line or GUI displays.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// A cheap, clonable handle through which long work reports progress and learns that it
/// should stop. `Progress::none()` reports nowhere and is never cancelled.
#[derive(Clone, Default)]
pub struct Progress {
    inner: Arc<Inner>,
}

#[derive(Default)]
struct Inner {
    cancelled: AtomicBool,
    done: AtomicU64,
    total: AtomicU64,
    listener: Option<Box<dyn Fn(u64, u64) + Send + Sync>>,
}

impl Progress {
    /// A handle that reports nowhere.
    pub fn none() -> Self {
        Self::default()
    }
    /// A handle that calls `listener(done, total)` whenever progress advances.
    pub fn with_listener(listener: impl Fn(u64, u64) + Send + Sync + 'static) -> Self {
        Progress {
            inner: Arc::new(Inner {
                listener: Some(Box::new(listener)),
                ..Default::default()
            }),
        }
    }
    /// Sets the amount of work to do, in any unit, and resets what is done.
    pub fn start(&self, total: u64) {
        self.inner.total.store(total, Ordering::Relaxed);
        self.inner.done.store(0, Ordering::Relaxed);
        self.notify();
    }
    /// Records `n` more units done.
    pub fn advance(&self, n: u64) {
        self.inner.done.fetch_add(n, Ordering::Relaxed);
        self.notify();
    }
    /// Units done and total so far.
    pub fn position(&self) -> (u64, u64) {
        (
            self.inner.done.load(Ordering::Relaxed),
            self.inner.total.load(Ordering::Relaxed),
        )
    }
    /// Asks the work to stop at its next check.
    pub fn cancel(&self) {
        self.inner.cancelled.store(true, Ordering::Relaxed);
    }
    /// True once [`Progress::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.inner.cancelled.load(Ordering::Relaxed)
    }
    /// `Err(cancelled)` once cancelled: `progress.check()?` in a loop.
    pub fn check(&self) -> crate::Result<()> {
        if self.is_cancelled() {
            Err(crate::Error::cancelled())
        } else {
            Ok(())
        }
    }
    fn notify(&self) {
        if let Some(l) = &self.inner.listener {
            l(
                self.inner.done.load(Ordering::Relaxed),
                self.inner.total.load(Ordering::Relaxed),
            );
        }
    }
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (d, t) = self.position();
        write!(f, "Progress({d}/{t}, cancelled: {})", self.is_cancelled())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cancel_is_seen_by_clones() {
        let p = Progress::none();
        let q = p.clone();
        assert!(q.check().is_ok());
        p.cancel();
        assert_eq!(q.check().unwrap_err().kind, crate::ErrorKind::Cancelled);
    }

    #[test]
    fn listener_sees_advances() {
        let seen = Arc::new(AtomicU64::new(0));
        let s = seen.clone();
        let p = Progress::with_listener(move |d, _| s.store(d, Ordering::Relaxed));
        p.start(10);
        p.advance(3);
        p.advance(4);
        assert_eq!(seen.load(Ordering::Relaxed), 7);
        assert_eq!(p.position(), (7, 10));
    }
}
