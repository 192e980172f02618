//! Ground-truth motion of a laparoscopic instrument through a fixed pivot (the trocar).
//!
//! A task is a sequence of segments, each a [`Activity`]:
//!
//! - **rest**: the instrument left alone in its port, truly still (the only time a
//!   zero-velocity update is right);
//! - **calibration**: pivoting about the port at a constant depth (a Lissajous sweep of the
//!   shaft), the few seconds after the initial rest that the tracker calibrates on;
//! - **hold**: held still by hand (grasping, releasing, pausing), so not still at all:
//!   physiological tremor and a slow sway;
//! - **move**: a straight minimum-jerk path of the tip between targets of an FLS-like peg
//!   transfer (reach, descend, grasp, lift, transfer, release), with roll about the shaft
//!   and insertion-depth changes, tremor and sway on top.
//!
//! The shaft always passes through the pivot, so the tip position and the roll about the
//! shaft fix the whole pose: shaft direction `u = tip / |tip|` (the pivot is the origin of
//! the instrument's frame), sensor on the handle at `-(sensor_to_tip - depth) · u`.
//!
//! Tremor follows the usual description of physiological tremor: a narrow band at 8-12 Hz
//! of a few tens of micrometres at the hand (Elble & Koller, "Tremor", Johns Hopkins 1990,
//! ch. 1; McAuley & Marsden, "Physiological and pathological tremors and rhythmic central
//! motor control", Brain 123(8), 2000), modelled as a few sinusoids of slowly modulated
//! amplitude; the sway is the same at 0.2-0.8 Hz. Both fade in and out over
//! [`TREMOR_FADE_S`] next to a rest, so every signal stays smooth.
//!
//! This file holds a plan and its evaluation at any instant; `task.rs` says what is asked,
//! `builder.rs` and `peg_transfer.rs` build the plans, `tremor.rs` draws the tremor.

use glam::{DMat3, DQuat, DVec3};

use super::rng::Rng;
use super::task::TaskSettings;
use super::tremor::{Tremor, TREMOR_FADE_S};

/// Where the instrument is: its tip and its roll about the shaft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipPose {
    /// Tip position in the instrument's frame (origin at its pivot, Z up), metres.
    pub tip_m: DVec3,
    /// Rotation about the shaft, radians.
    pub roll_rad: f64,
}

/// What the hand is doing at an instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activity {
    /// Left alone in the port: truly still.
    Rest,
    /// Pivoting about the port at constant depth, for the tracker's pivot calibration.
    Calibration,
    /// Held by hand at one place: tremor and sway only.
    Hold,
    /// Moving between targets.
    Move,
}

/// Minimum-jerk position profile, 0 → 1 over τ ∈ [0, 1] (Flash & Hogan, "The coordination of
/// arm movements", J. Neurosci. 5(7), 1985): 10τ³ − 15τ⁴ + 6τ⁵, zero velocity and
/// acceleration at both ends.
pub fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// Geometry of the simulated instrument.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstrumentGeometry {
    /// Distance from the IMU on the handle to the tip, along the shaft, metres.
    pub sensor_to_tip_m: f64,
}

impl Default for InstrumentGeometry {
    fn default() -> Self {
        // A standard 5 mm laparoscopic grasper: ~36 cm shaft plus the handle to the IMU.
        Self {
            sensor_to_tip_m: 0.40,
        }
    }
}

/// How the tip moves within a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Path {
    /// A straight minimum-jerk move (or a hold, when `from == to`).
    Line { from: TipPose, to: TipPose },
    /// Pivoting about the port at constant depth: the shaft turned from `centre` by
    /// `a·sin(2πft)` about the horizontal axis ⟂ the shaft and `b·sin(4πft)` about the
    /// vertical (a figure of eight), both ramped in and out by a minimum-jerk envelope.
    Pivot {
        centre: TipPose,
        amp_a_rad: f64,
        amp_b_rad: f64,
        freq_hz: f64,
        ramp_s: f64,
    },
}

/// One piece of a plan: `path` from `start_s` for `duration_s` seconds.
#[derive(Debug, Clone, Copy)]
pub(super) struct Segment {
    pub(super) start_s: f64,
    pub(super) duration_s: f64,
    pub(super) path: Path,
    pub(super) activity: Activity,
}

