//! The error-state Kalman filter at the heart of both trackers: strapdown integration of
//! every sample, and a Kalman step over the error state every `kf_period_s`.
//!
//! Nominal state: `world_from_sensor` q, gyro bias b_g (sensor frame), velocity v and
//! position p (world frame), optionally an accelerometer bias b_a (sensor frame).
//! Error state (Solà, "Quaternion kinematics for the error-state Kalman filter", 2017, §7,
//! with the attitude error in the world frame, §7.2.3 "global angular error"):
//!
//! | index | block | meaning |
//! | --- | --- | --- |
//! | 0..3 | δθ | q = exp(δθ) ⊗ q̂, radians, world frame |
//! | 3..6 | δb_g | gyro bias error, rad/s, sensor frame |
//! | 6..9 | δv | velocity error, m/s, world frame |
//! | 9..12 | δp | position error, m, world frame (`N ≥ 12`) |
//!
//! Linearised dynamics (Solà eq. 269 with global error): δθ̇ = −R̂ δb_g, δv̇ = −`[f_w]×` δθ,
//! δṗ = δv, where f_w = R̂ acc is the specific force in the world frame.
//!
//! Deliberately absent, because they made the BROAD results worse when tried: accelerometer
//! bias states (they soak up the hand's own acceleration) and gyro scale/misalignment
//! states (they soak up the accelerometer-gyro timing and frame mismatch).
//!
//! How tilt becomes observable without any direct "accelerometer = gravity" measurement:
//! at rests, zero-velocity updates (v = 0) pin it (Foxlin, "Pedestrian tracking with
//! shoe-mounted inertial sensors", IEEE CG&A 25(6), 2005); in motion, a hand-held instrument's
//! velocity stays bounded, so a weak pseudo-measurement v ≈ 0 with the noise density of the
//! hand's own velocity lets a tilt error (which integrates gravity into a growing velocity)
//! show up. This is the Kalman-filter form of VQF's low-pass of the accelerometer in an
//! almost-inertial frame (Laidig & Seel, Information Fusion 91, 2023, §4.1: linear
//! acceleration averages out because velocity is bounded), with the gain set per step by the
//! covariance: higher during fast rotation (gyro scale errors) and in the first seconds.
//!
//! The Kalman step runs every `kf_period_s` (default 20 ms) on quantities summed over the
//! samples since the last step, so its cost is spread over many samples: the usual split of
//! strapdown navigation into a fast integration loop and a slow filter loop (Savage,
//! "Strapdown inertial navigation integration algorithm design, part 1: attitude
//! algorithms", JGCD 21(1), 1998).

// Index loops read like the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

use glam::{DMat3, DQuat, DVec3};

use crate::linalg::{self, Block, Mat};
use crate::rotation::{exp_rotation, renormalize, rotation_matrix, skew};
use crate::STANDARD_GRAVITY_M_S2;

/// Index of the attitude error block.
pub const TH: usize = 0;
/// Index of the gyro-bias error block.
pub const BG: usize = 3;
/// Index of the velocity error block.
pub const V: usize = 6;
/// Index of the position error block (`N ≥ 12`).
pub const P: usize = 9;
/// Most transition blocks any layout has.
const MAX_BLOCKS: usize = 6;

