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

use glam::{DMat3, DQuat, DVec3};

use super::rng::Rng;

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

/// The task to play, in seconds of each phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSettings {
    /// Initial rest (the tracker's bias and gravity estimate), seconds.
    pub initial_rest_s: f64,
    /// Pivoting about the port after the initial rest, seconds; 0: no calibration phase.
    pub calibration_s: f64,
    /// Rest after the calibration, seconds.
    pub post_calibration_rest_s: f64,
    /// Peg transfers are added until the task has lasted at least this long, seconds.
    /// FLS peg transfers take 1-5 minutes; the default (one pass of six objects) keeps the
    /// looping live simulation short.
    pub task_s: f64,
    /// Every this many objects the trainee lets go of the instrument for a rest (1.5-3 s);
    /// 0: no rests during the task.
    pub rest_every_objects: u32,
    /// RMS of the tremor's angular motion of the shaft about the pivot, radians (per
    /// lateral axis; the roll tremor is three times this).
    pub tremor_rms_rad: f64,
    /// RMS of the tremor along the shaft, metres.
    pub tremor_depth_rms_m: f64,
    /// RMS of the slow sway's angular motion, radians (per lateral axis).
    pub sway_rms_rad: f64,
    /// RMS of the sway along the shaft, metres.
    pub sway_depth_rms_m: f64,
    /// If > 0, exactly this many objects are transferred and [`Self::task_s`] is ignored
    /// (a fixed task, so that its time tells a slow trainee from a quick one).
    pub objects: u32,
    /// How the trainee moves ([`Skill::AS_PLANNED`]: the plan's own timings, no
    /// hesitations or corrections).
    pub skill: Skill,
}

/// How skilled the simulated trainee is: the knobs that turn the planned task into a
/// novice-like or expert-like execution. The validation literature's novices take longer,
/// travel longer and more hesitant paths with more sub-movements, correct their depth
/// more often and sit idle more (Chmarra et al., Surg. Endosc. 21, 2007; Oropesa et al.,
/// Surg. Endosc. 27(3), 2013; Datta et al., J. Am. Coll. Surg. 193(5), 2001). With
/// [`Skill::AS_PLANNED`] the plan is exactly the one without these knobs (same random
/// draws), so every seed keeps its task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Skill {
    /// Every move and hold takes this many times its planned duration.
    pub slowness: f64,
    /// Chance that a move between targets is made of chained sub-movements: it stops short
    /// of the target and off to the side, then corrects, without a pause between (a longer
    /// and jerkier movement).
    pub submovement_p: f64,
    /// How far off the side the first sub-movement lands, fraction of the move's length.
    pub miss_fraction: f64,
    /// Chance that a move stops midway for a hesitation (held still, hand on the
    /// instrument) before going on.
    pub hesitation_p: f64,
    /// Longest hesitation, seconds (each lasts 0.3 s to this).
    pub hesitation_s: f64,
    /// Chance that a descent onto a peg misjudges the depth (too shallow or too deep) and
    /// corrects it along the shaft.
    pub depth_correction_p: f64,
    /// Largest depth misjudgement, metres (each 40-100 % of it).
    pub depth_error_m: f64,
}

impl Skill {
    /// The plan's own execution: no knob turned.
    pub const AS_PLANNED: Skill = Skill {
        slowness: 1.0,
        submovement_p: 0.0,
        miss_fraction: 0.0,
        hesitation_p: 0.0,
        hesitation_s: 0.0,
        depth_correction_p: 0.0,
        depth_error_m: 0.0,
    };

