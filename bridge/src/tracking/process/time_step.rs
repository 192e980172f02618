//! The one sample period the batch trackers take (the median step of the time stamps) and
//! the gaps, reported on stderr, never silently bridged.

use super::samples::RecordingInfo;

/// A step this many times the median is a gap.
const GAP_FACTOR: f64 = 1.5;

/// The sample period the trackers are given and what the time stamps said about it.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeStep {
    /// The median step, seconds.
    pub median_s: f64,
    /// Smallest and largest step, seconds.
    pub min_s: f64,
    /// Largest step, seconds.
    pub max_s: f64,
    /// Steps over `GAP_FACTOR` × the median: `(index of the sample after it, step)`.
    pub gaps: Vec<(usize, f64)>,
}

/// The median step of `times_s` and the gaps.
pub fn time_step(times_s: &[f64]) -> TimeStep {
    let mut step = step_summary(times_s.windows(2).map(|w| w[1] - w[0]).collect());
    let mut gaps = GapFinder::new(step.median_s);
    for &t_s in times_s {
        gaps.push(t_s);
    }
    step.gaps = gaps.gaps;
    step
}

/// [`TimeStep`] without its gaps, from the steps between consecutive samples (sorted here,
/// in place; a caller that cannot keep the times finds the gaps with a [`GapFinder`]).
pub fn step_summary(mut steps_s: Vec<f64>) -> TimeStep {
    let mut step = TimeStep {
        median_s: f64::NAN,
        min_s: f64::NAN,
        max_s: f64::NAN,
        gaps: Vec::new(),
    };
    if !steps_s.is_empty() {
        steps_s.sort_by(f64::total_cmp);
        step.median_s = steps_s[steps_s.len() / 2];
        step.min_s = steps_s[0];
        step.max_s = steps_s[steps_s.len() - 1];
    }
    step
}

/// The gaps of [`TimeStep`], from the times one at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct GapFinder {
    median_s: f64,
    previous_t_s: Option<f64>,
    next: usize,
    /// `(index of the sample after the gap, step)`.
    pub gaps: Vec<(usize, f64)>,
}

impl GapFinder {
    /// Gaps are steps over `GAP_FACTOR` × `median_s`.
    pub fn new(median_s: f64) -> Self {
        Self {
            median_s,
            previous_t_s: None,
            next: 0,
            gaps: Vec::new(),
        }
    }

    /// The next sample's time.
    pub fn push(&mut self, t_s: f64) {
        if let Some(p) = self.previous_t_s {
            let step = t_s - p;
            if step > GAP_FACTOR * self.median_s {
                self.gaps.push((self.next, step));
            }
        }
        self.previous_t_s = Some(t_s);
        self.next += 1;
    }
}

/// Says on stderr what rate the trackers assume and where the time stamps disagree.
pub(super) fn report_time(
    name: &str,
    n: usize,
    last_time_s: f64,
    info: &RecordingInfo,
    step: &TimeStep,
) {
    if n < 2 {
        return;
    }
    eprintln!(
        "{name}: {} samples over {:.3} s; sample period {:.6} s (median step; {:.1} Hz), steps {:.6}-{:.6} s",
        n,
        last_time_s,
        step.median_s,
        1.0 / step.median_s,
        step.min_s,
        step.max_s
    );
    if !step.gaps.is_empty() {
        let (i, worst) = step
            .gaps
            .iter()
            .copied()
            .fold((0, 0.0), |a, g| if g.1 > a.1 { g } else { a });
        eprintln!(
            "warning: {name}: {} gaps in the time stamps (steps over {GAP_FACTOR}× the median), the \
             largest {worst:.6} s before {}; the tracker treats the samples either side as consecutive",
            step.gaps.len(),
            info.origin.name(i)
        );
    }
    if info.samples_lost > 0 {
        eprintln!(
            "warning: {name}: {} samples lost (sequence gaps in the recording)",
            info.samples_lost
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_step_and_gaps() {
        let t = [0.0, 0.01, 0.02, 0.05, 0.06, 0.07];
        let s = time_step(&t);
        assert!((s.median_s - 0.01).abs() < 1e-12);
        assert_eq!(s.gaps.len(), 1);
        assert_eq!(s.gaps[0].0, 3);
    }
}
