//! The instrument filter: an error-state Kalman filter (Solà, "Quaternion kinematics for
//! the error-state Kalman filter", arXiv:1711.02508, 2017, §§5-7) over a strapdown
//! nominal state, aided by the pivot constraint and by zero-velocity updates at rest.
//!
//! Nominal state (propagated at the sample rate): `world_from_sensor` `q`, sensor position
//! `p` and velocity `v` (world frame, origin at the pivot), gyro bias `b_g`, accelerometer
//! bias `b_a`, the sensors' sensitivity errors (`f̃ = (I + K)·f + b_a`,
//! `ω̃ = (I + G)·ω + b_g`: scale factors and cross-axis terms, the part of each that the
//! task makes observable, see [`KA`] and [`KG`]), and the shaft's line in the sensor
//! frame: its direction `e` (the configured axis, corrected for the mounting's
//! misalignment) and its lateral offset `o` from the sensor. Error state (28): `δθ` (world
//! frame, "global" angular error, Solà §7), `δp`, `δv`, `δb_g`, `δb_a`, `δo` (2), `δα` (2,
//! the direction's small rotation towards the two lateral axes), `δK` (3), `δG` (6), with
//! the continuous error dynamics of Solà eqs. 283-287 (global error) extended by the
//! sensitivity errors as in Groves §14.2.4 (eq. 14.47-14.49):
//!
//! ```text
//! δθ̇ = −R·(δb_g + δG·ω)     δṗ = δv     δv̇ = −[R·f]ₓ·δθ − R·(δb_a + δK·f)
//! ```
//!
//! plus white noise, and random walks for the biases. The accelerometer is the process
//! input: the along-shaft acceleration drives the depth directly (no jerk model needed).
//!
//! The covariance is propagated every `update_rate_hz` (Groves, "Principles of GNSS,
//! Inertial, and Multisensor Integrated Navigation Systems", 2nd ed. 2013, §14.2.6: the
//! error covariance needs far less than the strapdown's rate): the transition matrix `Φ` of
//! the interval is accumulated sample by sample in its non-trivial 3×3 blocks (a product of
//! `I + F·dt`), then `P ← Φ·P·Φᵀ + Q`. The measurements at the interval's end, each a
//! scalar update (Maybeck, "Stochastic Models, Estimation and Control" vol. 1, 1979, §7.7:
//! uncorrelated measurements processed one at a time):
//!
//! - pivot position: `lateral(Rᵀ·p) + o = 0` (2; "lateral" is relative to `e`, so the rows
//!   also see `δα` through the along-shaft distance);
//! - pivot velocity: `lateral(Rᵀ·v − ω × Rᵀ·p) = 0` (2), the residual averaged over every
//!   sample of the interval;
//! - at rest: `v = 0` (3) and `mean(ω̃) − b_g = 0` (3) (zero-velocity and zero-rate updates,
//!   Foxlin, "Pedestrian tracking with shoe-mounted inertial sensors", IEEE CG&A 25(6),
//!   2005);
//! - depth outside the instrument's range: projected onto the bound, a perfect measurement
//!   of the depth (Simon, "Kalman filtering with state constraints: a survey of linear and
//!   nonlinear algorithms", IET Control Theory Appl. 4(8), 2010, §2.3).
//!
//! After the updates the error is injected into the nominal state and reset (Solà §6.2-6.3,
//! the reset Jacobian taken as the identity). Each step also returns what the
//! Rauch-Tung-Striebel smoother needs (see `smoother.rs`).

// Index loops read like the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

use glam::{DMat3, DQuat, DVec3};

use super::{FilterSettings, Geometry};
use crate::linalg::{self, set_block, Mat};
use crate::profile::ImuSample;
use crate::rotation::{exp_rotation, skew};

/// Size of the error state.
pub const N: usize = 28;
/// Error-state index of `δθ` (world frame).
pub const TH: usize = 0;
/// … of `δp`.
pub const P: usize = 3;
/// … of `δv`.
pub const V: usize = 6;
/// … of `δb_g`.
pub const BG: usize = 9;
/// … of `δb_a`.
pub const BA: usize = 12;
/// … of `δo`.
pub const OFF: usize = 15;
/// … of `δα`.
pub const DIR: usize = 17;
/// … of `δK`, the accelerometer's sensitivity error (3): symmetric and acting only on the
/// plane ⟂ `w₀`, the direction of gravity in the sensor frame at the initial rest:
/// `δK = δκ₀·t₁t₁ᵀ + δκ₁·t₂t₂ᵀ + δκ₂·(t₁t₂ᵀ + t₂t₁ᵀ)` with `t₁, t₂ ⟂ w₀`. That is all of
/// `K` that gravity can tell from the rest, to first order in the tilts a task visits:
/// what `K` does to `w₀` reads like a constant bias, its `w₀` row on the plane like a tilt
/// of the body frame, and its antisymmetric part like a rotation of the accelerometer's
/// axes against the gyro's. Estimating those too leaves directions the filter cannot
/// see; it then splits the initial tilt error between bias and `K` and keeps part of it
/// (the shaft's elevation off by ~1° with a 20 mg bias).
pub const KA: usize = 19;
/// … of `δG`, the gyro's sensitivity error matrix, symmetric (6: the components
/// [`SYMMETRIC`]). Its antisymmetric part (a rotation of the gyro's axes) is left out on
/// purpose: together with the accelerometer's it only re-defines which frame is "the
/// sensor's" (rotating the body frame by ρ, adding `[ρ]ₓ` to both `K` and `G` and turning
/// the shaft's direction back by ρ changes no measurement), so estimating both leaves a
/// direction the filter cannot see and wanders along. The body frame is the gyro's.
pub const KG: usize = 22;