    /// One subject of `cohort`: each knob drawn uniformly from the cohort's range with a
    /// generator seeded by `subject` (so subjects differ, and cohorts overlap a little in
    /// single knobs but not in all of them).
    pub fn of(cohort: Cohort, subject: u64) -> Skill {
        let mut rng = Rng::new(subject ^ 0x5C11_0000_0000_0007);
        let mut r = |lo: f64, hi: f64| rng.range(lo, hi);
        match cohort {
            Cohort::Expert => Skill {
                slowness: r(0.8, 1.05),
                submovement_p: r(0.0, 0.1),
                miss_fraction: r(0.05, 0.15),
                hesitation_p: r(0.0, 0.05),
                hesitation_s: 0.8,
                depth_correction_p: r(0.0, 0.1),
                depth_error_m: 0.006,
            },
            Cohort::Novice => Skill {
                slowness: r(1.2, 1.8),
                submovement_p: r(0.4, 0.8),
                miss_fraction: r(0.25, 0.5),
                hesitation_p: r(0.15, 0.35),
                hesitation_s: 2.0,
                depth_correction_p: r(0.25, 0.6),
                depth_error_m: 0.012,
            },
        }
    }

    fn sanitized(&self) -> Self {
        let clamp = |x: f64, lo: f64, hi: f64, default: f64| {
            if x.is_finite() {
                x.clamp(lo, hi)
            } else {
                default
            }
        };
        Self {
            slowness: clamp(self.slowness, 0.2, 5.0, 1.0),
            submovement_p: clamp(self.submovement_p, 0.0, 1.0, 0.0),
            miss_fraction: clamp(self.miss_fraction, 0.0, 1.0, 0.0),
            hesitation_p: clamp(self.hesitation_p, 0.0, 1.0, 0.0),
            hesitation_s: clamp(self.hesitation_s, 0.3, 60.0, 0.3),
            depth_correction_p: clamp(self.depth_correction_p, 0.0, 1.0, 0.0),
            depth_error_m: clamp(self.depth_error_m, 0.0, 0.05, 0.0),
        }
    }
}

impl Default for Skill {
    fn default() -> Self {
        Self::AS_PLANNED
    }
}

/// A simulated cohort of trainees ([`Skill::of`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cohort {
    /// Quick, direct, few corrections.
    Expert,
    /// Slow, hesitant, many sub-movements and depth corrections.
    Novice,
}

impl Default for TaskSettings {
    fn default() -> Self {
        Self {
            initial_rest_s: 3.0,
            calibration_s: 6.0,
            post_calibration_rest_s: 2.0,
            task_s: 40.0,
            rest_every_objects: 2,
            // 0.15 mrad: ~40 µm at the sensor 26 cm behind the pivot, ~20 µm at the tip;
            // 0.15 m/s² RMS of lateral acceleration at the sensor at 10 Hz.
            tremor_rms_rad: 1.5e-4,
            tremor_depth_rms_m: 2.0e-5,
            sway_rms_rad: 1.5e-3,
            sway_depth_rms_m: 2.0e-4,
            objects: 0,
            skill: Skill::AS_PLANNED,
        }
    }
}

/// Longest task simulated, seconds (4 hours): longer asks are cut to it.
pub const MAX_TASK_S: f64 = 4.0 * 3600.0;

impl TaskSettings {
    /// The settings with every time made finite, non-negative and bounded (so no value
    /// can make the plan endless), and the tremor amplitudes non-negative.
    pub fn sanitized(&self) -> Self {
        let time = |x: f64, max: f64| {
            if x.is_finite() {
                x.clamp(0.0, max)
            } else {
                0.0
            }
        };
        let amp = |x: f64| {
            if x.is_finite() {
                x.clamp(0.0, 0.05)
            } else {
                0.0
            }
        };
        Self {
            initial_rest_s: time(self.initial_rest_s, 600.0),
            calibration_s: time(self.calibration_s, 600.0),
            post_calibration_rest_s: time(self.post_calibration_rest_s, 600.0),
            task_s: time(self.task_s, MAX_TASK_S),
            rest_every_objects: self.rest_every_objects,
            tremor_rms_rad: amp(self.tremor_rms_rad),
            tremor_depth_rms_m: amp(self.tremor_depth_rms_m),
            sway_rms_rad: amp(self.sway_rms_rad),
            sway_depth_rms_m: amp(self.sway_depth_rms_m),
            objects: self.objects,
            skill: self.skill.sanitized(),
        }
    }
}

