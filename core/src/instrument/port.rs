//! Whether the instrument is in its port, and finding a port again after it left one.
//!
//! A trainee pulls the instrument out of its port (to change it, to clean the tip, to
//! swap hands) and puts it back, in the same port or the other one. While it is out the
//! pivot constraint does not hold, and a filter that kept applying it would bend the
//! path towards the old pivot and lose the depth for good.
//!
//! - **Withdrawal.** The depth-range constraint's prediction falls below the least depth
//!   while the shaft slides outwards faster than [`PortSettings::exit_speed_m_s`]: the tip
//!   has passed the pivot on its way out. (A tip brought back to the port's mouth and held
//!   there slows down first, and stays in.)
//! - **Out.** The filter runs as a free strapdown, zero-velocity updates at rests, no
//!   pivot rows (see `Filter::in_port`); its poses are flagged, and the metrics leave them
//!   out.
//! - **Reinsertion.** Every [`PortSettings::search_every_s`] a least-squares fit over the
//!   last [`PortSettings::window_s`] of filter steps asks whether the shaft has been
//!   turning about one fixed point. With `Rₖ`, `pₖ` the strapdown's orientation and
//!   position at step `k`, `lᵢ` the shaft's lateral axes and `oᵢ` its lateral offset
//!   (sensor frame), and `τₖ = tₖ − t_end`, the pivot `c` (world frame, the strapdown's
//!   coordinates) and the strapdown's velocity and acceleration errors at the window's
//!   end, `δv` and `δa` (constant over the window: the drift of an unaided strapdown,
//!   Groves, "Principles of GNSS, Inertial, and Multisensor Integrated Navigation
//!   Systems", 2nd ed. 2013, §5.7), satisfy for every step and lateral axis
//!
//!   ```text
//!   (Rₖ·lᵢ)·(pₖ − c − δv·τₖ − ½·δa·τₖ²) + oᵢ = 0
//!   ```
//!
//!   (the pivot lies on the shaft: the filter's pivot-position row with a free pivot).
//!   The fit is accepted when its RMS residual is small, the drift it needs is one the
//!   strapdown can have (χ² against the filter's own σ of velocity and accelerometer bias),
//!   the shaft turned enough for the pivot to be seen, the pivot's standard deviation is
//!   small and the tip is beyond it.
//!   The fit's pivot, in the strapdown's coordinates, is the strapdown's drift: the filter
//!   takes it as a measurement (its smoother carries the correction back over the time
//!   outside).
//! - **Which port.** The instrument is taken to be back in the port it left. A free
//!   strapdown drifts 5-30 cm over a few seconds out (measured on the MPU-6050's
//!   simulation, 4 s out), more than the 6-12 cm between a box trainer's ports, so the
//!   inertial data alone cannot tell them apart; an instrument put into the other port
//!   (a hand swap) is tracked about the old one, its tip off by the ports' spacing and its
//!   path length and depth unharmed.

use glam::{DMat3, DQuat, DVec3};

use super::filter::ShaftLine;
use crate::linalg::{self, Mat};

/// How withdrawals and reinsertions are told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PortSettings {
    /// Outward speed along the shaft at which a depth below the least one is a
    /// withdrawal, m/s.
    pub exit_speed_m_s: f64,
    /// Time after a withdrawal before the first search for a port, seconds.
    pub min_out_s: f64,
    /// Length of the fit's window, seconds.
    pub window_s: f64,
    /// Time between searches, seconds.
    pub search_every_s: f64,
    /// Largest RMS residual of an accepted fit, metres.
    pub max_rms_m: f64,
    /// Least rotation of the shaft across its axis over the window, radians.
    pub min_rotation_rad: f64,
    /// Largest standard deviation of the fitted pivot, metres.
    pub max_pivot_sigma_m: f64,
    /// Factor on the filter's own σ of velocity and accelerometer bias for the fit's drift
    /// priors. The filter's covariance runs small for a strapdown left unaided for seconds
    /// (its tilt error's growth into velocity is linearised about a tilt it believes):
    /// χ² of the drift a reinserted MPU-6050 needed was 40-55 against it after 4.7 s out
    /// (6 degrees of freedom, gate 22.5), so the port was found 5 s late.
    pub drift_prior_scale: f64,
    /// Least depth of the tip beyond a fitted pivot, metres (a shaft turned about a point
    /// behind its tip is not in a port).
    pub min_depth_m: f64,
}

