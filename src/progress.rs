//! How long work tells its caller how far it is: a stage's label and its
//! count done of a total. The library calls the hook; the command line
//! turns it into a progress bar (or nothing).

/// One report: `done` of `total` units of the stage `label`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stage {
    pub label: &'static str,
    pub done: u64,
    pub total: u64,
}

/// The hook long work reports to.
pub(crate) type Progress<'a> = &'a (dyn Fn(Stage) + Sync);

/// A hook that ignores every report.
pub fn silent(_: Stage) {}

/// Steps between two reports of an integration (a report per step would
/// cost more than the step of a small system).
pub(crate) const STEPS_PER_REPORT: usize = 512;