/// The (row, column) of each symmetric component of `δG`: the diagonal, then the upper
/// triangle (each off-diagonal component sets both of its entries).
pub const SYMMETRIC: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

/// `δG_k·ω` for the symmetric component `k`.
fn sym_times(k: usize, w: [f64; 3]) -> [f64; 3] {
    let (m, j) = SYMMETRIC[k];
    let mut out = [0.0; 3];
    out[m] += w[j];
    if m != j {
        out[j] += w[m];
    }
    out
}

/// An error-state covariance.
pub type Cov = Mat<N>;
/// An error-state vector.
pub type ErrVec = [f64; N];

/// The filter's nominal state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// `v_world = world_from_sensor * v_sensor`.
    pub world_from_sensor: DQuat,
    /// Sensor position, world frame (pivot at the origin), metres.
    pub position_m: DVec3,
    /// Sensor velocity, world frame, m/s.
    pub velocity_m_s: DVec3,
    /// Gyro bias, sensor frame, rad/s.
    pub gyr_bias_rad_s: DVec3,
    /// Accelerometer bias, sensor frame, m/s².
    pub acc_bias_m_s2: DVec3,
    /// Accelerometer sensitivity error `K` (scale factors on the diagonal, cross-axis
    /// terms off it): `f̃ = (I + K)·f + b`, so `f ≈ (I − K)·(f̃ − b)`.
    pub acc_sensitivity: DMat3,
    /// The two sensor-frame directions ⟂ gravity at the initial rest that `K` acts on.
    pub acc_plane: [DVec3; 2],
    /// Gyro sensitivity error `G`: `ω̃ = (I + G)·ω + b_g`, so `ω ≈ (I − G)·(ω̃ − b_g)`.
    pub gyr_sensitivity: DMat3,
    /// The shaft's line in the sensor frame.
    pub shaft: ShaftLine,
}

/// The shaft's axis in the sensor frame: the line `{offset + λ·dir}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShaftLine {
    /// Unit vector along the shaft towards the tip.
    pub dir: DVec3,
    /// Two unit vectors ⟂ `dir` and each other, near the configured axis's lateral axes.
    pub lateral: [DVec3; 2],
    /// Offset of the line from the sensor along `lateral`, metres.
    pub offset_m: [f64; 2],
}

impl ShaftLine {
    /// Along `dir`, with lateral axes made from `near` (Gram-Schmidt) and `offset_m`.
    pub fn new(dir: DVec3, near: [DVec3; 2], offset_m: [f64; 2]) -> Self {
        let dir = dir.normalize();
        let l1 = (near[0] - near[0].dot(dir) * dir).normalize();
        let l2 = (near[1] - near[1].dot(dir) * dir - near[1].dot(l1) * l1).normalize();
        Self {
            dir,
            lateral: [l1, l2],
            offset_m,
        }
    }

    /// The configured axis, no offset.
    pub fn of_axis(axis: super::ShaftAxis) -> Self {
        Self::new(axis.unit(), axis.lateral(), [0.0; 2])
    }

    /// The offset as a sensor-frame vector, metres.
    pub fn offset(&self) -> DVec3 {
        self.offset_m[0] * self.lateral[0] + self.offset_m[1] * self.lateral[1]
    }

    /// Corrected by `δo` and `δα` (error-state components `OFF..OFF+2`, `DIR..DIR+2`).
    pub fn corrected(&self, d_offset_m: [f64; 2], d_dir_rad: [f64; 2]) -> Self {
        let dir = self.dir + d_dir_rad[0] * self.lateral[0] + d_dir_rad[1] * self.lateral[1];
        let offset_m = [
            self.offset_m[0] + d_offset_m[0],
            self.offset_m[1] + d_offset_m[1],
        ];
        Self::new(dir, self.lateral, offset_m)
    }

    /// Angle between `dir` and `axis`, radians.
    pub fn angle_from(&self, axis: DVec3) -> f64 {
        self.dir.angle_between(axis)
    }
}

fn vec3(x: &ErrVec, i: usize) -> DVec3 {
    DVec3::new(x[i], x[i + 1], x[i + 2])
}

fn put3(row: &mut ErrVec, i: usize, v: DVec3) {
    row[i] = v.x;
    row[i + 1] = v.y;
    row[i + 2] = v.z;
}