/// Noise model and measurement settings of the error-state filter. Every default is either
/// a physical property of the sensors (noise densities of BROAD's IMU and of an MPU-6050
/// are within a factor of two of each other) or of hand motion; the two marked "tuned"
/// were chosen on the shared BROAD trials only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsSettings {
    /// Period of the Kalman step, seconds. Rate-independent: the step runs on the first
    /// sample at or after this much time since the last one.
    pub kf_period_s: f64,
    /// Gyro white noise (angle random walk), rad/s/√Hz. BROAD's IMU: ~1e-4 at rest;
    /// MPU-6050 datasheet: 0.005 °/s/√Hz = 8.7e-5.
    pub gyr_noise_rad_s_sqrt_hz: f64,
    /// Extra angle random walk per unit angular rate, √s (tuned): gyro scale-factor and
    /// axis-misalignment errors make the attitude error grow with rotation, not time.
    pub gyr_scale_noise_sqrt_s: f64,
    /// Gyro bias random walk, rad/s/√s. VQF's bias forgetting time (variance grows by
    /// (0.1 °/s)² in 100 s, Laidig & Seel 2023 §4.3) gives 0.01 °/s/√s.
    pub gyr_bias_walk_rad_s_sqrt_s: f64,
    /// Bias random walk of the component about world vertical, relative to
    /// `gyr_bias_walk_rad_s_sqrt_s` (tuned). That component is unobservable in motion (it
    /// only turns the heading), so letting it wander would only let unmodelled accelerations
    /// push it; VQF treats it the same way (`biasVerticalForgettingFactor`, Laidig & Seel
    /// 2023 §4.4).
    pub gyr_bias_walk_vertical_ratio: f64,
    /// Accelerometer white noise plus unmodelled errors, m/s²/√Hz.
    pub acc_noise_m_s2_sqrt_hz: f64,
    /// Noise density of the velocity pseudo-measurement v ≈ 0 during motion, m/s·√s
    /// (tuned): the RMS speed of the hand times the square root of its correlation time.
    pub velocity_prior_m_s_sqrt_s: f64,
    /// Linear acceleration at which the velocity prior's noise density doubles, m/s²
    /// (tuned; 0: a constant prior). A hand that accelerates harder moves faster, so v ≈ 0
    /// is a weaker statement then: the prior's variance is scaled by 1 + ⟨|a|²⟩/a₀² over the
    /// epoch, ⟨|a|²⟩ the mean squared gravity-free acceleration (adaptive measurement noise,
    /// as in Sabatini, "Quaternion-based extended Kalman filter for determining orientation
    /// by inertial and magnetic sensing", IEEE TBME 53(7), 2006, for the accelerometer).
    pub velocity_prior_acc_m_s2: f64,
    /// Noise density of the pseudo-measurement p ≈ start during motion, m·√s (only with
    /// the position states; 0 disables it): a hand-held instrument stays in its workspace.
    pub position_prior_m_sqrt_s: f64,
    /// Noise density of the zero-velocity update at rest, m/s·√s: tremor and the rest
    /// detector's latency.
    pub zupt_m_s_sqrt_s: f64,
    /// Floor on the uncertainty of the gyro mean at rest as a bias measurement, rad/s·√s:
    /// slow residual rotation during a "rest".
    pub rest_bias_floor_rad_s_sqrt_s: f64,
    /// Time constant of the gravity-magnitude estimate during rests, seconds.
    pub gravity_tau_s: f64,
}

impl Default for InsSettings {
    fn default() -> Self {
        Self {
            kf_period_s: 0.1,
            gyr_noise_rad_s_sqrt_hz: 1e-4,
            gyr_scale_noise_sqrt_s: 0.001,
            gyr_bias_walk_rad_s_sqrt_s: 0.01f64.to_radians(),
            gyr_bias_walk_vertical_ratio: 1.0,
            acc_noise_m_s2_sqrt_hz: 0.01,
            velocity_prior_m_s_sqrt_s: 0.15,
            velocity_prior_acc_m_s2: 2.0,
            position_prior_m_sqrt_s: 0.0,
            zupt_m_s_sqrt_s: 0.002,
            rest_bias_floor_rad_s_sqrt_s: 0.002f64.to_radians(),
            gravity_tau_s: 2.0,
        }
    }
}

/// The nominal (full) state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// `v_world = world_from_sensor * v_sensor`.
    pub world_from_sensor: DQuat,
    /// Gyro bias, rad/s, sensor frame.
    pub gyr_bias_rad_s: DVec3,
    /// Velocity, world frame, m/s.
    pub velocity_m_s: DVec3,
    /// Position, world frame, m.
    pub position_m: DVec3,
    /// Gravity magnitude as this accelerometer reads it at rest, m/s².
    pub gravity_m_s2: f64,
}

impl Default for Nominal {
    fn default() -> Self {
        Self {
            world_from_sensor: DQuat::IDENTITY,
            gyr_bias_rad_s: DVec3::ZERO,
            velocity_m_s: DVec3::ZERO,
            position_m: DVec3::ZERO,
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
        }
    }
}

/// Sums over the samples since the last Kalman step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochSums {
    /// Time, s.
    pub t_s: f64,
    /// Sum of the epoch's attitudes (for ∫ R̂ dt).
    pub quat_sum: DQuat,
    /// ∫ f_w dt: specific force in the world frame, m/s.
    pub force_dt_m_s: DVec3,
    /// ∫ |ω|² dt, rad²/s.
    pub rate2_dt: f64,
    /// ∫ |f_w − g|² dt: linear acceleration as the nominal state sees it, m²/s³.
    pub lin_acc2_dt: f64,
    /// ∫ gyr dt (raw), rad.
    pub gyr_dt_rad: DVec3,
    /// ∫ acc dt (raw, sensor frame), m/s.
    pub acc_dt_m_s: DVec3,
}