impl Default for PortSettings {
    fn default() -> Self {
        Self {
            exit_speed_m_s: 0.02,
            min_out_s: 0.3,
            window_s: 1.0,
            search_every_s: 0.1,
            max_rms_m: 2e-3,
            min_rotation_rad: 0.08,
            max_pivot_sigma_m: 5e-3,
            drift_prior_scale: 2.0,
            min_depth_m: 0.02,
        }
    }
}

/// One filter step while out, as the fit needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepPose {
    /// Filter time at the step's end, seconds.
    pub t_s: f64,
    /// The strapdown's `world_from_sensor`.
    pub world_from_sensor: DQuat,
    /// The strapdown's sensor position, world frame, metres.
    pub position_m: DVec3,
    /// The shaft line (sensor frame).
    pub shaft: ShaftLine,
    /// Rotation of the shaft across its axis over the step, radians.
    pub lateral_rotation_rad: f64,
}

/// A port found by [`fit_pivot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PivotFit {
    /// The pivot, world frame, in the strapdown's coordinates, metres.
    pub pivot_m: DVec3,
    /// The strapdown's velocity error at the window's end (estimate − truth), m/s.
    pub velocity_error_m_s: DVec3,
    /// Standard deviation of the pivot (the largest axis), metres.
    pub pivot_sigma_m: f64,
    /// Standard deviation of the velocity error (the largest axis), m/s.
    pub velocity_sigma_m_s: f64,
    /// RMS residual, metres.
    pub rms_m: f64,
    /// Depth of the tip beyond the pivot at the window's end, metres.
    pub depth_m: f64,
}

/// Why a window did not show a port.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NoPivot {
    /// Too few steps in the window.
    TooShort,
    /// The shaft did not turn enough to see a pivot.
    TooLittleRotation,
    /// The normal equations were singular.
    Singular,
    /// The shaft does not turn about one point (RMS residual, metres).
    NotPivoting(f64),
    /// The pivot is too uncertain (its σ, metres).
    Uncertain(f64),
    /// The fitted pivot is not between the sensor and the tip (depth, metres).
    NotOnShaft(f64),
    /// The drift the fit needs is more than the strapdown can have drifted (its χ² against
    /// the priors, 6 degrees of freedom).
    ImplausibleDrift(f64),
}

/// χ² of 6 degrees of freedom exceeded with probability 0.001.
const DRIFT_CHI2_6_999: f64 = 22.46;

const UNKNOWNS: usize = 9;

/// How large the strapdown's drift can be at the window's end: the filter's own standard
/// deviations of its velocity and of its accelerometer bias. The fit takes them as priors
/// on `δv` and `δa`: without them a hand that carries the instrument smoothly would read
/// as drift, and its path as a pivot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftPrior {
    /// σ of the velocity, m/s.
    pub velocity_sigma_m_s: f64,
    /// σ of the acceleration error, m/s².
    pub acceleration_sigma_m_s2: f64,
}

/// The residual a fixed pivot leaves in the fit's rows (the filter's lateral wander of the
/// shaft at the port), metres: the scale that weighs the priors against the rows.
const ROW_SIGMA_M: f64 = 1e-3;