impl Nominal {
    /// Adds an error-state correction (Solà eq. 282 with global angular error:
    /// `q ← Exp(δθ) ⊗ q`).
    pub fn inject(&mut self, dx: &ErrVec) {
        self.world_from_sensor = (exp_rotation(vec3(dx, TH)) * self.world_from_sensor).normalize();
        self.position_m += vec3(dx, P);
        self.velocity_m_s += vec3(dx, V);
        self.gyr_bias_rad_s += vec3(dx, BG);
        self.acc_bias_m_s2 += vec3(dx, BA);
        let [t1, t2] = self.acc_plane;
        let outer = |a: DVec3, b: DVec3| DMat3::from_cols(a * b.x, a * b.y, a * b.z);
        self.acc_sensitivity += dx[KA] * outer(t1, t1)
            + dx[KA + 1] * outer(t2, t2)
            + dx[KA + 2] * (outer(t1, t2) + outer(t2, t1));
        let mut g = [[0.0; 3]; 3];
        for (k, &(m, j)) in SYMMETRIC.iter().enumerate() {
            g[j][m] += dx[KG + k];
            if m != j {
                g[m][j] += dx[KG + k];
            }
        }
        self.gyr_sensitivity += DMat3::from_cols_array_2d(&g);
        self.shaft = self
            .shaft
            .corrected([dx[OFF], dx[OFF + 1]], [dx[DIR], dx[DIR + 1]]);
    }
}

/// The instrument's fixed geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaft {
    /// The configured axis: along the shaft towards the tip, sensor frame.
    pub axis: DVec3,
    /// Sensor to tip, metres.
    pub sensor_to_tip_m: f64,
    /// Depth range, metres.
    pub depth_range_m: (f64, f64),
}

impl Shaft {
    /// Of `geometry`.
    pub fn new(geometry: &Geometry) -> Self {
        Self {
            axis: geometry.shaft_axis.unit(),
            sensor_to_tip_m: geometry.sensor_to_tip_m,
            depth_range_m: geometry.depth_range_m(),
        }
    }

    /// Depth (pivot to tip along the shaft) of a pose, metres: `L + e·(Rᵀ·p)`.
    pub fn depth_m(&self, world_from_sensor: DQuat, position_m: DVec3, line: &ShaftLine) -> f64 {
        self.sensor_to_tip_m + line.dir.dot(world_from_sensor.inverse() * position_m)
    }

    /// Tip position, world frame: `p + R·(o + L·e)`.
    pub fn tip_m(&self, world_from_sensor: DQuat, position_m: DVec3, line: &ShaftLine) -> DVec3 {
        position_m + world_from_sensor * (line.offset() + self.sensor_to_tip_m * line.dir)
    }
}

/// Sums over the current update interval.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Interval {
    samples: usize,
    rest_samples: usize,
    duration_s: f64,
    // Non-trivial blocks of Φ over the interval (Φ_θθ = Φ_vv = Φ_pp = I, Φ_pv = T·I).
    th_bg: DMat3,
    v_th: DMat3,
    v_bg: DMat3,
    v_ba: DMat3,
    p_th: DMat3,
    p_bg: DMat3,
    p_ba: DMat3,
    /// Σ (Rᵀv − ω × Rᵀp), sensor frame, m/s.
    pivot_velocity_sum_m_s: DVec3,
    /// Φ_vK and Φ_pK (3×3 each).
    v_k: [[f64; 3]; 3],
    p_k: [[f64; 3]; 3],
    /// Φ_θG, Φ_vG and Φ_pG (3×6 each, in the components of [`SYMMETRIC`]).
    th_g: [[f64; 6]; 3],
    v_g: [[f64; 6]; 3],
    p_g: [[f64; 6]; 3],
    /// Σ ω̃ (raw gyro), rad/s.
    gyr_sum_rad_s: DVec3,
    /// ∫ |lateral ω| dt, radians.
    lateral_rotation_rad: f64,
}

impl Default for Interval {
    fn default() -> Self {
        Self {
            samples: 0,
            rest_samples: 0,
            duration_s: 0.0,
            th_bg: DMat3::ZERO,
            v_th: DMat3::ZERO,
            v_bg: DMat3::ZERO,
            v_ba: DMat3::ZERO,
            p_th: DMat3::ZERO,
            p_bg: DMat3::ZERO,
            p_ba: DMat3::ZERO,
            pivot_velocity_sum_m_s: DVec3::ZERO,
            v_k: [[0.0; 3]; 3],
            p_k: [[0.0; 3]; 3],
            th_g: [[0.0; 6]; 3],
            v_g: [[0.0; 6]; 3],
            p_g: [[0.0; 6]; 3],
            gyr_sum_rad_s: DVec3::ZERO,
            lateral_rotation_rad: 0.0,
        }
    }
}

/// What the RTS smoother needs of one step: `P⁺ₖ₋₁·Φₖᵀ` and the Cholesky factor of `P⁻ₖ`,
/// so that the gain `Gₖ₋₁ = P⁺ₖ₋₁·Φₖᵀ·(P⁻ₖ)⁻¹` can be applied (or formed) when needed.
#[derive(Debug, Clone, PartialEq)]
pub struct SmootherFactors {
    /// `P⁺ₖ₋₁·Φₖᵀ`.
    pub posterior_phi_t: Cov,
    /// `L` with `L·Lᵀ = P⁻ₖ`.
    pub prior_cholesky: Cov,
}

