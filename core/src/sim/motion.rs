//! Ground-truth motion of a laparoscopic instrument through a fixed pivot (the trocar).
//!
//! The tip moves between targets of a peg-transfer-like task (reach, descend, grasp, lift,
//! transfer, release) along straight minimum-jerk paths, with rests between. The shaft always
//! passes through the pivot, so the tip position and the roll about the shaft fix the whole
//! pose: shaft direction `u = (tip - pivot) / |tip - pivot|`, sensor on the handle at
//! `pivot - (sensor_to_tip - depth) · u`.

use glam::{DMat3, DQuat, DVec3};

use super::rng::Rng;

/// Where the instrument is: its tip and its roll about the shaft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipPose {
    /// Tip position in the world frame (origin at the pivot, Z up), metres.
    pub tip_m: DVec3,
    /// Rotation about the shaft, radians.
    pub roll_rad: f64,
}

/// A straight minimum-jerk move (or a hold, when `from == to`).
#[derive(Debug, Clone, Copy)]
struct Segment {
    start_s: f64,
    duration_s: f64,
    from: TipPose,
    to: TipPose,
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

/// A whole task, played once; [`MotionPlan::pose_at`] repeats it endlessly.
#[derive(Debug, Clone)]
pub struct MotionPlan {
    segments: Vec<Segment>,
    duration_s: f64,
    /// The instrument that performs it.
    pub geometry: InstrumentGeometry,
}

/// Initial rest, long enough for the tracker's bias estimate.
const INITIAL_REST_S: f64 = 3.0;

impl MotionPlan {
    /// A peg transfer (after the FLS task): six objects lifted from pegs on the left of the
    /// board and placed on pegs on the right, with pauses and a few rests. Timings and
    /// targets vary with `rng`. Starts and ends at rest at the same home pose, so repeating
    /// the plan is seamless.
    pub fn peg_transfer(rng: &mut Rng, geometry: InstrumentGeometry) -> Self {
        // The board lies 14 cm below the port and 8 cm in front of it, so the shaft leans
        // about 30° from vertical, as in a box trainer.
        let board_centre_m = DVec3::new(0.0, 0.08, -0.14);
        let home = TipPose {
            tip_m: board_centre_m + DVec3::new(0.0, -0.02, 0.05),
            roll_rad: 0.0,
        };
        let mut plan = PlanBuilder {
            segments: Vec::new(),
            t_s: 0.0,
            at: home,
        };
        plan.hold(INITIAL_REST_S);
        for object in 0..6 {
            let row = f64::from(object % 3) - 1.0;
            let peg = |side: f64, rng: &mut Rng| {
                board_centre_m
                    + DVec3::new(
                        side * 0.045 + rng.range(-0.004, 0.004),
                        row * 0.025 + rng.range(-0.004, 0.004),
                        0.0,
                    )
            };
            let (pick_m, place_m) = (peg(-1.0, rng), peg(1.0, rng));
            let above = DVec3::new(0.0, 0.0, 0.025);
            let roll = plan.at.roll_rad;
            plan.move_to(pick_m + above, roll, rng.range(0.8, 1.4));
            plan.move_to(pick_m, roll, rng.range(0.4, 0.7));
            plan.hold(rng.range(0.3, 0.8)); // grasp
            plan.move_to(pick_m + above, roll, rng.range(0.4, 0.7));
            let new_roll = (roll + rng.range(-0.5, 0.5)).clamp(-0.8, 0.8);
            plan.move_to(place_m + above, new_roll, rng.range(1.0, 1.6));
            plan.move_to(place_m, new_roll, rng.range(0.4, 0.7));
            plan.hold(rng.range(0.3, 0.8)); // release
            plan.move_to(place_m + above, new_roll, rng.range(0.4, 0.7));
            if object % 2 == 1 {
                plan.hold(rng.range(1.0, 2.0)); // a rest between objects
            }
        }
        plan.move_to(home.tip_m, home.roll_rad, rng.range(1.0, 1.5));
        plan.hold(2.0);
        Self {
            duration_s: plan.t_s,
            segments: plan.segments,
            geometry,
        }
    }