/// A whole task, played once; [`MotionPlan::pose_at`] repeats it endlessly.
#[derive(Debug, Clone)]
pub struct MotionPlan {
    segments: Vec<Segment>,
    /// Per segment: end of the last rest at or before it and start of the next rest at or
    /// after it, seconds (for the tremor's fades).
    rest_bounds_s: Vec<(f64, f64)>,
    tremor: Tremor,
    duration_s: f64,
    /// The instrument that performs it.
    pub geometry: InstrumentGeometry,
}

impl MotionPlan {
    /// The plan of `segments` (back to back from 0 s, `duration_s` in all), with its
    /// tremor and sway drawn from `rng` as `task` says.
    pub(super) fn from_segments(
        segments: Vec<Segment>,
        duration_s: f64,
        rng: &mut Rng,
        geometry: InstrumentGeometry,
        task: &TaskSettings,
    ) -> Self {
        let mut rest_bounds_s = vec![(f64::NEG_INFINITY, f64::INFINITY); segments.len()];
        let mut last_rest_end = f64::NEG_INFINITY;
        for (i, s) in segments.iter().enumerate() {
            if s.activity == Activity::Rest {
                last_rest_end = s.start_s + s.duration_s;
            }
            rest_bounds_s[i].0 = last_rest_end;
        }
        let mut next_rest_start = f64::INFINITY;
        for (i, s) in segments.iter().enumerate().rev() {
            if s.activity == Activity::Rest {
                next_rest_start = s.start_s;
            }
            rest_bounds_s[i].1 = next_rest_start;
        }
        Self {
            duration_s,
            segments,
            rest_bounds_s,
            tremor: Tremor::new(rng, task),
            geometry,
        }
    }

    /// Length of one pass of the task.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    fn segment_index(&self, t: f64) -> usize {
        self.segments
            .partition_point(|s| s.start_s <= t)
            .saturating_sub(1)
    }

    /// Tip pose at time `t_s` without tremor and sway (the plan repeats after
    /// [`Self::duration_s`]).
    pub fn planned_pose_at(&self, t_s: f64) -> TipPose {
        let t = t_s.rem_euclid(self.duration_s);
        let s = &self.segments[self.segment_index(t)];
        s.path.at(t - s.start_s, s.duration_s)
    }

    /// Tip pose at time `t_s`, tremor and sway included (the plan repeats after
    /// [`Self::duration_s`]).
    pub fn pose_at(&self, t_s: f64) -> TipPose {
        let t = t_s.rem_euclid(self.duration_s);
        let i = self.segment_index(t);
        let s = &self.segments[i];
        let base = s.path.at(t - s.start_s, s.duration_s);
        if s.activity == Activity::Rest {
            return base;
        }
        let (rest_end, rest_start) = self.rest_bounds_s[i];
        let fade = minimum_jerk(((t - rest_end).min(rest_start - t)) / TREMOR_FADE_S);
        if fade <= 0.0 {
            return base;
        }
        // Tremor as a function of the unwrapped time, so repeats do not repeat it.
        let [a, b, depth, roll] = self.tremor.at(t_s).map(|x| x * fade);
        let depth_m = base.tip_m.length();
        let u = base.tip_m / depth_m;
        let (e1, e2) = lateral_axes(u);
        let u_new = (u + a * e1 + b * e2).normalize();
        TipPose {
            tip_m: (depth_m + depth) * u_new,
            roll_rad: base.roll_rad + roll,
        }
    }

    /// What the hand is doing at `t_s`.
    pub fn activity_at(&self, t_s: f64) -> Activity {
        let t = t_s.rem_euclid(self.duration_s);
        self.segments[self.segment_index(t)].activity
    }

    /// When the plan's first calibration phase ends (0 if it has none), seconds (sampled
    /// every 0.05 s).
    pub fn calibration_end_s(&self) -> f64 {
        let step = 0.05;
        let n = (self.duration_s() / step) as usize;
        let mut seen = false;
        for i in 0..n {
            let t = i as f64 * step;
            let calibrating = self.activity_at(t) == Activity::Calibration;
            if seen && !calibrating {
                return t;
            }
            seen |= calibrating;
        }
        0.0
    }

    /// Whether the plan neither rests nor calibrates anywhere in `[from_s, to_s]` (sampled
    /// every 0.05 s and at `to_s`): where an episode may be placed without spoiling the
    /// rests the tracker re-anchors at or its pivot calibration.
    pub fn is_clear_of_rests(&self, from_s: f64, to_s: f64) -> bool {
        let step = 0.05;
        let n = ((to_s - from_s) / step).ceil().max(0.0) as usize;
        (0..=n).all(|i| {
            let t = (from_s + i as f64 * step).min(to_s);
            !matches!(self.activity_at(t), Activity::Rest | Activity::Calibration)
        })
    }

    /// Whether the instrument is truly still at `t_s` (a rest: no tremor, no motion).
    pub fn is_still_at(&self, t_s: f64) -> bool {
        self.activity_at(t_s) == Activity::Rest
    }

    /// Orientation of the sensor at `pose`: sensor x along the shaft towards the tip, y and z
    /// turned by the roll from a y axis that starts horizontal.
    pub fn world_from_sensor(&self, pose: &TipPose) -> DQuat {
        world_from_sensor(pose)
    }

    /// Position of the sensor on the handle at `pose`, metres.
    pub fn sensor_position_m(&self, pose: &TipPose) -> DVec3 {
        let depth_m = pose.tip_m.length();
        let u = pose.tip_m / depth_m;
        -(self.geometry.sensor_to_tip_m - depth_m) * u
    }
}