/// What one covariance step produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// For the smoother; `None` when `P⁻ₖ` was not positive definite (nothing is smoothed
    /// through this step).
    pub smoothing: Option<Box<SmootherFactors>>,
    /// The correction applied at this step (posterior − prior).
    pub correction: ErrVec,
    /// Whether the whole interval was at rest.
    pub rest: bool,
    /// Samples in the interval.
    pub samples: usize,
    /// Its length, seconds.
    pub duration_s: f64,
    /// ∫ |lateral ω| dt over it, radians.
    pub lateral_rotation_rad: f64,
    /// How far the depth's prediction went below the least depth before the depth range
    /// was applied, metres (0 when it did not, or the range was not enforced).
    pub below_min_depth_m: f64,
}

/// A measurement of the strapdown's drift, taken at the next step: the error of the
/// nominal position and velocity (estimate − truth) and their standard deviations. How the
/// filter finds its port again after the instrument was out (see `port.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    /// Error of the position, world frame, metres.
    pub position_error_m: DVec3,
    /// Its standard deviation, metres.
    pub position_sigma_m: f64,
    /// Error of the velocity, world frame, m/s.
    pub velocity_error_m_s: DVec3,
    /// Its standard deviation, m/s.
    pub velocity_sigma_m_s: f64,
}

/// Noise levels of one sample as measured at the initial rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleNoise {
    /// Gyro standard deviation per axis and sample, rad/s.
    pub gyr_rad_s: f64,
    /// Accelerometer standard deviation per axis and sample, m/s².
    pub acc_m_s2: f64,
    /// The nominal sample period, seconds.
    pub dt_s: f64,
}

/// The filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    /// Nominal state.
    pub nominal: Nominal,
    /// Error-state covariance.
    pub cov: Cov,
    /// Gravity magnitude as this accelerometer reads it (from the initial rest), m/s².
    pub gravity_m_s2: f64,
    /// Whether the depth range is enforced (off during calibration, so a wrong axis shows).
    pub enforce_depth_range: bool,
    /// Whether the shaft is in its port: off, the pivot rows and the depth range are left
    /// out and the filter is a strapdown with zero-velocity updates.
    pub in_port: bool,
    /// A drift measurement for the next step.
    pub anchor: Option<Anchor>,
    /// Σ of normalised innovations squared of the pivot constraints, and their count.
    pub pivot_nis: (f64, u64),
    /// Whether steps return what the smoother needs (off for a pass whose records are
    /// thrown away).
    pub smoothing: bool,
    settings: FilterSettings,
    shaft: Shaft,
    noise: SampleNoise,
    previous: ImuSample,
    interval: Interval,
}

impl Filter {
    /// A filter at the end of the initial rest: `acc_mean_m_s2`/`gyr_mean_rad_s` are the
    /// rest's means over `rest_samples` samples.
    pub fn new(
        settings: &FilterSettings,
        geometry: &Geometry,
        acc_mean_m_s2: DVec3,
        gyr_mean_rad_s: DVec3,
        rest_samples: usize,
        noise: SampleNoise,
        last: ImuSample,
    ) -> Self {
        let shaft = Shaft::new(geometry);
        let line = ShaftLine::of_axis(geometry.shaft_axis);
        // Gravity is known (the lab's local value); what the accelerometer reads beyond it
        // at rest is its bias along the vertical.
        let gravity_m_s2 = settings.gravity_m_s2;
        let measured_m_s2 = acc_mean_m_s2.length();
        let up_s = acc_mean_m_s2 / measured_m_s2;
        // Tilt from gravity, heading zero.
        let q = DQuat::from_rotation_arc(up_s, DVec3::Z);
        let r = DMat3::from_quat(q);
        let (dmin, dmax) = shaft.depth_range_m;
        let depth0 = settings.prior_depth_m.clamp(dmin, dmax.max(dmin));
        let u = q * line.dir;
        let position_m = -(shaft.sensor_to_tip_m - depth0) * u;
        let nominal = Nominal {
            world_from_sensor: q,
            position_m,
            velocity_m_s: DVec3::ZERO,
            gyr_bias_rad_s: gyr_mean_rad_s,
            acc_bias_m_s2: (measured_m_s2 - gravity_m_s2) * up_s,
            acc_sensitivity: DMat3::ZERO,
            acc_plane: {
                let t1 = up_s.any_orthonormal_vector();
                [t1, up_s.cross(t1)]
            },
            gyr_sensitivity: DMat3::ZERO,
            shaft: line,
        };

        let mut cov = linalg::zeros::<N>();
        // Tilt and horizontal accelerometer bias are one unknown at rest: the mean specific
        // force fixes Rᵀ(g ẑ) + b_a. With b_a = −g·Rᵀ[ẑ]ₓ·δθ the prior keeps that sum; the
        // vertical component is as uncertain as the local gravity.
        let sigma_ba = settings.noise.acc_bias_sigma_m_s2;
        let sigma_tilt = (sigma_ba / gravity_m_s2).min(settings.initial_tilt_sigma_rad);
        let sigma_heading = 1e-6;
        let sigma_th = DMat3::from_diagonal(DVec3::new(
            sigma_tilt * sigma_tilt,
            sigma_tilt * sigma_tilt,
            sigma_heading * sigma_heading,
        ));
        let j = -gravity_m_s2 * r.transpose() * skew(DVec3::Z);
        set_block(&mut cov, TH, TH, &sigma_th);
        let ba_th = j * sigma_th;
        set_block(&mut cov, BA, TH, &ba_th);
        set_block(&mut cov, TH, BA, &ba_th.transpose());
        let vertical = DMat3::from_cols(up_s * up_s.x, up_s * up_s.y, up_s * up_s.z)
            * settings.gravity_sigma_m_s2.powi(2);
        let independent = DMat3::from_diagonal(DVec3::splat(1e-6));
        set_block(
            &mut cov,
            BA,
            BA,
            &(j * sigma_th * j.transpose() + vertical + independent),
        );
        let sd = settings.prior_depth_sigma_m;
        let pp = DMat3::from_cols(u * u.x, u * u.y, u * u.z) * (sd * sd)
            + DMat3::from_diagonal(DVec3::splat(1e-8));
        set_block(&mut cov, P, P, &pp);
        set_block(&mut cov, V, V, &DMat3::from_diagonal(DVec3::splat(1e-6)));
        let bg_var =
            noise.gyr_rad_s.powi(2) / rest_samples.max(1) as f64 + (0.02f64.to_radians()).powi(2);
        set_block(
            &mut cov,
            BG,
            BG,
            &DMat3::from_diagonal(DVec3::splat(bg_var)),
        );
        let so = settings.shaft_offset_sigma_m;
        for row in 0..3 {
            for col in 0..3 {
                let nz = &settings.noise;
                let (acc, gyr) = if row == col {
                    (nz.acc_scale_sigma, nz.gyr_scale_sigma)
                } else {
                    (nz.acc_cross_axis_sigma, nz.gyr_cross_axis_sigma)
                };
                if row == col {
                    let sigma = if row < 2 {
                        acc
                    } else {
                        nz.acc_cross_axis_sigma
                    };
                    cov[KA + row][KA + row] = sigma * sigma;
                }
                if let Some(k) = SYMMETRIC.iter().position(|&rc| rc == (row, col)) {
                    cov[KG + k][KG + k] = gyr * gyr;
                }
            }
        }
        let sa = settings.shaft_direction_sigma_rad;
        for i in 0..2 {
            cov[OFF + i][OFF + i] = so * so;
            cov[DIR + i][DIR + i] = sa * sa;
        }
        Self {
            nominal,
            cov,
            gravity_m_s2,
            enforce_depth_range: false,
            in_port: true,
            anchor: None,
            pivot_nis: (0.0, 0),
            smoothing: true,
            settings: *settings,
            shaft,
            noise,
            previous: last,
            interval: Interval::default(),
        }
    }

