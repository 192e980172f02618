//! The seed report's tracker, reproduced as a baseline: "Design of Inertial Tracking System
//! for Laparoscopic Instrument Trajectory Analysis" (2010), Figure 15 and Appendix B
//! (`Calibrate`, `angularVelIntegrate`, `accelerationIntegrate`, `movementEndCheck`), run on
//! SI inputs instead of ADC counts.
//!
//! Faithful to the Arduino code, including what makes it fail:
//! - zero levels: the mean of the first 100 samples of every channel (`Calibrate`), gravity
//!   included, so "no gravity compensation (besides the initial orientation)" (§5);
//! - gyro: bias removed, a ±0.3 rad/s discrimination window per axis, trapezoidal
//!   integration of each axis into angle increments, then
//!   `R_base ← R_base · Rx(dθx)·Ry(dθy)·Rz(dθz)` every step (Euler angles, post-multiplied);
//! - accelerometer: zero level removed, a ±0.3 m/s² window and the "5 m/s²" clamp per axis
//!   (both in the sensor frame), rotated by `R_base`, integrated twice with the trapezoid;
//! - velocity reset: an axis whose (base-frame) acceleration was exactly zero for 4
//!   consecutive samples gets its velocity set to zero (`movementEndCheck`).
//!
//! Not from the seed, only to express its result in LapTrace's frames: the seed's base frame
//! is the sensor frame at calibration (its author kept the board flat); the output is
//! `world_from_sensor = level_from_calibration · R_base`, where `level_from_calibration` tilts
//! the mean calibration accelerometer reading onto world +Z, and positions are rotated the
//! same way. The report's printout swaps X and Y and scales to centimetres (`PosX =
//! posY*100`); that is a display convention and is left out.

use glam::{DMat3, DQuat, DVec3};

use super::Output;
use crate::profile::ImuSample;
use crate::rotation::level_from_acc;

/// The seed's constants (Appendix B).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedSettings {
    /// Samples averaged for the zero levels (`count1 != 100`).
    pub calibration_samples: u32,
    /// Discrimination window of the gyro, rad/s (`dw = 0.3` in `angularVelIntegrate`).
    pub gyr_window_rad_s: f64,
    /// Discrimination window of the accelerometer, m/s² (`dw = 0.3` in
    /// `accelerationIntegrate`).
    pub acc_window_m_s2: f64,
    /// Readings at or beyond this are taken for "an unwanted gravity component" and zeroed,
    /// m/s² (`dwMax = 5`).
    pub acc_clamp_m_s2: f64,
    /// Consecutive zero-acceleration samples after which an axis's velocity is reset
    /// (`countx >= 4`).
    pub zero_count_reset: u32,
}

impl Default for SeedSettings {
    fn default() -> Self {
        Self {
            calibration_samples: 100,
            gyr_window_rad_s: 0.3,
            acc_window_m_s2: 0.3,
            acc_clamp_m_s2: 5.0,
            zero_count_reset: 4,
        }
    }
}

/// The seed tracker's state (the Arduino sketch's globals).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedState {
    /// Sums, then (once calibrated) means, of the first samples.
    gyr_zero_rad_s: DVec3,
    acc_zero_m_s2: DVec3,
    calibration_count: u32,
    /// `R_base`: base frame (the sensor frame at calibration) from sensor.
    base_from_sensor: DMat3,
    /// `angVel[0]`, `acc[0]` (base frame), `vel[0]`, `pos[0]`.
    prev_gyr_rad_s: DVec3,
    prev_acc_m_s2: DVec3,
    velocity_m_s: DVec3,
    position_m: DVec3,
    /// `countx`, `county`, `countz`.
    zero_counts: [u32; 3],
    /// Tilt of the calibration reading onto world +Z (output frame only).
    world_from_base: DQuat,
}