/// How the tip moves within a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Path {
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

#[derive(Debug, Clone, Copy)]
struct Segment {
    start_s: f64,
    duration_s: f64,
    path: Path,
    activity: Activity,
}

/// One sinusoid of the tremor or sway: `amp·sin(2π f t + φ)`.
#[derive(Debug, Clone, Copy)]
struct Wobble {
    amp: f64,
    freq_hz: f64,
    phase_rad: f64,
}

/// The sinusoids of one degree of freedom and their common slow amplitude modulation
/// `1 + m·sin(2π f_m t + φ_m)` (the tremor's amplitude waxes and wanes).
#[derive(Debug, Clone)]
struct DofWobble {
    lines: Vec<Wobble>,
    mod_depth: f64,
    mod_freq_hz: f64,
    mod_phase_rad: f64,
}

impl DofWobble {
    fn at(&self, t_s: f64) -> f64 {
        use std::f64::consts::TAU;
        let envelope =
            1.0 + self.mod_depth * (TAU * self.mod_freq_hz * t_s + self.mod_phase_rad).sin();
        envelope
            * self
                .lines
                .iter()
                .map(|w| w.amp * (TAU * w.freq_hz * t_s + w.phase_rad).sin())
                .sum::<f64>()
    }
}

/// Perturbations on the four degrees of freedom: two lateral angles, depth, roll.
#[derive(Debug, Clone)]
struct Tremor {
    dof: [DofWobble; 4],
}

impl Tremor {
    fn new(rng: &mut Rng, task: &TaskSettings) -> Self {
        // Three tremor lines at 8-12 Hz and two sway lines at 0.2-0.8 Hz per degree of
        // freedom; a sum of k sinusoids of amplitude A has RMS A·√(k/2).
        let rms = [
            (task.tremor_rms_rad, task.sway_rms_rad),
            (task.tremor_rms_rad, task.sway_rms_rad),
            (task.tremor_depth_rms_m, task.sway_depth_rms_m),
            (3.0 * task.tremor_rms_rad, 2.0 * task.sway_rms_rad),
        ];
        let dof = rms.map(|(tremor, sway)| {
            let mut lines = Vec::with_capacity(5);
            for (count, lo, hi, total) in [(3, 8.0, 12.0, tremor), (2, 0.2, 0.8, sway)] {
                let amp = total / (f64::from(count) / 2.0).sqrt();
                for _ in 0..count {
                    lines.push(Wobble {
                        amp,
                        freq_hz: rng.range(lo, hi),
                        phase_rad: rng.range(0.0, std::f64::consts::TAU),
                    });
                }
            }
            DofWobble {
                lines,
                mod_depth: rng.range(0.2, 0.5),
                mod_freq_hz: rng.range(0.05, 0.3),
                mod_phase_rad: rng.range(0.0, std::f64::consts::TAU),
            }
        });
        Self { dof }
    }

    fn at(&self, t_s: f64) -> [f64; 4] {
        std::array::from_fn(|i| self.dof[i].at(t_s))
    }
}

/// Tremor and sway fade in over this long after a rest and out before the next, seconds.
pub const TREMOR_FADE_S: f64 = 0.3;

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

/// The board of a box trainer relative to the pivot of a single instrument: 14 cm below
/// the port and 8 cm in front of it, so the shaft leans about 30° from vertical.
const BOARD_CENTRE_M: DVec3 = DVec3::new(0.0, 0.08, -0.14);

/// Peg rows are this far apart (y), the two peg fields this far either side of the centre
/// (x), metres (the FLS board: two 6-peg fields).
const PEG_ROW_M: f64 = 0.025;
const PEG_FIELD_X_M: f64 = 0.045;

impl MotionPlan {
    /// A peg transfer (after the FLS task) with the default phases: see
    /// [`Self::peg_transfer_task`].
    pub fn peg_transfer(rng: &mut Rng, geometry: InstrumentGeometry) -> Self {
        Self::peg_transfer_task(rng, geometry, &TaskSettings::default())
    }