impl Default for EpochSums {
    fn default() -> Self {
        Self {
            t_s: 0.0,
            quat_sum: DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            force_dt_m_s: DVec3::ZERO,
            rate2_dt: 0.0,
            lin_acc2_dt: 0.0,
            gyr_dt_rad: DVec3::ZERO,
            acc_dt_m_s: DVec3::ZERO,
        }
    }
}

/// What one Kalman step did, for a smoother to replay backwards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord<const N: usize> {
    /// State transition over the epoch.
    pub phi: Mat<N>,
    /// Covariance predicted to the end of the epoch, before the measurements.
    pub p_pred: Mat<N>,
    /// Covariance after the measurements.
    pub p_post: Mat<N>,
    /// The error-state correction the measurements made (already injected into the nominal).
    pub correction: [f64; N],
}

/// The error-state filter with `N` error states (9: attitude, gyro bias, velocity;
/// 12: plus position; 15: plus accelerometer bias).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ins<const N: usize> {
    /// The nominal state.
    pub nominal: Nominal,
    /// Error-state covariance.
    pub cov: Mat<N>,
    /// Sums since the last Kalman step.
    pub sums: EpochSums,
    /// The last rest epoch's mean gyro (rad/s), mean accelerometer (m/s²) and length (s),
    /// held back until the next epoch confirms the rest: the rest detector can only see a
    /// motion once it has begun, so the last epoch of a rest may hold its first samples.
    pub pending_rest: Option<(DVec3, DVec3, f64)>,
}

/// Initial uncertainties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialSigmas {
    /// Tilt, rad (each horizontal axis).
    pub tilt_rad: f64,
    /// Heading, rad.
    pub heading_rad: f64,
    /// Gyro bias, rad/s.
    pub gyr_bias_rad_s: f64,
    /// Velocity, m/s.
    pub velocity_m_s: f64,
}

impl<const N: usize> Ins<N> {
    /// A filter starting from `nominal` with the given uncertainties (position starts known).
    pub fn new(nominal: Nominal, sigmas: InitialSigmas) -> Self {
        let mut cov = linalg::zeros::<N>();
        cov[TH][TH] = sigmas.tilt_rad.powi(2);
        cov[TH + 1][TH + 1] = sigmas.tilt_rad.powi(2);
        cov[TH + 2][TH + 2] = sigmas.heading_rad.powi(2);
        for i in 0..3 {
            cov[BG + i][BG + i] = sigmas.gyr_bias_rad_s.powi(2);
            cov[V + i][V + i] = sigmas.velocity_m_s.powi(2);
        }
        Self {
            nominal,
            cov,
            sums: EpochSums::default(),
            pending_rest: None,
        }
    }

    /// Strapdown integration of one sample (`dt_s` after the previous one). Returns the
    /// world-frame specific force of this sample, m/s².
    #[inline]
    pub fn integrate(
        &mut self,
        gyr_rad_s: DVec3,
        acc_m_s2: DVec3,
        dt_s: f64,
        at_rest: bool,
    ) -> DVec3 {
        let n = &mut self.nominal;
        let rate_rad_s = gyr_rad_s - n.gyr_bias_rad_s;
        n.world_from_sensor = renormalize(n.world_from_sensor * exp_rotation(rate_rad_s * dt_s));
        // The sample stands for the whole period, so its specific force is rotated with the
        // attitude at mid-period: R(q_old)·(I + [Δθ/2]×) = R(q_new)·(I − [Δθ/2]×) to first
        // order, the rotation-compensation term ½ α × υ of the strapdown velocity update
        // (Savage, "Strapdown inertial navigation integration algorithm design, part 2:
        // velocity and position algorithms", JGCD 21(2), 1998).
        let half_turn_rad = rate_rad_s * (0.5 * dt_s);
        let force_world_m_s2 = n.world_from_sensor * (acc_m_s2 - half_turn_rad.cross(acc_m_s2));
        let acc_world_m_s2 = force_world_m_s2 - DVec3::new(0.0, 0.0, n.gravity_m_s2);
        if N >= 12 {
            n.position_m += (n.velocity_m_s + 0.5 * dt_s * acc_world_m_s2) * dt_s;
        }
        n.velocity_m_s += acc_world_m_s2 * dt_s;

        let s = &mut self.sums;
        s.t_s += dt_s;
        // Sum of attitudes (continuous, so never sign-flipped): their normalised mean stands for the epoch's
        // attitude in ∫R dt ≈ T·R(q̄), exact to second order in the epoch's rotation.
        let q = n.world_from_sensor;
        s.quat_sum += q;
        s.force_dt_m_s += force_world_m_s2 * dt_s;
        s.lin_acc2_dt += acc_world_m_s2.length_squared() * dt_s;
        s.rate2_dt += rate_rad_s.length_squared() * dt_s;
        if at_rest {
            // Only a rest epoch uses them (a motion sample makes its epoch a motion epoch).
            s.gyr_dt_rad += gyr_rad_s * dt_s;
            s.acc_dt_m_s += acc_m_s2 * dt_s;
        }
        force_world_m_s2
    }