    /// The shaft geometry.
    pub fn shaft(&self) -> &Shaft {
        &self.shaft
    }

    /// Samples in the current interval so far.
    pub fn interval_samples(&self) -> usize {
        self.interval.samples
    }

    /// Strapdown over one sample period ending at `s`, `dt_s` after the previous sample
    /// (trapezoidal in the angular rate and in the world-frame acceleration).
    pub fn propagate(&mut self, s: &ImuSample, dt_s: f64, rest: bool) {
        let n = &mut self.nominal;
        let correct_gyr = |w: DVec3| {
            let w = w - n.gyr_bias_rad_s;
            w - n.gyr_sensitivity * w
        };
        let w_prev = correct_gyr(self.previous.gyr_rad_s);
        let w_new = correct_gyr(s.gyr_rad_s);
        let w_mid = 0.5 * (w_prev + w_new);
        let r_old = DMat3::from_quat(n.world_from_sensor);
        let q_new = (n.world_from_sensor * exp_rotation(w_mid * dt_s)).normalize();
        let r_new = DMat3::from_quat(q_new);
        let correct = |f: DVec3| {
            let f = f - n.acc_bias_m_s2;
            f - n.acc_sensitivity * f
        };
        let (fs_old, fs_new) = (correct(self.previous.acc_m_s2), correct(s.acc_m_s2));
        let f_old = r_old * fs_old;
        let f_new = r_new * fs_new;
        let f_world = 0.5 * (f_old + f_new);
        let fs_mid = 0.5 * (fs_old + fs_new);
        let acc_world = f_world - DVec3::new(0.0, 0.0, self.gravity_m_s2);
        n.position_m += n.velocity_m_s * dt_s + 0.5 * acc_world * dt_s * dt_s;
        n.velocity_m_s += acc_world * dt_s;
        n.world_from_sensor = q_new;

        // Φ ← (I + F·dt)·Φ, block by block (old values on the right).
        let it = &mut self.interval;
        let r_mid = 0.5 * (r_old + r_new);
        let f_skew = skew(f_world);
        it.p_th += dt_s * it.v_th;
        it.p_bg += dt_s * it.v_bg;
        it.p_ba += dt_s * it.v_ba;
        it.v_th -= dt_s * f_skew;
        it.v_bg -= dt_s * (f_skew * it.th_bg);
        it.v_ba -= dt_s * r_mid;
        it.th_bg -= dt_s * r_mid;
        // δv̇ = −R·δK·f and δθ̇ = −R·δG·ω: column 3m + j of row i is R_im·f_j (R_im·ω_j);
        // δv̇ = −[Rf]ₓ·δθ carries δG on into v.
        let [t1, t2] = n.acc_plane;
        let (f1, f2) = (t1.dot(fs_mid), t2.dot(fs_mid));
        // R·Bₖ·f for the three basis matrices of δK, world frame.
        let r_bf = [
            r_mid * (t1 * f1),
            r_mid * (t2 * f2),
            r_mid * (t1 * f2 + t2 * f1),
        ];
        let w = w_mid.to_array();
        let dg_w: [[f64; 3]; 6] = std::array::from_fn(|k| sym_times(k, w));
        for i in 0..3 {
            for k in 0..3 {
                it.p_k[i][k] += dt_s * it.v_k[i][k];
                // δv̇ = −R·δK·f.
                it.v_k[i][k] -= dt_s * r_bf[k][i];
            }
            for k in 0..6 {
                it.p_g[i][k] += dt_s * it.v_g[i][k];
                let mut skew_th = 0.0;
                for m in 0..3 {
                    skew_th += f_skew.col(m)[i] * it.th_g[m][k];
                }
                it.v_g[i][k] -= dt_s * skew_th;
            }
            for (k, dgw) in dg_w.iter().enumerate() {
                let r_dgw: f64 = (0..3).map(|m| r_mid.col(m)[i] * dgw[m]).sum();
                it.th_g[i][k] -= dt_s * r_dgw;
            }
        }

        // The pivot-velocity residual at this sample.
        let rt = r_new.transpose();
        let p_s = rt * n.position_m;
        let v_s = rt * n.velocity_m_s;
        it.pivot_velocity_sum_m_s += v_s - w_new.cross(p_s);
        it.gyr_sum_rad_s += s.gyr_rad_s;
        let e = n.shaft.dir;
        it.lateral_rotation_rad += (w_new - w_new.dot(e) * e).length() * dt_s;
        it.samples += 1;
        it.rest_samples += usize::from(rest);
        it.duration_s += dt_s;
        self.previous = *s;
    }