/// Fits a fixed pivot to `window` (oldest first); see the module's doc for the model.
pub fn fit_pivot(
    window: &[StepPose],
    sensor_to_tip_m: f64,
    prior: &DriftPrior,
    settings: &PortSettings,
) -> Result<PivotFit, NoPivot> {
    let Some(last) = window.last() else {
        return Err(NoPivot::TooShort);
    };
    if window.len() < 2 * UNKNOWNS {
        return Err(NoPivot::TooShort);
    }
    let rotation: f64 = window[1..].iter().map(|s| s.lateral_rotation_rad).sum();
    if rotation < settings.min_rotation_rad {
        return Err(NoPivot::TooLittleRotation);
    }
    // Rows a·x = b with x = [c, δv, δa]; normal equations AᵀA x = Aᵀb, accumulated.
    let mut ata: Mat<UNKNOWNS> = linalg::zeros();
    let mut atb = [0.0; UNKNOWNS];
    let mut btb = 0.0;
    let rows = |f: &mut dyn FnMut([f64; UNKNOWNS], f64)| {
        for s in window {
            let tau = s.t_s - last.t_s;
            let r = DMat3::from_quat(s.world_from_sensor);
            for (l, o) in s.shaft.lateral.iter().zip(s.shaft.offset_m) {
                let a = r * *l;
                // a·(p − c − δv·τ − ½δa·τ²) + o = 0  ⇔  a·c + τ·a·δv + ½τ²·a·δa = a·p + o.
                let row = [
                    a.x,
                    a.y,
                    a.z,
                    tau * a.x,
                    tau * a.y,
                    tau * a.z,
                    0.5 * tau * tau * a.x,
                    0.5 * tau * tau * a.y,
                    0.5 * tau * tau * a.z,
                ];
                f(row, a.dot(s.position_m) + o);
            }
        }
    };
    rows(&mut |row, b| {
        for i in 0..UNKNOWNS {
            for j in 0..UNKNOWNS {
                ata[i][j] += row[i] * row[j];
            }
            atb[i] += row[i] * b;
        }
        btb += b * b;
    });
    // The priors as rows of their own: δvᵢ·(σ_row/σ_v) = 0, δaᵢ·(σ_row/σ_a) = 0.
    let wv = (ROW_SIGMA_M / prior.velocity_sigma_m_s.max(1e-6)).powi(2);
    let wa = (ROW_SIGMA_M / prior.acceleration_sigma_m_s2.max(1e-6)).powi(2);
    for i in 0..3 {
        ata[3 + i][3 + i] += wv;
        ata[6 + i][6 + i] += wa;
    }
    let l = linalg::cholesky(&ata).ok_or(NoPivot::Singular)?;
    let x = linalg::solve(&l, &atb);
    let n = (2 * window.len()) as f64;
    // ‖Ax − b‖² = bᵀb − xᵀAᵀb at the solution.
    let sse = (btb - (0..UNKNOWNS).map(|i| x[i] * atb[i]).sum::<f64>()).max(0.0);
    let rms_m = (sse / n).sqrt();
    if rms_m > settings.max_rms_m {
        return Err(NoPivot::NotPivoting(rms_m));
    }
    let drift_chi2: f64 = (0..3)
        .map(|i| {
            (x[3 + i] / prior.velocity_sigma_m_s.max(1e-6)).powi(2)
                + (x[6 + i] / prior.acceleration_sigma_m_s2.max(1e-6)).powi(2)
        })
        .sum();
    if drift_chi2 > DRIFT_CHI2_6_999 {
        return Err(NoPivot::ImplausibleDrift(drift_chi2));
    }
    let cov_unit = linalg::spd_inverse(&ata).ok_or(NoPivot::Singular)?;
    // σ² of the residuals: the fit's own (at least a tenth of the threshold, so a
    // perfect fit over a short window does not claim a perfect pivot).
    let sigma2 = (sse / (n - UNKNOWNS as f64)).max((0.1 * settings.max_rms_m).powi(2));
    let sd = |i: usize| (cov_unit[i][i] * sigma2).sqrt();
    let pivot_sigma_m = sd(0).max(sd(1)).max(sd(2));
    if pivot_sigma_m > settings.max_pivot_sigma_m {
        return Err(NoPivot::Uncertain(pivot_sigma_m));
    }
    let pivot_m = DVec3::new(x[0], x[1], x[2]);
    // Depth: the tip's distance beyond the pivot along the shaft, at the window's end.
    let p_s = last.world_from_sensor.inverse() * (last.position_m - pivot_m);
    let depth_m = sensor_to_tip_m + last.shaft.dir.dot(p_s);
    if depth_m < settings.min_depth_m || depth_m > sensor_to_tip_m {
        return Err(NoPivot::NotOnShaft(depth_m));
    }
    Ok(PivotFit {
        pivot_m,
        velocity_error_m_s: DVec3::new(x[3], x[4], x[5]),
        pivot_sigma_m,
        velocity_sigma_m_s: sd(3).max(sd(4)).max(sd(5)),
        rms_m,
        depth_m,
    })
}