    /// Whether a Kalman step is due.
    #[inline]
    pub fn step_due(&self, settings: &InsSettings) -> bool {
        self.sums.t_s >= settings.kf_period_s
    }

    /// State transition `Φ = I + blocks` and the process noise over the current epoch.
    fn transition(&self, settings: &InsSettings) -> ([Block; MAX_BLOCKS], usize, Mat<N>) {
        let s = &self.sums;
        let t = s.t_s;
        let world_from_sensor = rotation_matrix(s.quat_sum.normalize());
        let a = world_from_sensor * t;
        let f = skew(s.force_dt_m_s);
        let neg_a = -a;
        // Second-order term: the bias error's attitude error (growing over the epoch) times
        // the specific force, assuming both change little within one epoch.
        let f_a = f * a * 0.5;
        let mut blocks: [Block; MAX_BLOCKS] = [(0, 0, [[0.0; 3]; 3]); MAX_BLOCKS];
        let mut len = 0;
        let mut push = |row: usize, col: usize, m: DMat3| {
            blocks[len] = (row, col, row_major(&m));
            len += 1;
        };
        push(TH, BG, neg_a);
        push(V, TH, -f);
        push(V, BG, f_a);
        if N >= 12 {
            push(P, V, DMat3::IDENTITY * t);
            push(P, TH, -f * (t / 2.0));
            push(P, BG, f_a * (t / 3.0));
        }
        let mut q = linalg::zeros::<N>();
        let q_th = settings.gyr_noise_rad_s_sqrt_hz.powi(2) * t
            + settings.gyr_scale_noise_sqrt_s.powi(2) * s.rate2_dt;
        let q_bg = settings.gyr_bias_walk_rad_s_sqrt_s.powi(2) * t;
        let q_v = settings.acc_noise_m_s2_sqrt_hz.powi(2) * t;
        // World vertical in the sensor frame: Q_b = q_b (I − (1 − ρ²) u uᵀ).
        let up_in_sensor = world_from_sensor.row(2);
        let shrink = 1.0 - settings.gyr_bias_walk_vertical_ratio.powi(2);
        for i in 0..3 {
            for j in 0..3 {
                q[BG + i][BG + j] = -q_bg * shrink * up_in_sensor[i] * up_in_sensor[j];
            }
        }
        for i in 0..3 {
            q[TH + i][TH + i] = q_th;
            q[BG + i][BG + i] += q_bg;
            q[V + i][V + i] = q_v;
            if N >= 12 {
                // Velocity noise integrated once more, and its correlation with velocity.
                q[P + i][P + i] = q_v * t * t / 3.0;
                q[P + i][V + i] = q_v * t / 2.0;
                q[V + i][P + i] = q_v * t / 2.0;
            }
        }
        (blocks, len, q)
    }

    /// The Kalman step at the end of an epoch: predict the covariance, apply the
    /// zero-velocity update (rest) or the velocity prior (motion), inject the correction into
    /// the nominal state and start a new epoch. `rest` says the whole epoch was at rest.
    #[inline]
    pub fn step(&mut self, settings: &InsSettings, rest: bool) {
        self.step_inner(settings, rest, false);
    }

    /// [`Self::step`], returning what it did for a smoother.
    pub fn step_recorded(&mut self, settings: &InsSettings, rest: bool) -> StepRecord<N> {
        self.step_inner(settings, rest, true)
            .expect("a recorded step returns its record")
    }