    /// Scalar update with measurement row `h`, `residual = z − h(x̂)`, variance `r`;
    /// accumulates the correction in `dx`. Returns the normalised innovation squared.
    fn update(&mut self, h: &ErrVec, residual: f64, r: f64, dx: &mut ErrVec) -> Option<f64> {
        // h is sparse: P·hᵀ over its non-zero entries only.
        let mut nz = [0usize; N];
        let mut count = 0;
        for (j, &hj) in h.iter().enumerate() {
            if hj != 0.0 {
                nz[count] = j;
                count += 1;
            }
        }
        let nz = &nz[..count];
        let mut ph = [0.0; N];
        for (phi, row) in ph.iter_mut().zip(self.cov.iter()) {
            *phi = nz.iter().map(|&j| row[j] * h[j]).sum();
        }
        let s: f64 = (0..N).map(|i| h[i] * ph[i]).sum::<f64>() + r;
        if !(s > 0.0 && s.is_finite() && residual.is_finite()) {
            return None;
        }
        let nu = residual - (0..N).map(|i| h[i] * dx[i]).sum::<f64>();
        for i in 0..N {
            dx[i] += ph[i] / s * nu;
        }
        for (row, &phi) in self.cov.iter_mut().zip(ph.iter()) {
            let k = phi / s;
            for (c, &phj) in row.iter_mut().zip(ph.iter()) {
                *c -= k * phj;
            }
        }
        Some(nu * nu / s)
    }