    /// Length of one pass of the task.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Tip pose at time `t_s` (the plan repeats after [`Self::duration_s`]).
    pub fn pose_at(&self, t_s: f64) -> TipPose {
        let t = t_s.rem_euclid(self.duration_s);
        let i = self
            .segments
            .partition_point(|s| s.start_s <= t)
            .saturating_sub(1);
        let s = &self.segments[i];
        let k = minimum_jerk((t - s.start_s) / s.duration_s);
        TipPose {
            tip_m: s.from.tip_m.lerp(s.to.tip_m, k),
            roll_rad: s.from.roll_rad + (s.to.roll_rad - s.from.roll_rad) * k,
        }
    }

    /// Whether the instrument is still at `t_s` (inside a hold).
    pub fn is_still_at(&self, t_s: f64) -> bool {
        let t = t_s.rem_euclid(self.duration_s);
        let i = self
            .segments
            .partition_point(|s| s.start_s <= t)
            .saturating_sub(1);
        self.segments[i].from == self.segments[i].to
    }

    /// Orientation of the sensor at `pose`: sensor x along the shaft towards the tip, y and z
    /// turned by the roll from a y axis that starts horizontal.
    pub fn world_from_sensor(&self, pose: &TipPose) -> DQuat {
        let x = pose.tip_m.normalize();
        let y0 = DVec3::Z.cross(x).normalize();
        let z0 = x.cross(y0);
        let (s, c) = pose.roll_rad.sin_cos();
        let y = c * y0 + s * z0;
        let z = x.cross(y);
        DQuat::from_mat3(&DMat3::from_cols(x, y, z)).normalize()
    }

    /// Position of the sensor on the handle at `pose`, metres.
    pub fn sensor_position_m(&self, pose: &TipPose) -> DVec3 {
        let depth_m = pose.tip_m.length();
        let u = pose.tip_m / depth_m;
        -(self.geometry.sensor_to_tip_m - depth_m) * u
    }
}

struct PlanBuilder {
    segments: Vec<Segment>,
    t_s: f64,
    at: TipPose,
}

impl PlanBuilder {
    fn move_to(&mut self, tip_m: DVec3, roll_rad: f64, duration_s: f64) {
        let to = TipPose { tip_m, roll_rad };
        self.segments.push(Segment {
            start_s: self.t_s,
            duration_s,
            from: self.at,
            to,
        });
        self.t_s += duration_s;
        self.at = to;
    }

    fn hold(&mut self, duration_s: f64) {
        let at = self.at;
        self.move_to(at.tip_m, at.roll_rad, duration_s);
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

    #[test]
    fn shaft_passes_through_the_pivot_and_task_loops() {
        let plan = MotionPlan::peg_transfer(&mut Rng::new(3), InstrumentGeometry::default());
        assert!(plan.duration_s() > 30.0 && plan.duration_s() < 90.0);
        for i in 0..500 {
            let t = i as f64 * 0.1;
            let pose = plan.pose_at(t);
            let q = plan.world_from_sensor(&pose);
            let shaft = q * DVec3::X;
            let sensor = plan.sensor_position_m(&pose);
            // Tip, pivot (origin) and sensor are collinear along the shaft.
            assert!(shaft.cross(pose.tip_m).length() < 1e-9);
            assert!(shaft.cross(sensor).length() < 1e-9);
            assert!((pose.tip_m - sensor).length() - 0.40 < 1e-9);
            assert!(pose.tip_m.z < -0.05, "tip stays inside the box");
        }
        let (a, b) = (plan.pose_at(0.0), plan.pose_at(plan.duration_s() - 1e-9));
        assert!((a.tip_m - b.tip_m).length() < 1e-9);
        assert!(plan.is_still_at(1.0));
    }
}