    #[inline]
    fn step_inner(
        &mut self,
        settings: &InsSettings,
        rest: bool,
        record: bool,
    ) -> Option<StepRecord<N>> {
        let (blocks, n_blocks, q) = self.transition(settings);
        let mut p = linalg::congruence_sparse(&blocks[..n_blocks], &self.cov);
        for i in 0..N {
            for j in 0..N {
                p[i][j] += q[i][j];
            }
        }
        let p_pred = p;
        let t = self.sums.t_s.max(1e-9);
        let mut dx = [0.0; N];
        let update = |p: &mut Mat<N>, dx: &mut [f64; N], j: usize, innovation: f64, r: f64| {
            let d = linalg::scalar_update(p, j, innovation - dx[j], r);
            for i in 0..N {
                dx[i] += d[i];
            }
        };
        let v = self.nominal.velocity_m_s;
        if rest {
            let r_v = settings.zupt_m_s_sqrt_s.powi(2) / t;
            for i in 0..3 {
                update(&mut p, &mut dx, V + i, -v[i], r_v);
            }
            // The mean gyro over a rest epoch measures the bias directly; the accelerometer's
            // magnitude measures gravity. Both from the previous epoch, now confirmed.
            let this_epoch = (self.sums.gyr_dt_rad / t, self.sums.acc_dt_m_s / t, t);
            if let Some((gyr_mean, acc_mean, t_rest)) = self.pending_rest.replace(this_epoch) {
                let r_b = (settings.gyr_noise_rad_s_sqrt_hz.powi(2)
                    + settings.rest_bias_floor_rad_s_sqrt_s.powi(2))
                    / t_rest;
                let e = gyr_mean - self.nominal.gyr_bias_rad_s;
                for i in 0..3 {
                    update(&mut p, &mut dx, BG + i, e[i], r_b);
                }
                let k = super::rest::low_pass_gain(t_rest, settings.gravity_tau_s);
                let g = &mut self.nominal.gravity_m_s2;
                *g += k * (acc_mean.length() - *g);
            }
        } else {
            self.pending_rest = None;
            // The prior is about the hand, not the sensor's heading: it must not turn the
            // (unobservable) heading, so heading is a consider state for it.
            let lin2 = if settings.velocity_prior_acc_m_s2 > 0.0 {
                self.sums.lin_acc2_dt / t / settings.velocity_prior_acc_m_s2.powi(2)
            } else {
                0.0
            };
            let r_v = settings.velocity_prior_m_s_sqrt_s.powi(2) * (1.0 + lin2) / t;
            for i in 0..3 {
                let d =
                    linalg::scalar_update_consider(&mut p, V + i, -v[i] - dx[V + i], r_v, TH + 2);
                for (x, dd) in dx.iter_mut().zip(d) {
                    *x += dd;
                }
            }
            if N >= 12 && settings.position_prior_m_sqrt_s > 0.0 {
                let r_p = settings.position_prior_m_sqrt_s.powi(2) / t;
                let pos = self.nominal.position_m;
                for i in 0..3 {
                    update(&mut p, &mut dx, P + i, -pos[i], r_p);
                }
            }
        }
        linalg::symmetrize(&mut p);
        self.cov = p;
        self.inject(&dx);
        self.sums = EpochSums::default();
        record.then(|| StepRecord {
            phi: linalg::dense_transition(&blocks[..n_blocks]),
            p_pred,
            p_post: p,
            correction: dx,
        })
    }

    /// Adds an error-state correction to the nominal state.
    pub fn inject(&mut self, dx: &[f64; N]) {
        inject_into(&mut self.nominal, dx);
    }
}

/// Adds an error-state correction `dx` (layout as [`Ins`]) to a nominal state.
pub fn inject_into<const N: usize>(nominal: &mut Nominal, dx: &[f64; N]) {
    let d = |i: usize| DVec3::new(dx[i], dx[i + 1], dx[i + 2]);
    nominal.world_from_sensor = (exp_rotation(d(TH)) * nominal.world_from_sensor).normalize();
    nominal.gyr_bias_rad_s += d(BG);
    nominal.velocity_m_s += d(V);
    if N >= 12 {
        nominal.position_m += d(P);
    }
}

/// A glam (column-major) matrix as row-major entries.
fn row_major(m: &DMat3) -> [[f64; 3]; 3] {
    let c = m.to_cols_array_2d();
    [
        [c[0][0], c[1][0], c[2][0]],
        [c[0][1], c[1][1], c[2][1]],
        [c[0][2], c[1][2], c[2][2]],
    ]
}