/// Where the instrument is with respect to its port, and what the search for one holds.
#[derive(Debug, Clone, PartialEq)]
pub enum PortState {
    /// In a port: the pivot constraint holds.
    In,
    /// Out since `since_s` (filter time): the steps since, for the fit.
    Out {
        since_s: f64,
        last_search_s: f64,
        steps: Vec<StepPose>,
    },
}

impl PortState {
    /// Whether the instrument is in a port.
    pub fn is_in(&self) -> bool {
        matches!(self, PortState::In)
    }

    /// Whether a step with these figures is a withdrawal: the depth's prediction went
    /// `below_min_depth_m` below the least depth, and the shaft slides outwards at more
    /// than the exit speed by three of its standard deviations (`depth_rate_m_s`: the
    /// filter's estimate and σ; after a sequence gap the rate is uncertain, and a false
    /// withdrawal turns off the constraint that would have corrected it).
    pub fn withdrawn(
        below_min_depth_m: f64,
        (rate_m_s, rate_sigma_m_s): (f64, f64),
        settings: &PortSettings,
    ) -> bool {
        below_min_depth_m > 0.0 && rate_m_s < -(settings.exit_speed_m_s + 3.0 * rate_sigma_m_s)
    }

    /// A step while out: keeps the window and, when a search is due, fits a pivot.
    pub fn push_out(
        &mut self,
        step: StepPose,
        sensor_to_tip_m: f64,
        prior: &DriftPrior,
        settings: &PortSettings,
    ) -> Option<PivotFit> {
        let PortState::Out {
            since_s,
            last_search_s,
            steps,
        } = self
        else {
            return None;
        };
        steps.push(step);
        let keep_from = steps.partition_point(|s| s.t_s < step.t_s - settings.window_s);
        steps.drain(..keep_from);
        if step.t_s - *since_s < settings.min_out_s + settings.window_s
            || step.t_s - *last_search_s < settings.search_every_s
        {
            return None;
        }
        *last_search_s = step.t_s;
        fit_pivot(steps, sensor_to_tip_m, prior, settings).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instrument::ShaftAxis;

    /// Steps of a shaft (sensor x towards the tip) turning about `pivot`, the sensor
    /// `sensor_to_pivot_m` behind it, seen by a strapdown whose position is off by
    /// `drift(τ)`.
    fn pivoting(
        pivot: DVec3,
        sensor_to_pivot_m: f64,
        drift: impl Fn(f64) -> DVec3,
    ) -> Vec<StepPose> {
        let shaft = ShaftLine::of_axis(ShaftAxis::PosX);
        (0..100)
            .map(|k| {
                let t = k as f64 * 0.01;
                let yaw = 0.3 * (2.0 * std::f64::consts::PI * 0.7 * t).sin();
                let pitch = -0.6 + 0.2 * (2.0 * std::f64::consts::PI * 1.1 * t).sin();
                let q = DQuat::from_rotation_z(yaw) * DQuat::from_rotation_y(-pitch);
                let p = pivot - sensor_to_pivot_m * (q * DVec3::X);
                StepPose {
                    t_s: t,
                    world_from_sensor: q,
                    position_m: p + drift(t - 0.99),
                    shaft,
                    lateral_rotation_rad: 0.01 * 0.4,
                }
            })
            .collect()
    }

    /// A strapdown that could have drifted anyhow (the priors are no constraint).
    const LOOSE: DriftPrior = DriftPrior {
        velocity_sigma_m_s: 100.0,
        acceleration_sigma_m_s2: 100.0,
    };

    /// One a second after a filter's update in the port: millimetres per second.
    const TIGHT: DriftPrior = DriftPrior {
        velocity_sigma_m_s: 0.005,
        acceleration_sigma_m_s2: 0.01,
    };

    #[test]
    fn a_hand_carrying_the_shaft_is_not_drift() {
        // The shaft turning about a point that a hand carries 5 cm sideways in a second (a
        // smooth move across the shaft; along it, a carried point is just depth): a drift
        // the priors do not allow.
        let steps = pivoting(DVec3::ZERO, 0.2, |tau| {
            let x = tau + 1.0;
            DVec3::new(0.0, 0.05 * x * x * (3.0 - 2.0 * x), 0.0)
        });
        let got = fit_pivot(&steps, 0.4, &TIGHT, &PortSettings::default());
        assert!(matches!(got, Err(NoPivot::ImplausibleDrift(_))), "{got:?}");
        // Without the priors the carried point reads as a pivot.
        assert!(fit_pivot(&steps, 0.4, &LOOSE, &PortSettings::default()).is_ok());
    }

    #[test]
    fn finds_a_pivot_through_a_drifting_strapdown() {
        let pivot = DVec3::new(0.1, -0.05, 0.02);
        let (dv, da) = (DVec3::new(0.02, -0.01, 0.03), DVec3::new(0.05, 0.02, -0.04));
        let steps = pivoting(pivot, 0.2, |tau| dv * tau + 0.5 * da * tau * tau);
        let fit = fit_pivot(&steps, 0.4, &LOOSE, &PortSettings::default()).unwrap();
        // The drift's offset at the window's end is zero by construction: c is the pivot.
        assert!((fit.pivot_m - pivot).length() < 1e-6, "{fit:?}");
        assert!((fit.velocity_error_m_s - dv).length() < 1e-6, "{fit:?}");
        assert!((fit.depth_m - 0.2).abs() < 1e-6, "{fit:?}");
    }

    #[test]
    fn free_motion_is_not_a_pivot() {
        // The same turning, and the sensor also carried sideways: no fixed point.
        let steps = pivoting(DVec3::ZERO, 0.2, |tau| {
            DVec3::new(0.0, 0.05 * (6.0 * tau).sin(), 0.03 * tau)
        });
        let got = fit_pivot(&steps, 0.4, &LOOSE, &PortSettings::default());
        assert!(matches!(got, Err(NoPivot::NotPivoting(_))), "{got:?}");
    }

    #[test]
    fn a_still_shaft_shows_no_pivot() {
        let mut steps = pivoting(DVec3::ZERO, 0.2, |_| DVec3::ZERO);
        for s in &mut steps {
            s.lateral_rotation_rad = 0.0;
        }
        assert_eq!(
            fit_pivot(&steps, 0.4, &LOOSE, &PortSettings::default()),
            Err(NoPivot::TooLittleRotation)
        );
    }

    #[test]
    fn a_pivot_behind_the_tip_is_not_a_port() {
        let steps = pivoting(DVec3::ZERO, 0.45, |_| DVec3::ZERO);
        let got = fit_pivot(&steps, 0.4, &LOOSE, &PortSettings::default());
        assert!(matches!(got, Err(NoPivot::NotOnShaft(_))), "{got:?}");
    }
}