    /// Ends the update interval: covariance propagation, the constraints, injection.
    ///
    /// `gyr_around_rad_s` is the raw angular rate of the samples either side of the
    /// interval (not in it): the pivot-velocity row's Jacobian uses it instead of the
    /// interval's own mean. With the interval's own gyro in both the residual and the
    /// Jacobian their noises correlate, and the estimate of the sensor-to-pivot distance
    /// is pulled towards zero (the errors-in-variables attenuation bias, Fuller,
    /// "Measurement Error Models", 1987, §1.1): ~4 mm of depth with the analog board's
    /// gyro noise. `None`: the interval's own mean.
    pub fn step(&mut self, gyr_around_rad_s: Option<DVec3>) -> Step {
        let it = self.interval;
        self.interval = Interval::default();
        let t = it.duration_s;
        let mut phi = linalg::identity::<N>();
        set_block(&mut phi, TH, BG, &it.th_bg);
        set_block(&mut phi, V, TH, &it.v_th);
        set_block(&mut phi, V, BG, &it.v_bg);
        set_block(&mut phi, V, BA, &it.v_ba);
        set_block(&mut phi, P, TH, &it.p_th);
        set_block(&mut phi, P, BG, &it.p_bg);
        set_block(&mut phi, P, BA, &it.p_ba);
        for i in 0..3 {
            phi[P + i][V + i] = t;
            for k in 0..3 {
                phi[V + i][KA + k] = it.v_k[i][k];
                phi[P + i][KA + k] = it.p_k[i][k];
            }
            for k in 0..6 {
                phi[TH + i][KG + k] = it.th_g[i][k];
                phi[V + i][KG + k] = it.v_g[i][k];
                phi[P + i][KG + k] = it.p_g[i][k];
            }
        }
        // Discrete process noise of white rate and acceleration noise and of the random
        // walks over the interval (Groves eq. 14.83, with Φ ≈ I inside the interval).
        let nz = &self.settings.noise;
        // White noise of standard deviation σ per sample integrates like a density of
        // σ·√dt: at low rates (aliased noise) that exceeds the datasheet's density.
        let sn = &self.noise;
        let qa = nz
            .acc_m_s2_sqrt_hz
            .powi(2)
            .max(sn.acc_m_s2.powi(2) * sn.dt_s);
        let qg = nz
            .gyr_rad_s_sqrt_hz
            .powi(2)
            .max(sn.gyr_rad_s.powi(2) * sn.dt_s);
        // Φ is sparse: Φ·P skips its zeros, and Φ·P·Φᵀ = Φ·(Φ·P)ᵀ since P is symmetric.
        let phi_p = linalg::mul(&phi, &self.cov);
        let posterior_phi_t = linalg::transpose(&phi_p);
        let mut prior = linalg::mul(&phi, &posterior_phi_t);
        for i in 0..3 {
            prior[TH + i][TH + i] += qg * t;
            prior[V + i][V + i] += qa * t;
            prior[P + i][P + i] += qa * t * t * t / 3.0;
            prior[P + i][V + i] += qa * t * t / 2.0;
            prior[V + i][P + i] += qa * t * t / 2.0;
            prior[BG + i][BG + i] += nz.gyr_bias_walk_rad_s_sqrt_s.powi(2) * t;
            prior[BA + i][BA + i] += nz.acc_bias_walk_m_s2_sqrt_s.powi(2) * t;
        }
        for i in 0..2 {
            prior[OFF + i][OFF + i] += 1e-10 * t;
            prior[DIR + i][DIR + i] += 1e-10 * t;
        }
        linalg::symmetrize(&mut prior);
        let smoothing = if self.smoothing {
            linalg::cholesky(&prior).map(|prior_cholesky| {
                Box::new(SmootherFactors {
                    posterior_phi_t,
                    prior_cholesky,
                })
            })
        } else {
            None
        };
        self.cov = prior;

        let mut dx = [0.0; N];
        let mut below_min_depth_m = 0.0;
        if it.samples > 0 {
            below_min_depth_m = self.measure(&it, gyr_around_rad_s, &mut dx);
        }
        self.nominal.inject(&dx);
        linalg::symmetrize(&mut self.cov);
        Step {
            smoothing,
            correction: dx,
            rest: it.samples > 0 && it.rest_samples == it.samples,
            samples: it.samples,
            duration_s: it.duration_s,
            lateral_rotation_rad: it.lateral_rotation_rad,
            below_min_depth_m,
        }
    }

    /// The interval's measurements; returns how far the depth's prediction went below the
    /// least depth (0 if it did not).
    fn measure(&mut self, it: &Interval, gyr_around_rad_s: Option<DVec3>, dx: &mut ErrVec) -> f64 {
        let n = self.nominal;
        let r = DMat3::from_quat(n.world_from_sensor);
        let rt = r.transpose();
        let p = n.position_m;
        let v = n.velocity_m_s;
        let p_s = rt * p;
        let count = it.samples as f64;
        let w = gyr_around_rad_s.unwrap_or(it.gyr_sum_rad_s / count) - n.gyr_bias_rad_s;
        let w = w - n.gyr_sensitivity * w;
        let mean_residual = it.pivot_velocity_sum_m_s / count;
        // The gyro noise's share of the pivot-velocity residual (|p|·σ_ω), averaged over
        // the interval; neighbouring samples are correlated by the sensors' filters, so
        // count half of them as independent.
        let gyr_var_mean = self.noise.gyr_rad_s.powi(2) / (0.5 * count).max(1.0);
        let s = self.settings;
        let line = n.shaft;
        let e = line.dir;
        if let Some(a) = self.anchor.take() {
            for k in 0..3 {
                let mut h = [0.0; N];
                h[P + k] = 1.0;
                self.update(&h, -a.position_error_m[k], a.position_sigma_m.powi(2), dx);
                let mut h = [0.0; N];
                h[V + k] = 1.0;
                self.update(
                    &h,
                    -a.velocity_error_m_s[k],
                    a.velocity_sigma_m_s.powi(2),
                    dx,
                );
            }
        }
        let lateral: &[DVec3] = if self.in_port { &line.lateral } else { &[] };
        for (i, l) in lateral.iter().enumerate() {
            let rl = r * *l;
            // Position: residual −(l·Rᵀp + o_i); turning e towards l_i by δα_i turns l_i
            // by −δα_i·e.
            let mut h = [0.0; N];
            put3(&mut h, TH, rl.cross(p));
            put3(&mut h, P, rl);
            h[OFF + i] = 1.0;
            h[DIR + i] = -e.dot(p_s);
            let residual = -(l.dot(p_s) + line.offset_m[i]);
            if let Some(nis) = self.update(&h, residual, s.pivot_position_sigma_m.powi(2), dx) {
                self.pivot_nis.0 += nis;
                self.pivot_nis.1 += 1;
            }
            // Velocity: residual −l·mean(Rᵀv − ω × Rᵀp).
            let b = r * l.cross(w);
            let mut h = [0.0; N];
            put3(&mut h, TH, rl.cross(v) - b.cross(p));
            put3(&mut h, V, rl);
            put3(&mut h, P, -b);
            let h_bg = p_s.cross(*l);
            put3(&mut h, BG, h_bg);
            for k in 0..6 {
                let dgw = sym_times(k, w.to_array());
                h[KG + k] = (0..3).map(|m| h_bg[m] * dgw[m]).sum();
            }
            h[DIR + i] = -e.dot(mean_residual);
            let residual = -l.dot(mean_residual);
            let var = s.pivot_velocity_sigma_m_s.powi(2) + p.length_squared() * gyr_var_mean;
            if let Some(nis) = self.update(&h, residual, var, dx) {
                self.pivot_nis.0 += nis;
                self.pivot_nis.1 += 1;
            }
        }
        if it.rest_samples == it.samples {
            let gyr_mean = it.gyr_sum_rad_s / count;
            for k in 0..3 {
                let mut h = [0.0; N];
                h[V + k] = 1.0;
                self.update(&h, -v[k], s.zero_velocity_sigma_m_s.powi(2), dx);
                let mut h = [0.0; N];
                h[BG + k] = 1.0;
                let residual = gyr_mean[k] - n.gyr_bias_rad_s[k];
                self.update(&h, residual, gyr_var_mean, dx);
            }
        }
        let mut below_min_depth_m = 0.0;
        if self.enforce_depth_range && self.in_port {
            let re = r * e;
            let mut h = [0.0; N];
            put3(&mut h, TH, re.cross(p));
            put3(&mut h, P, re);
            h[DIR] = line.lateral[0].dot(p_s);
            h[DIR + 1] = line.lateral[1].dot(p_s);
            let predicted =
                self.shaft.sensor_to_tip_m + e.dot(p_s) + (0..N).map(|i| h[i] * dx[i]).sum::<f64>();
            let (lo, hi) = self.shaft.depth_range_m;
            let bound = if predicted < lo {
                below_min_depth_m = lo - predicted;
                Some(lo)
            } else if predicted > hi {
                Some(hi)
            } else {
                None
            };
            if let Some(bound) = bound {
                let residual = bound - (self.shaft.sensor_to_tip_m + e.dot(p_s));
                self.update(&h, residual, 1e-10, dx);
            }
        }
        below_min_depth_m
    }

