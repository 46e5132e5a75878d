//! Progress of long work, shown as the caller likes: the `omniloc` binary draws bars, a program
//! may log or ignore it. The library takes a `&dyn Progress`, never a terminal type.

/// What long work reports. Every method has a do-nothing default.
pub trait Progress: Send + Sync {
    /// The work has this many steps.
    fn set_length(&self, _steps: u64) {}
    /// `steps` more are done.
    fn inc(&self, _steps: u64) {}
    /// A line for people while the work goes on (a warning); a bar prints it above itself.
    fn println(&self, _line: &str) {}
    /// The work is over.
    fn finish(&self) {}
}

/// Progress nobody watches.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {}

/// Makes a [`Progress`] for each named part of a longer job (one per training log, say).
pub type ProgressFactory<'a> = dyn Fn(&str) -> Box<dyn Progress> + 'a;

/// A factory of [`Silent`] progress.
pub fn silent(_: &str) -> Box<dyn Progress> {
    Box::new(Silent)
}
