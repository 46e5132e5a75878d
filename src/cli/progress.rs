//! Progress bars: shown on a terminal, silent otherwise (logs and CI stay readable).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A terminal progress bar, as the library's [`omniloc_core::progress::Progress`].
pub struct Bar(pub ProgressBar);

impl std::ops::Deref for Bar {
    type Target = ProgressBar;
    fn deref(&self) -> &ProgressBar {
        &self.0
    }
}

impl omniloc_core::progress::Progress for Bar {
    fn set_length(&self, steps: u64) {
        self.0.set_length(steps);
    }
    fn inc(&self, steps: u64) {
        self.0.inc(steps);
    }
    fn println(&self, line: &str) {
        self.0.println(line);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

pub fn bar(what: &str) -> Bar {
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    Bar(bar)
}

/// A bar per named part of a longer job, for the library's progress factories.
pub fn boxed(what: &str) -> Box<dyn omniloc_core::progress::Progress> {
    Box::new(bar(what))
}
