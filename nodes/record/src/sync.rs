//! The recording's fsync, on a thread of its own.
//!
//! Ending a chunk every 0.5 s hands the data to the OS, which is enough for a
//! kill -9. A power cut (in a car, every switch-off of a box without its own
//! battery) also loses what the OS still holds in memory, by default up to
//! 30 s of it. So the recording is flushed to the disk every
//! `[record] sync_s`. An fsync can take tens of milliseconds on flash, and the
//! recording loop must not wait for it: its publishers block while its
//! subscribers are full (`RetryUntilDelivered`). The loop only asks; this
//! thread syncs.

use std::fmt;
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the sync thread has done so far.
#[derive(Default)]
struct Tally {
    done: AtomicU64,
    failed: AtomicU64,
    slowest_us: AtomicU64,
}

/// The tally of a [`Syncer`] when it stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncReport {
    /// The interval asked for.
    pub interval: Duration,
    /// Syncs that succeeded.
    pub done: u64,
    /// Syncs that failed (each was printed).
    pub failed: u64,
    /// Asks dropped because a sync was still running and another was queued.
    pub skipped: u64,
    /// The slowest sync.
    pub slowest: Duration,
}

impl fmt::Display for SyncReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let times = if self.done == 1 { "time" } else { "times" };
        write!(f, "synced to disk {} {times} at most every {:?}, slowest {:.1} ms", self.done, self.interval, self.slowest.as_secs_f64() * 1e3)?;
        if self.failed > 0 {
            write!(f, ", {} failed", self.failed)?;
        }
        if self.skipped > 0 {
            write!(f, ", {} skipped while one ran", self.skipped)?;
        }
        Ok(())
    }
}

/// Runs a sync on its own thread when asked, at most once per interval. Each
/// ask hands the thread a `T`: a handle on the file open at that moment.
pub struct Syncer<T> {
    tx: Option<SyncSender<T>>,
    tally: Arc<Tally>,
    thread: Option<JoinHandle<()>>,
    interval: Duration,
    last: Option<Instant>,
    skipped: u64,
}