    /// A peg transfer (after the FLS task) by one instrument: initial rest, pivot
    /// calibration, rest, then objects lifted from the pegs of one field and placed on the
    /// other (left to right, then back after six), with holds to grasp and release,
    /// occasional withdrawals of the instrument (insertion-depth changes), roll changes, and
    /// rests every [`TaskSettings::rest_every_objects`] objects, until
    /// [`TaskSettings::task_s`] have passed; then home and a final rest, so that repeating
    /// the plan is seamless. Timings and targets vary with `rng`.
    pub fn peg_transfer_task(
        rng: &mut Rng,
        geometry: InstrumentGeometry,
        task: &TaskSettings,
    ) -> Self {
        let task = &task.sanitized();
        let home = TipPose {
            tip_m: BOARD_CENTRE_M + DVec3::new(0.0, -0.02, 0.05),
            roll_rad: 0.0,
        };
        let mut plan = PlanBuilder::new(home);
        plan.start(rng, task);
        let task_start_s = plan.t_s;
        let mut object = 0u32;
        let skill = task.skill;
        let slow = skill.slowness;
        let more = |plan: &PlanBuilder, object: u32| {
            if task.objects > 0 {
                object < task.objects
            } else {
                plan.t_s - task_start_s < task.task_s || object == 0
            }
        };
        while more(&plan, object) {
            let side = if (object / 6).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let row = f64::from(object % 3) - 1.0;
            let peg = |x_side: f64, rng: &mut Rng| {
                BOARD_CENTRE_M
                    + DVec3::new(
                        x_side * PEG_FIELD_X_M + rng.range(-0.004, 0.004),
                        row * PEG_ROW_M + rng.range(-0.004, 0.004),
                        0.0,
                    )
            };
            let (pick_m, place_m) = (peg(-side, rng), peg(side, rng));
            let above = DVec3::new(0.0, 0.0, rng.range(0.02, 0.035));
            let roll = plan.at.roll_rad;
            plan.visit_peg(rng, &skill, (pick_m, above), roll, (0.8, 1.4), slow); // grasp
            let new_roll = (roll + rng.range(-0.5, 0.5)).clamp(-0.8, 0.8);
            if object % 3 == 2 {
                // Withdraw the instrument along the shaft and push it back in: a depth
                // change of several centimetres with little change of direction.
                let at = plan.at.tip_m;
                let back = at * (1.0 - rng.range(0.02, 0.05) / at.length());
                let d = rng.range(0.6, 1.0);
                plan.move_to(back, new_roll, d * slow);
                let d = rng.range(0.2, 0.6);
                plan.hold(d * slow);
            }
            plan.visit_peg(rng, &skill, (place_m, above), new_roll, (1.0, 1.6), slow); // release
            object += 1;
            if task.rest_every_objects > 0 && object.is_multiple_of(task.rest_every_objects) {
                plan.rest(rng.range(1.5, 3.0));
            } else {
                let d = rng.range(0.3, 1.0);
                plan.hold(d * slow); // a pause, hand on the instrument
            }
        }
        plan.finish(rng, task);
        Self::from_builder(plan, rng, geometry, task)
    }