    /// Sensor-to-pivot distance along the shaft, metres, and its standard deviation.
    pub fn sensor_to_pivot_m(&self) -> (f64, f64) {
        let n = &self.nominal;
        let r = DMat3::from_quat(n.world_from_sensor);
        let e = n.shaft.dir;
        let p_s = r.transpose() * n.position_m;
        let re = r * e;
        let mut h = [0.0; N];
        put3(&mut h, TH, re.cross(n.position_m));
        put3(&mut h, P, re);
        h[DIR] = n.shaft.lateral[0].dot(p_s);
        h[DIR + 1] = n.shaft.lateral[1].dot(p_s);
        let var: f64 = (0..N)
            .map(|i| (0..N).map(|j| h[i] * self.cov[i][j] * h[j]).sum::<f64>())
            .sum();
        (-e.dot(p_s), var.max(0.0).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobians_match_finite_differences() {
        // The pivot-velocity residual lateral(Rᵀv − ω × Rᵀp) against its error-state rows.
        let line = ShaftLine::of_axis(Geometry::default().shaft_axis);
        let q = DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.5, 0.8);
        let p = DVec3::new(0.1, -0.2, 0.15);
        let v = DVec3::new(0.03, 0.01, -0.02);
        let w_m = DVec3::new(0.2, -0.4, 0.1);
        let bg = DVec3::new(0.01, 0.02, -0.01);
        let residual = |q: DQuat, p: DVec3, v: DVec3, bg: DVec3, l: DVec3| {
            let rt = DMat3::from_quat(q).transpose();
            l.dot(rt * v - (w_m - bg).cross(rt * p))
        };
        for l in line.lateral {
            let r = DMat3::from_quat(q);
            let w = w_m - bg;
            let b = r * l.cross(w);
            let rl = r * l;
            let h_th = rl.cross(v) - b.cross(p);
            let h_p = -b;
            let h_bg = (r.transpose() * p).cross(l);
            let eps = 1e-7;
            let base = residual(q, p, v, bg, l);
            for k in 0..3 {
                let mut d = DVec3::ZERO;
                d[k] = eps;
                let num_th = (residual(exp_rotation(d) * q, p, v, bg, l) - base) / eps;
                let num_p = (residual(q, p + d, v, bg, l) - base) / eps;
                let num_bg = (residual(q, p, v, bg + d, l) - base) / eps;
                assert!(
                    (num_th - h_th[k]).abs() < 1e-6,
                    "θ{k}: {num_th} vs {}",
                    h_th[k]
                );
                assert!((num_p - h_p[k]).abs() < 1e-6, "p{k}");
                assert!(
                    (num_bg - h_bg[k]).abs() < 1e-6,
                    "bg{k}: {num_bg} vs {}",
                    h_bg[k]
                );
            }
            // Position row: l·Rᵀp.
            let pos = |q: DQuat| l.dot(DMat3::from_quat(q).transpose() * p);
            for k in 0..3 {
                let mut d = DVec3::ZERO;
                d[k] = eps;
                let num = (pos(exp_rotation(d) * q) - pos(q)) / eps;
                assert!((num - rl.cross(p)[k]).abs() < 1e-6);
            }
        }
    }
}
