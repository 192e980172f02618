//! Progress of the long commands (`process`, `export`, `metrics`, `calibrate`) on standard
//! error, with indicatif: a bar with the rate and the time left where the amount of work is
//! known, a spinner with the time so far where it is one call into `core`.
//!
//! Drawn only on a terminal: when standard error is not one (piped, redirected to a file)
//! or `CI` is set, every bar is hidden and prints nothing, so logs and scripts see the
//! commands' own lines alone. `core` stays unaware: its batch functions read their samples
//! through [`SampleSource`], and [`Ticking`] counts those reads.

use std::io::IsTerminal as _;
use std::ops::Range;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressFinish, ProgressStyle};
use laptrace_core::instrument::SampleSource;
use laptrace_core::profile::ImuSample;

/// Whether progress is drawn: standard error is a terminal and `CI` is not set.
pub fn shown() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("CI").is_none()
}

fn new_bar(len: Option<u64>) -> ProgressBar {
    if !shown() {
        return ProgressBar::hidden();
    }
    let bar = match len {
        Some(n) => ProgressBar::new(n),
        None => ProgressBar::new_spinner(),
    };
    bar.set_draw_target(ProgressDrawTarget::stderr());
    // Gone from the screen when done or dropped (an error then stands on its own line).
    bar.with_finish(ProgressFinish::AndClear)
}

/// A bar over `len` bytes, e.g. of a file being read.
pub fn bytes(len: u64, what: &str) -> ProgressBar {
    let bar = new_bar(Some(len));
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec}, {eta} left",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(what.to_owned());
    bar
}

/// A bar over `len` items of `unit` (e.g. `samples`).
pub fn items(len: u64, what: &str, unit: &str) -> ProgressBar {
    let bar = new_bar(Some(len));
    let template = format!(
        "{{msg}} [{{bar:30}}] {{human_pos}}/{{human_len}} {unit} {{per_sec}}, {{eta}} left"
    );
    bar.set_style(
        ProgressStyle::with_template(&template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(what.to_owned());
    bar
}

/// A spinner with the time so far, for one call whose progress cannot be seen.
pub fn spinner(what: &str) -> ProgressBar {
    let bar = new_bar(None);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_message(what.to_owned());
    bar.enable_steady_tick(Duration::from_millis(120));
    bar
}

/// A [`SampleSource`] that advances `bar` by the samples of every read: a batch function
/// that reads its input several times (the offline pass's three sweeps) shows all of them
/// on one bar of `passes × len` samples.
#[derive(Debug)]
pub struct Ticking<'a, S> {
    inner: &'a mut S,
    bar: ProgressBar,
}

impl<'a, S: SampleSource> Ticking<'a, S> {
    /// `inner` read through, counted on `bar`.
    pub fn new(inner: &'a mut S, bar: ProgressBar) -> Self {
        Self { inner, bar }
    }
}

impl<S: SampleSource> SampleSource for Ticking<'_, S> {
    type Error = S::Error;

    fn len(&self) -> usize {
        self.inner.len()
    }

    fn read(&mut self, range: Range<usize>, out: &mut Vec<ImuSample>) -> Result<(), S::Error> {
        let n = range.len() as u64;
        self.inner.read(range, out)?;
        self.bar.inc(n);
        Ok(())
    }
}