    /// A bimanual peg transfer by two instruments through two ports `pivot_spacing_m`
    /// apart along world x (left instrument's pivot at −x/2, right's at +x/2): for each
    /// object one hand lifts it from its side's pegs, both meet over the middle of the
    /// board for the hand-over, and the other hand places it on its side (left to right
    /// for six objects, then back). Both plans have the same phases and length; each is in
    /// its own instrument's frame (origin at its pivot). Returns `[left, right]`.
    pub fn bimanual_peg_transfer(
        rng: &mut Rng,
        geometry: [InstrumentGeometry; 2],
        task: &TaskSettings,
        pivot_spacing_m: f64,
    ) -> [Self; 2] {
        let task = &task.sanitized();
        let pivots = [
            DVec3::new(-pivot_spacing_m / 2.0, 0.0, 0.0),
            DVec3::new(pivot_spacing_m / 2.0, 0.0, 0.0),
        ];
        let to_local = |hand: usize, world: DVec3| world - pivots[hand];
        let homes = [0, 1].map(|hand| TipPose {
            tip_m: to_local(hand, BOARD_CENTRE_M + DVec3::new(0.0, -0.02, 0.05)),
            roll_rad: 0.0,
        });
        let mut plans = homes.map(PlanBuilder::new);
        for plan in &mut plans {
            plan.start(rng, task);
        }
        sync(&mut plans);
        let task_start_s = plans[0].t_s;
        let mut object = 0u32;
        while plans[0].t_s - task_start_s < task.task_s || object == 0 {
            // giver: lifts the object; taker: places it.
            let (giver, taker) = if (object / 6).is_multiple_of(2) {
                (0, 1)
            } else {
                (1, 0)
            };
            let side = |hand: usize| if hand == 0 { -1.0 } else { 1.0 };
            let row = f64::from(object % 3) - 1.0;
            let peg = |hand: usize, rng: &mut Rng| {
                BOARD_CENTRE_M
                    + DVec3::new(
                        side(hand) * PEG_FIELD_X_M + rng.range(-0.004, 0.004),
                        row * PEG_ROW_M + rng.range(-0.004, 0.004),
                        0.0,
                    )
            };
            let (pick_w, place_w) = (peg(giver, rng), peg(taker, rng));
            let above = DVec3::new(0.0, 0.0, rng.range(0.02, 0.035));
            let handover_w = BOARD_CENTRE_M + DVec3::new(0.0, rng.range(-0.01, 0.01), 0.05);
            // Hand-over points 1 cm either side of the middle.
            let meet =
                |hand: usize| to_local(hand, handover_w + DVec3::new(side(hand) * 0.01, 0.0, 0.0));
            {
                let g = &mut plans[giver];
                let roll = g.at.roll_rad;
                g.move_to(to_local(giver, pick_w + above), roll, rng.range(0.8, 1.4));
                g.move_to(to_local(giver, pick_w), roll, rng.range(0.4, 0.7));
                g.hold(rng.range(0.3, 0.8));
                g.move_to(to_local(giver, pick_w + above), roll, rng.range(0.4, 0.7));
                let r = (roll + rng.range(-0.4, 0.4)).clamp(-0.8, 0.8);
                g.move_to(meet(giver), r, rng.range(0.9, 1.3));
            }
            // The taker arrives at the meeting point with the giver.
            let arrive_s = plans[giver].t_s;
            let reach_s = rng.range(0.9, 1.3);
            {
                let t = &mut plans[taker];
                if t.t_s < arrive_s - reach_s {
                    let wait = arrive_s - reach_s - t.t_s;
                    t.hold(wait);
                }
                let r = (t.at.roll_rad + rng.range(-0.4, 0.4)).clamp(-0.8, 0.8);
                let dur = (arrive_s - t.t_s).max(0.5);
                t.move_to(meet(taker), r, dur);
            }
            sync(&mut plans);
            let grasp_s = rng.range(0.4, 0.8);
            for plan in &mut plans {
                plan.hold(grasp_s); // the hand-over
            }
            {
                let g = &mut plans[giver];
                let back = g.home;
                let roll = g.at.roll_rad;
                g.move_to(back.tip_m, roll, rng.range(0.8, 1.2));
            }
            {
                let t = &mut plans[taker];
                let roll = t.at.roll_rad;
                t.move_to(to_local(taker, place_w + above), roll, rng.range(0.9, 1.4));
                t.move_to(to_local(taker, place_w), roll, rng.range(0.4, 0.7));
                t.hold(rng.range(0.3, 0.8));
                t.move_to(to_local(taker, place_w + above), roll, rng.range(0.4, 0.7));
            }
            object += 1;
            if task.rest_every_objects > 0 && object.is_multiple_of(task.rest_every_objects) {
                sync(&mut plans);
                let rest_s = rng.range(1.5, 3.0);
                for plan in &mut plans {
                    plan.rest(rest_s);
                }
            }
        }
        sync(&mut plans);
        for plan in &mut plans {
            plan.finish(rng, task);
        }
        sync(&mut plans);
        let [left, right] = plans;
        [
            Self::from_builder(left, rng, geometry[0], task),
            Self::from_builder(right, rng, geometry[1], task),
        ]
    }

