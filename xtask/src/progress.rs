//! Progress lines on stderr, only when stderr is a terminal.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// A throttled `label: NN%` line, rewritten in place.
pub struct Progress {
    label: String,
    enabled: bool,
    last: Mutex<Option<Instant>>,
}

impl Progress {
    /// A progress line for `label`.
    pub fn new(label: &str) -> Self {
        Self {
            label: label.to_string(),
            enabled: std::io::stderr().is_terminal(),
            last: Mutex::new(None),
        }
    }

    /// Reports the fraction done (0..=1), at most ten times a second.
    pub fn update(&self, frac: f64) {
        if !self.enabled {
            return;
        }
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        if frac < 1.0 && last.is_some_and(|l| now - l < Duration::from_millis(100)) {
            return;
        }
        *last = Some(now);
        eprint!(
            "\r{}: {:3.0}%",
            self.label,
            (frac * 100.0).clamp(0.0, 100.0)
        );
        let _ = std::io::stderr().flush();
    }

    /// Ends the line.
    pub fn finish(&self) {
        if self.enabled && self.last.lock().map(|l| l.is_some()).unwrap_or(false) {
            eprintln!("\r{}: done", self.label);
        }
    }
}