/// [`MotionPlan::world_from_sensor`] (it depends on the pose only). Keeping the y axis
/// horizontal before the roll means a shaft swung sideways near the vertical also turns
/// about itself (at the azimuth's rate × the cosine of its tilt).
pub(super) fn world_from_sensor(pose: &TipPose) -> DQuat {
    let x = pose.tip_m.normalize();
    let y0 = DVec3::Z.cross(x).normalize();
    let z0 = x.cross(y0);
    let (s, c) = pose.roll_rad.sin_cos();
    let y = c * y0 + s * z0;
    let z = x.cross(y);
    DQuat::from_mat3(&DMat3::from_cols(x, y, z)).normalize()
}

/// Two unit vectors ⟂ `u` and each other: horizontal, then `u ×` it.
pub(super) fn lateral_axes(u: DVec3) -> (DVec3, DVec3) {
    let e1 = DVec3::Z.cross(u).normalize();
    (e1, u.cross(e1))
}

impl Path {
    pub(super) fn at(&self, t_s: f64, duration_s: f64) -> TipPose {
        match *self {
            Path::Line { from, to } => {
                let k = minimum_jerk(t_s / duration_s);
                TipPose {
                    tip_m: from.tip_m.lerp(to.tip_m, k),
                    roll_rad: from.roll_rad + (to.roll_rad - from.roll_rad) * k,
                }
            }
            Path::Pivot {
                centre,
                amp_a_rad,
                amp_b_rad,
                freq_hz,
                ramp_s,
            } => {
                use std::f64::consts::TAU;
                let envelope =
                    minimum_jerk(t_s / ramp_s) * minimum_jerk((duration_s - t_s) / ramp_s);
                let a = envelope * amp_a_rad * (TAU * freq_hz * t_s).sin();
                let b = envelope * amp_b_rad * (2.0 * TAU * freq_hz * t_s).sin();
                let u = centre.tip_m.normalize();
                let (horizontal, _) = lateral_axes(u);
                // Swing about the horizontal axis ⟂ the shaft (towards and away from the
                // trainee), then about the vertical (side to side).
                let u = DQuat::from_rotation_z(b) * (DQuat::from_axis_angle(horizontal, a) * u);
                TipPose {
                    tip_m: centre.tip_m.length() * u,
                    roll_rad: centre.roll_rad,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_jerk_boundary_values() {
        assert_eq!(minimum_jerk(0.0), 0.0);
        assert_eq!(minimum_jerk(1.0), 1.0);
        assert!((minimum_jerk(0.5) - 0.5).abs() < 1e-12);
        // Zero slope at both ends.
        let h = 1e-6;
        assert!(minimum_jerk(h) / h < 1e-6);
        assert!((1.0 - minimum_jerk(1.0 - h)) / h < 1e-6);
    }
}
