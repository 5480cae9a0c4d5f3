//! Progress and messages from long work, for whoever drives the library.
//!
//! The library never prints and never draws progress bars: its long-running calls take an
//! [`Observer`] and report through it. The `phasemag` command line draws indicatif bars on
//! stderr (hidden when stderr is not a terminal) and prints the messages; a notebook or a
//! service can log them, or pass [`Quiet`].

/// Receives progress and messages from long work. Both methods have empty defaults.
pub trait Observer: Sync {
    /// `done` of `total` items of `task` are finished (usually frames; `task` names the
    /// phase, e.g. "analysing", "magnifying"). Called from the thread doing the work.
    fn progress(&self, task: &str, done: u64, total: u64) {
        let _ = (task, done, total);
    }

    /// A line worth telling the user (a choice the library made, a summary).
    fn message(&self, line: &str) {
        let _ = line;
    }

    /// `true` asks long work to stop: it returns [`crate::Error::Cancelled`] at its next frame
    /// (the α-sweep study checks between frames; `magnify_frames` callers stop through their
    /// frame reader). Default: never.
    fn cancelled(&self) -> bool {
        false
    }
}

/// Reports nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quiet;

impl Observer for Quiet {}

/// Collects messages (tests, and callers that show them later).
#[derive(Debug, Default)]
pub struct Collect {
    lines: std::sync::Mutex<Vec<String>>,
}

impl Collect {
    /// The messages so far.
    pub fn lines(&self) -> Vec<String> {
        self.lines.lock().expect("messages").clone()
    }
}

impl Observer for Collect {
    fn message(&self, line: &str) {
        self.lines.lock().expect("messages").push(line.to_string());
    }
}

/// Counts `done` of `total` for an observer, from any thread.
pub(crate) struct Progress<'a> {
    observer: &'a dyn Observer,
    task: String,
    total: u64,
    done: std::sync::atomic::AtomicU64,
}

impl<'a> Progress<'a> {
    /// Start `task` of `total` items (reports 0 done).
    pub(crate) fn new(
        observer: &'a dyn Observer,
        task: impl Into<String>,
        total: u64,
    ) -> Progress<'a> {
        let p = Progress {
            observer,
            task: task.into(),
            total,
            done: Default::default(),
        };
        observer.progress(&p.task, 0, total);
        p
    }

    /// One more item done.
    pub(crate) fn inc(&self) {
        let d = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        self.observer.progress(&self.task, d, self.total);
    }
}