impl<T: Send + 'static> Syncer<T> {
    /// Start the thread. `sync` flushes the recording (`File::sync_data` on a
    /// second handle on it); a failure is printed (its error names the file),
    /// counted, and the recording goes on.
    pub fn start(interval: Duration, mut sync: impl FnMut(T) -> io::Result<()> + Send + 'static) -> io::Result<Syncer<T>> {
        // One ask can wait while a sync runs; more would only repeat it.
        let (tx, rx) = sync_channel::<T>(1);
        let tally = Arc::new(Tally::default());
        let t = Arc::clone(&tally);
        let thread = std::thread::Builder::new().name("record-sync".into()).spawn(move || {
            while let Ok(handle) = rx.recv() {
                let start = Instant::now();
                match sync(handle) {
                    Ok(()) => {
                        t.done.fetch_add(1, Ordering::Relaxed);
                        t.slowest_us.fetch_max(start.elapsed().as_micros() as u64, Ordering::Relaxed);
                    }
                    Err(e) => {
                        t.failed.fetch_add(1, Ordering::Relaxed);
                        eprintln!("record: warning: cannot sync to disk ({e}); recording on, but a power cut may lose more than {interval:?}");
                    }
                }
            }
        })?;
        Ok(Syncer { tx: Some(tx), tally, thread: Some(thread), interval, last: None, skipped: 0 })
    }

    /// Call after data was handed to the OS: asks for a sync of what `handle`
    /// gives when `interval` has passed since the last ask (or there was none).
    /// Never blocks. Returns whether it asked.
    pub fn after_write(&mut self, now: Instant, handle: impl FnOnce() -> io::Result<T>) -> bool {
        if self.last.is_some_and(|l| now.duration_since(l) < self.interval) {
            return false;
        }
        self.last = Some(now);
        let h = match handle() {
            Ok(h) => h,
            Err(e) => {
                self.tally.failed.fetch_add(1, Ordering::Relaxed);
                eprintln!("record: warning: cannot sync to disk ({e}); recording on");
                return false;
            }
        };
        match self.tx.as_ref().map(|tx| tx.try_send(h)) {
            Some(Ok(())) => true,
            Some(Err(TrySendError::Full(_))) => {
                self.skipped += 1;
                false
            }
            Some(Err(TrySendError::Disconnected(_))) | None => false,
        }
    }

    /// Let the thread finish what was asked, stop it and return the tally.
    pub fn stop(mut self) -> SyncReport {
        drop(self.tx.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        SyncReport {
            interval: self.interval,
            done: self.tally.done.load(Ordering::Relaxed),
            failed: self.tally.failed.load(Ordering::Relaxed),
            skipped: self.skipped,
            slowest: Duration::from_micros(self.tally.slowest_us.load(Ordering::Relaxed)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc::channel;

    fn ok() -> io::Result<()> {
        Ok(())
    }

    #[test]
    fn a_sync_is_asked_for_at_most_once_per_interval() {
        // Each sync reports that it ran, so that the test asks again only after it.
        let (ran, has_run) = channel::<()>();
        let mut s = Syncer::start(Duration::from_secs(2), move |()| {
            ran.send(()).unwrap();
            Ok(())
        })
        .unwrap();
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        assert!(s.after_write(at(0), ok), "the first write asks at once");
        has_run.recv().unwrap();
        assert!(!s.after_write(at(500), ok));
        assert!(!s.after_write(at(1999), ok));
        assert!(s.after_write(at(2000), ok));
        has_run.recv().unwrap();
        assert!(!s.after_write(at(3000), ok));
        assert!(s.after_write(at(4500), ok));
        let r = s.stop();
        assert_eq!((r.done, r.failed, r.skipped), (3, 0, 0), "{r}");
        assert!(has_run.try_recv().is_ok(), "stop waits for the sync asked for last");
        assert!(r.to_string().starts_with("synced to disk 3 times at most every 2s, slowest "), "{r}");
    }

    #[test]
    fn a_slow_sync_does_not_hold_the_loop_up() {
        // The sync blocks until the test lets it go: the asks meanwhile return, one
        // waits in the queue and the rest are counted as skipped.
        let (go, wait) = channel::<()>();
        let (started, is_started) = channel::<()>();
        let mut s = Syncer::start(Duration::from_millis(1), move |()| {
            started.send(()).unwrap();
            wait.recv().unwrap();
            Ok(())
        })
        .unwrap();
        let t0 = Instant::now();
        assert!(s.after_write(t0, ok));
        is_started.recv().unwrap();
        assert!(s.after_write(t0 + Duration::from_millis(10), ok), "one ask is queued");
        assert!(!s.after_write(t0 + Duration::from_millis(20), ok), "a third is dropped");
        assert!(!s.after_write(t0 + Duration::from_millis(30), ok));
        go.send(()).unwrap();
        is_started.recv().unwrap();
        go.send(()).unwrap();
        let r = s.stop();
        assert_eq!((r.done, r.failed, r.skipped), (2, 0, 2), "{r}");
        assert!(r.to_string().ends_with(", 2 skipped while one ran"), "{r}");
    }

    #[test]
    fn a_failing_sync_is_counted_and_the_recording_goes_on() {
        let mut s = Syncer::start(Duration::ZERO, |()| Err(io::Error::other("the disk is gone"))).unwrap();
        let t0 = Instant::now();
        assert!(s.after_write(t0, ok));
        let r = s.stop();
        assert_eq!((r.done, r.failed), (0, 1), "{r}");
        assert!(r.to_string().starts_with("synced to disk 0 times") && r.to_string().contains(", 1 failed"), "{r}");
        // No handle to hand over (the file could not be opened twice): not asked, counted.
        let mut s = Syncer::start(Duration::ZERO, |()| Ok(())).unwrap();
        assert!(!s.after_write(t0, || Err(io::Error::other("run-0002.mcap: no second handle on it"))));
        let r = s.stop();
        assert_eq!((r.done, r.failed), (0, 1), "{r}");
    }
}