impl Default for SeedState {
    fn default() -> Self {
        Self {
            gyr_zero_rad_s: DVec3::ZERO,
            acc_zero_m_s2: DVec3::ZERO,
            calibration_count: 0,
            base_from_sensor: DMat3::IDENTITY,
            prev_gyr_rad_s: DVec3::ZERO,
            prev_acc_m_s2: DVec3::ZERO,
            velocity_m_s: DVec3::ZERO,
            position_m: DVec3::ZERO,
            zero_counts: [0; 3],
            world_from_base: DQuat::IDENTITY,
        }
    }
}

/// `Rx(a)·Ry(b)·Rz(c)` as `calculateRotation` builds it.
fn calculate_rotation(d_theta_rad: DVec3) -> DMat3 {
    DMat3::from_rotation_x(d_theta_rad.x)
        * DMat3::from_rotation_y(d_theta_rad.y)
        * DMat3::from_rotation_z(d_theta_rad.z)
}

/// Zeroes each component within `±window` (inclusive, as `<=`/`>=` in the sketch).
fn window(v: DVec3, window: f64) -> DVec3 {
    let f = |x: f64| if x <= window && x >= -window { 0.0 } else { x };
    DVec3::new(f(v.x), f(v.y), f(v.z))
}

/// Zeroes each component at or beyond `±clamp`.
fn clamp_out(v: DVec3, clamp: f64) -> DVec3 {
    let f = |x: f64| if x >= clamp || x <= -clamp { 0.0 } else { x };
    DVec3::new(f(v.x), f(v.y), f(v.z))
}

/// The seed's tracker, one sample at a time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SeedTracker {
    settings: SeedSettings,
    state: SeedState,
}

impl SeedTracker {
    /// A tracker that has seen nothing.
    pub fn new(settings: SeedSettings) -> Self {
        Self {
            settings,
            state: SeedState::default(),
        }
    }

    /// A tracker continuing from a saved state.
    pub fn from_state(settings: SeedSettings, state: SeedState) -> Self {
        Self { settings, state }
    }

    /// The state to save.
    pub fn state(&self) -> &SeedState {
        &self.state
    }

    /// Whether the 100 calibration samples have been seen.
    pub fn calibrated(&self) -> bool {
        self.state.calibration_count >= self.settings.calibration_samples
    }