    fn from_builder(
        plan: PlanBuilder,
        rng: &mut Rng,
        geometry: InstrumentGeometry,
        task: &TaskSettings,
    ) -> Self {
        let segments = plan.segments;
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
            duration_s: plan.t_s,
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

    /// Whether the instrument is truly still at `t_s` (a rest: no tremor, no motion).
    pub fn is_still_at(&self, t_s: f64) -> bool {
        self.activity_at(t_s) == Activity::Rest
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

/// Two unit vectors ⟂ `u` and each other: horizontal, then `u ×` it.
fn lateral_axes(u: DVec3) -> (DVec3, DVec3) {
    let e1 = DVec3::Z.cross(u).normalize();
    (e1, u.cross(e1))
}

impl Path {
    fn at(&self, t_s: f64, duration_s: f64) -> TipPose {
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

struct PlanBuilder {
    segments: Vec<Segment>,
    t_s: f64,
    at: TipPose,
    home: TipPose,
}

/// Makes every plan wait (holding) until the latest one is done.
fn sync(plans: &mut [PlanBuilder]) {
    let end = plans
        .iter()
        .map(|p| p.t_s)
        .fold(f64::NEG_INFINITY, f64::max);
    for plan in plans {
        if end - plan.t_s > 1e-9 {
            plan.hold(end - plan.t_s);
        }
    }
}

impl PlanBuilder {
    fn new(home: TipPose) -> Self {
        Self {
            segments: Vec::new(),
            t_s: 0.0,
            at: home,
            home,
        }
    }

    fn push(&mut self, path: Path, duration_s: f64, activity: Activity, to: TipPose) {
        if duration_s <= 0.0 {
            return;
        }
        self.segments.push(Segment {
            start_s: self.t_s,
            duration_s,
            path,
            activity,
        });
        self.t_s += duration_s;
        self.at = to;
    }

    fn move_to(&mut self, tip_m: DVec3, roll_rad: f64, duration_s: f64) {
        let to = TipPose { tip_m, roll_rad };
        let path = Path::Line { from: self.at, to };
        self.push(path, duration_s, Activity::Move, to);
    }

    /// A move between targets as `skill` executes it: [`Skill::slowness`] times longer,
    /// perhaps in chained sub-movements that miss to the side and correct, perhaps with a
    /// hesitation midway. With [`Skill::AS_PLANNED`] exactly `move_to` (no random draws).
    fn reach(
        &mut self,
        rng: &mut Rng,
        skill: &Skill,
        tip_m: DVec3,
        roll_rad: f64,
        duration_s: f64,
    ) {
        let duration_s = duration_s * skill.slowness;
        let from = self.at;
        let d = tip_m - from.tip_m;
        let len = d.length();
        let draw = |p: f64, rng: &mut Rng| p > 0.0 && rng.uniform() < p;
        let mut duration_s = duration_s;
        if len > 0.005 && draw(skill.hesitation_p, rng) {
            let k = rng.range(0.3, 0.7);
            let roll = from.roll_rad + (roll_rad - from.roll_rad) * k;
            self.move_to(from.tip_m + k * d, roll, duration_s * k.max(0.4));
            let pause = rng.range(0.3, skill.hesitation_s.max(0.3));
            self.hold(pause);
            duration_s *= (1.0 - k).max(0.4);
        }
        let start = self.at;
        let d = tip_m - start.tip_m;
        let len = d.length();
        if len > 0.005 && draw(skill.submovement_p, rng) {
            let k = rng.range(0.55, 0.85);
            let side = {
                let r = DVec3::new(rng.normal(), rng.normal(), rng.normal());
                (r - r.dot(d) / (len * len) * d).normalize_or_zero()
            };
            let miss = side * skill.miss_fraction * len * rng.range(0.5, 1.0);
            let roll = start.roll_rad + (roll_rad - start.roll_rad) * k;
            self.move_to(start.tip_m + k * d + miss, roll, duration_s * k);
            if rng.uniform() < 0.5 {
                // A second, smaller miss before the target.
                let off = side.cross(d / len).normalize_or_zero() * 0.3 * miss.length();
                self.move_to(tip_m + off, roll_rad, duration_s * 0.35 + 0.1);
            }
            self.move_to(tip_m, roll_rad, duration_s * (1.0 - k) * 1.3 + 0.15);
            return;
        }
        self.move_to(tip_m, roll_rad, duration_s);
    }

    /// A descent onto a peg: perhaps to a misjudged depth first (too shallow or too deep),
    /// then corrected along the shaft. With [`Skill::AS_PLANNED`] exactly `move_to`.
    fn descend(
        &mut self,
        rng: &mut Rng,
        skill: &Skill,
        tip_m: DVec3,
        roll_rad: f64,
        duration_s: f64,
    ) {
        let duration_s = duration_s * skill.slowness;
        if skill.depth_correction_p > 0.0 && rng.uniform() < skill.depth_correction_p {
            let u = tip_m.normalize_or_zero();
            let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
            let error_m = sign * skill.depth_error_m * rng.range(0.4, 1.0);
            self.move_to(tip_m + error_m * u, roll_rad, duration_s);
            let pause = rng.range(0.1, 0.4);
            self.hold(pause * skill.slowness);
            let fix = rng.range(0.3, 0.6);
            self.move_to(tip_m, roll_rad, fix * skill.slowness);
            return;
        }
        self.move_to(tip_m, roll_rad, duration_s);
    }

    /// One visit to the peg at `peg_m`: reach `above` it (in `reach_s`, a range of
    /// seconds), descend onto it, hold there (a grasp or a release), and lift back above it;
    /// a slower hand (`slow` > 1) holds and lifts for longer.
    fn visit_peg(
        &mut self,
        rng: &mut Rng,
        skill: &Skill,
        (peg_m, above): (DVec3, DVec3),
        roll_rad: f64,
        reach_s: (f64, f64),
        slow: f64,
    ) {
        let d = rng.range(reach_s.0, reach_s.1);
        self.reach(rng, skill, peg_m + above, roll_rad, d);
        let d = rng.range(0.4, 0.7);
        self.descend(rng, skill, peg_m, roll_rad, d);
        let d = rng.range(0.3, 0.8);
        self.hold(d * slow);
        let d = rng.range(0.4, 0.7);
        self.move_to(peg_m + above, roll_rad, d * slow);
    }

    fn hold(&mut self, duration_s: f64) {
        let at = self.at;
        self.push(
            Path::Line { from: at, to: at },
            duration_s,
            Activity::Hold,
            at,
        );
    }

    fn rest(&mut self, duration_s: f64) {
        let at = self.at;
        self.push(
            Path::Line { from: at, to: at },
            duration_s,
            Activity::Rest,
            at,
        );
    }

    /// Initial rest, calibration sweep, rest.
    fn start(&mut self, rng: &mut Rng, task: &TaskSettings) {
        self.rest(task.initial_rest_s);
        if task.calibration_s > 0.0 {
            let centre = self.at;
            // ~0.5 Hz, 10-16° swings: the sensor travels several centimetres.
            let path = Path::Pivot {
                centre,
                amp_a_rad: rng.range(10.0, 16.0).to_radians(),
                amp_b_rad: rng.range(8.0, 14.0).to_radians(),
                freq_hz: rng.range(0.4, 0.6),
                ramp_s: (task.calibration_s / 4.0).min(1.0),
            };
            self.push(path, task.calibration_s, Activity::Calibration, centre);
            self.rest(task.post_calibration_rest_s);
        }
    }

    /// Home and a final rest.
    fn finish(&mut self, rng: &mut Rng, task: &TaskSettings) {
        let home = self.home;
        self.move_to(home.tip_m, home.roll_rad, rng.range(1.0, 1.5));
        self.hold(0.5);
        self.rest(task.initial_rest_s.max(1.0));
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
        assert!(plan.duration_s() > 40.0 && plan.duration_s() < 100.0);
        for i in 0..500 {
            let t = i as f64 * 0.1;
            let pose = plan.pose_at(t);
            let q = plan.world_from_sensor(&pose);
            let shaft = q * DVec3::X;
            let sensor = plan.sensor_position_m(&pose);
            // Tip, pivot (origin) and sensor are collinear along the shaft.
            assert!(shaft.cross(pose.tip_m).length() < 1e-9);
            assert!(shaft.cross(sensor).length() < 1e-9);
            assert!(((pose.tip_m - sensor).length() - 0.40).abs() < 1e-9);
            assert!(pose.tip_m.z < -0.05, "tip stays inside the box");
        }
        let (a, b) = (plan.pose_at(0.0), plan.pose_at(plan.duration_s() - 1e-9));
        assert!((a.tip_m - b.tip_m).length() < 1e-9);
        assert!(plan.is_still_at(1.0));
        assert_eq!(plan.activity_at(5.0), Activity::Calibration);
    }

    #[test]
    fn holds_tremble_rests_do_not_and_the_task_lasts_as_asked() {
        let task = TaskSettings {
            task_s: 300.0,
            ..TaskSettings::default()
        };
        let plan =
            MotionPlan::peg_transfer_task(&mut Rng::new(4), InstrumentGeometry::default(), &task);
        assert!(plan.duration_s() > 300.0 && plan.duration_s() < 330.0);
        let (mut hold_motion, mut rest_motion, mut holds, mut rests) = (0.0f64, 0.0f64, 0, 0);
        let mut depth_range = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..30_000 {
            let t = i as f64 * 0.01;
            let d = (plan.pose_at(t + 0.01).tip_m - plan.pose_at(t).tip_m).length();
            let depth = plan.pose_at(t).tip_m.length();
            depth_range = (depth_range.0.min(depth), depth_range.1.max(depth));
            match plan.activity_at(t) {
                Activity::Hold if plan.activity_at(t + 0.01) == Activity::Hold => {
                    hold_motion = hold_motion.max(d);
                    holds += 1;
                }
                Activity::Rest if plan.activity_at(t + 0.01) == Activity::Rest => {
                    rest_motion = rest_motion.max(d);
                    rests += 1;
                }
                _ => {}
            }
        }
        assert!(holds > 1000 && rests > 1000, "{holds} {rests}");
        assert!(rest_motion < 1e-12, "{rest_motion}");
        assert!(hold_motion > 1e-7 && hold_motion < 1e-4, "{hold_motion}");
        // Several centimetres of insertion-depth change.
        assert!(depth_range.1 - depth_range.0 > 0.04, "{depth_range:?}");
    }

    #[test]
    fn bimanual_plans_meet_over_the_middle() {
        let task = TaskSettings::default();
        let geometry = [InstrumentGeometry::default(); 2];
        let [left, right] =
            MotionPlan::bimanual_peg_transfer(&mut Rng::new(5), geometry, &task, 0.1);
        assert!((left.duration_s() - right.duration_s()).abs() < 1e-9);
        let pivots = [DVec3::new(-0.05, 0.0, 0.0), DVec3::new(0.05, 0.0, 0.0)];
        let mut closest = f64::INFINITY;
        for i in 0..(left.duration_s() * 100.0) as usize {
            let t = i as f64 * 0.01;
            let l = pivots[0] + left.pose_at(t).tip_m;
            let r = pivots[1] + right.pose_at(t).tip_m;
            closest = closest.min((l - r).length());
            assert!(l.z < -0.05 && r.z < -0.05);
        }
        assert!(closest < 0.025, "tips meet for the hand-over: {closest}");
    }
}
