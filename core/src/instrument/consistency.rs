//! The filter's watch on its own consistency: the pivot rows' normalised innovation
//! squared (NIS), averaged with an exponential window of
//! [`ConsistencySettings::time_constant_s`]. It is ≈ 1 or less for a consistent filter
//! (Bar-Shalom, Li & Kirubarajan, "Estimation with Applications to Tracking and
//! Navigation", 2001, §5.4.2; this filter's rows run at 0.1-0.5 on the simulator's tasks),
//! and stays high when something the model holds fixed has changed while the instrument
//! is in its port: the IMU slipped on the handle (30-100 after a 6° slip), the box trainer
//! was bumped (10-30 after 6 mm). [`crate::instrument::Estimates::pivot_mean_nis`] reports
//! it.
//!
//! Letting go of the geometry when it rises (widening the covariance of the shaft's line,
//! and of the sensor's position and velocity, so the pivot rows estimate them again) was
//! tried and made both cases worse on the simulator: after a 6° slip the live tip went from
//! 10.0 to 12.0 mm (to 165 mm with the line alone widened), after a 6 mm bump from 8.1 to
//! 15.6 mm. The rows cannot tell a turned shaft from a moved sensor until the instrument
//! has turned through a pivot calibration's worth of motion, and meanwhile the widened
//! states take the error. So the average is a report, not a trigger.

/// How the NIS is averaged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsistencySettings {
    /// Time constant of the average, seconds.
    pub time_constant_s: f64,
}

impl Default for ConsistencySettings {
    fn default() -> Self {
        Self {
            time_constant_s: 0.5,
        }
    }
}

/// The running average.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Consistency {
    mean_nis: f64,
}

impl Default for Consistency {
    fn default() -> Self {
        Self { mean_nis: 1.0 }
    }
}

impl Consistency {
    /// The averaged NIS now.
    pub fn mean_nis(&self) -> f64 {
        self.mean_nis
    }

    /// A step's mean NIS over `duration_s` (a step without pivot rows leaves the average
    /// as it is).
    pub fn push(&mut self, step_mean_nis: f64, duration_s: f64, settings: &ConsistencySettings) {
        if !(step_mean_nis.is_finite() && duration_s > 0.0) {
            return;
        }
        let alpha = (duration_s / settings.time_constant_s).min(1.0);
        self.mean_nis += alpha * (step_mean_nis - self.mean_nis);
    }

    /// Forgets the average (after the instrument was out of its port).
    pub fn reset(&mut self) {
        self.mean_nis = 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rises_for_a_sustained_change_and_little_for_a_spike() {
        let s = ConsistencySettings::default();
        let mut c = Consistency::default();
        // A 30 ms spike of NIS 100 (a knock) among consistent steps.
        for k in 0..300 {
            c.push(
                if k == 100 || k == 101 || k == 102 {
                    100.0
                } else {
                    0.3
                },
                0.01,
                &s,
            );
            assert!(c.mean_nis() < 7.0, "{}", c.mean_nis());
        }
        // A sustained NIS of 40 (a slip): most of the way there within two time constants.
        for _ in 0..100 {
            c.push(40.0, 0.01, &s);
        }
        assert!(c.mean_nis() > 30.0, "{}", c.mean_nis());
        c.push(f64::NAN, 0.01, &s);
        assert!(c.mean_nis() > 30.0);
    }
}