    /// Processes one sample taken `dt_s` after the previous one (the sketch's `loop()`, or
    /// one pass of `Calibrate()` while calibrating).
    pub fn update(&mut self, imu: &ImuSample, dt_s: f64) -> Output {
        let s = &self.settings;
        let st = &mut self.state;
        if st.calibration_count < s.calibration_samples {
            st.gyr_zero_rad_s += imu.gyr_rad_s;
            st.acc_zero_m_s2 += imu.acc_m_s2;
            st.calibration_count += 1;
            if st.calibration_count == s.calibration_samples {
                let n = f64::from(st.calibration_count);
                st.gyr_zero_rad_s /= n;
                st.acc_zero_m_s2 /= n;
                st.world_from_base = level_from_acc(st.acc_zero_m_s2);
            }
            return Output {
                world_from_sensor: st.world_from_base,
                position_m: DVec3::ZERO,
                at_rest: true,
            };
        }

        // angularVelIntegrate
        let ang_vel = window(imu.gyr_rad_s - st.gyr_zero_rad_s, s.gyr_window_rad_s);
        let d_theta = (ang_vel + st.prev_gyr_rad_s) * 0.5 * dt_s;
        st.prev_gyr_rad_s = ang_vel;
        st.base_from_sensor *= calculate_rotation(d_theta);

        // accelerationIntegrate
        let acc = window(imu.acc_m_s2 - st.acc_zero_m_s2, s.acc_window_m_s2);
        let acc = clamp_out(acc, s.acc_clamp_m_s2);
        let acc_base = st.base_from_sensor * acc;
        let velocity = st.velocity_m_s + (acc_base + st.prev_acc_m_s2) * 0.5 * dt_s;
        st.position_m += (velocity + st.velocity_m_s) * 0.5 * dt_s;
        st.velocity_m_s = velocity;

        // movementEndCheck
        for axis in 0..3 {
            if acc_base[axis] == 0.0 {
                st.zero_counts[axis] += 1;
            } else {
                st.zero_counts[axis] = 0;
            }
            if st.zero_counts[axis] >= s.zero_count_reset {
                st.velocity_m_s[axis] = 0.0;
            }
        }
        st.prev_acc_m_s2 = acc_base;
        let at_rest = st.zero_counts.iter().all(|&c| c >= s.zero_count_reset);
        Output {
            world_from_sensor: (st.world_from_base
                * DQuat::from_mat3(&st.base_from_sensor).normalize())
            .normalize(),
            position_m: st.world_from_base * st.position_m,
            at_rest,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(acc: DVec3) -> ImuSample {
        ImuSample {
            acc_m_s2: acc,
            gyr_rad_s: DVec3::new(0.01, -0.02, 0.005),
        }
    }

    #[test]
    fn calibration_zeroes_gravity_at_the_start_orientation() {
        let mut t = SeedTracker::new(SeedSettings::default());
        let acc = DVec3::new(0.3, -0.2, 9.8);
        for _ in 0..100 {
            t.update(&still(acc), 0.01);
            assert!(t.calibrated() || t.state().calibration_count < 100);
        }
        assert!(t.calibrated());
        // Held still after calibration: nothing moves, the output is level.
        let mut last = None;
        for _ in 0..200 {
            last = Some(t.update(&still(acc), 0.01));
        }
        let o = last.unwrap();
        assert_eq!(o.position_m, DVec3::ZERO);
        assert!((o.world_from_sensor * acc.normalize() - DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn the_discrimination_windows_drop_slow_rotation_and_small_acceleration() {
        let mut t = SeedTracker::new(SeedSettings::default());
        for _ in 0..100 {
            t.update(&still(DVec3::new(0.0, 0.0, 9.8)), 0.01);
        }
        // 0.29 rad/s about x for 1 s: below the window, the seed sees no rotation.
        let mut o = None;
        for _ in 0..100 {
            o = Some(t.update(
                &ImuSample {
                    acc_m_s2: DVec3::new(0.0, 0.0, 9.8),
                    gyr_rad_s: DVec3::new(0.29 + 0.01, -0.02, 0.005),
                },
                0.01,
            ));
        }
        assert!(o.unwrap().world_from_sensor.angle_between(DQuat::IDENTITY) < 1e-12);
        // A 6 m/s² push is clamped to zero ("unwanted gravity component"); 1 m/s² counts.
        let mut t2 = t;
        let push = |t: &mut SeedTracker, a: f64| {
            t.update(
                &ImuSample {
                    acc_m_s2: DVec3::new(a, 0.0, 9.8),
                    gyr_rad_s: DVec3::new(0.01, -0.02, 0.005),
                },
                0.01,
            )
        };
        assert_eq!(push(&mut t, 6.0).position_m, DVec3::ZERO);
        push(&mut t2, 1.0);
        assert!(push(&mut t2, 1.0).position_m.x > 0.0);
    }

    #[test]
    fn velocity_resets_after_four_zero_samples() {
        let mut t = SeedTracker::new(SeedSettings::default());
        let rest = still(DVec3::new(0.0, 0.0, 9.8));
        for _ in 0..100 {
            t.update(&rest, 0.01);
        }
        let push = ImuSample {
            acc_m_s2: DVec3::new(1.0, 0.0, 9.8),
            gyr_rad_s: rest.gyr_rad_s,
        };
        for _ in 0..10 {
            t.update(&push, 0.01);
        }
        let p: Vec<f64> = (0..6).map(|_| t.update(&rest, 0.01).position_m.x).collect();
        // Still coasting for the first samples, then stopped: the 4th zero resets velocity.
        assert!(p[1] > p[0] && p[2] > p[1]);
        assert_eq!(p[4], p[5]);
    }
}
