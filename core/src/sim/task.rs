//! What the simulated trainee is asked to do and how they do it: the task's phases and
//! length ([`TaskSettings`]), the trainee's skill ([`Skill`], [`Cohort`]), and the named
//! stress cases of the accuracy benches ([`TaskSettings::stress_cases`]).

use super::rng::Rng;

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
    /// hesitations or corrections). Both hands of a two-instrument task move with it.
    pub skill: Skill,
    /// If > 0, every move is made at least this fast: a move whose planned minimum-jerk
    /// profile peaks below this tip speed is shortened until it peaks at it
    /// (`T = 1.875·L / v`, the peak of the minimum-jerk velocity profile; never shorter than
    /// [`FASTEST_MOVE_S`], nor than its turn allows at [`FASTEST_TURN_RAD_S`]), m/s;
    /// 0: the planned timings (the default). The fastest moves a
    /// trainee makes (see [`FAST_TRAINEE_PEAK_TIP_SPEED_M_S`]).
    pub peak_tip_speed_m_s: f64,
    /// If > 0, the pause after each object that does not end in a rest is a hold of this
    /// long, hand on the instrument (tremor and sway, never still), seconds; 0: the planned
    /// pauses of 0.3-1 s (the default). In a two-instrument task both hands hold.
    pub long_hold_s: f64,
}

/// Shortest move [`TaskSettings::peak_tip_speed_m_s`] makes, seconds (a hand does not
/// reverse faster than ~5 Hz; a shorter move is a roll or depth nudge, not a reach).
pub const FASTEST_MOVE_S: f64 = 0.15;

/// Fastest turn of the instrument [`TaskSettings::peak_tip_speed_m_s`] makes, peak
/// angular rate of the sensor, rad/s (250 °/s): a move is shortened no further than its
/// turn allows at this rate, so the fast case stresses speed and not the gyros' range
/// (±300 °/s on the seed's analog board, ±500 °/s on the MPU-6050 as configured; the
/// planned task peaks at ~190 °/s). Sideways moves close in front of the pivot turn the
/// sensor most (the model keeps its y axis horizontal, so the shaft also turns about
/// itself there) and are the ones this slows; in `fastest_moves` the tip still peaks at
/// 0.50 m/s overall and 0.45-0.49 m/s in sideways moves, the sensor at 255 °/s and
/// 12.8 m/s² (seeds 3 and 4).
pub const FASTEST_TURN_RAD_S: f64 = 250.0 * std::f64::consts::PI / 180.0;

/// Peak tip speed of the stress case of the fastest moves, m/s: 2.5× the 0.2 m/s that
/// `metrics` counts as an extreme-speed event and ~20× the mean tip speeds trainees reach
/// in box-trainer tasks (1.9-2.6 cm/s for a resident's right hand tying a knot:
/// Hagelsteen, Sevonius, Bergenfelz & Ekelund, "Simball Box for laparoscopic training with
/// advanced 4D motion analysis of skills", Surg. Innov., 2016). Instrument-tracking
/// studies count tip-speed peaks up to ≥ 100 cm/s as a feature (Oquendo et al.,
/// "Automatically rating trainee skill at a pediatric laparoscopic suturing task", Surg.
/// Endosc. 32(4), 2018, table 2); 0.5 m/s is a 9 cm transfer in 0.34 s. No study at
/// hand gave the peak speed of a fast trainee's moves as a number: this is an assumed
/// upper end, not a measured one.
pub const FAST_TRAINEE_PEAK_TIP_SPEED_M_S: f64 = 0.5;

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
            peak_tip_speed_m_s: 0.0,
            long_hold_s: 0.0,
        }
    }
}

/// Longest task simulated, seconds (4 hours): longer asks are cut to it.
pub const MAX_TASK_S: f64 = 4.0 * 3600.0;

impl TaskSettings {
    /// The default task, `task_s` seconds long.
    pub fn lasting(task_s: f64) -> Self {
        Self {
            task_s,
            ..Self::default()
        }
    }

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
            peak_tip_speed_m_s: if self.peak_tip_speed_m_s.is_finite() {
                self.peak_tip_speed_m_s.clamp(0.0, 5.0)
            } else {
                0.0
            },
            long_hold_s: time(self.long_hold_s, 600.0),
        }
    }

    /// The named variants of the default task that the accuracy benches run beside it,
    /// each stressing one thing a trainee does that the default task does little of
    /// (long moves without a rest, the fastest moves, long holds, long sessions).
    /// One instrument or two: each is a task, not a sensor.
    ///
    /// - `no_rests_10min`: ten minutes of the peg transfer without the instrument ever left
    ///   still (only the initial and final rests): no zero-velocity update for minutes, so
    ///   gyro-bias and heading drift and the depth's random walk go unchecked.
    /// - `fastest_moves`: five minutes in which every move peaks at
    ///   [`FAST_TRAINEE_PEAK_TIP_SPEED_M_S`] (or lasts [`FASTEST_MOVE_S`]): the largest
    ///   accelerations, angular rates and jerks, a filter's lag and the smoother's model of
    ///   smooth motion.
    /// - `long_holds`: five minutes with a 20 s hold after every object and no rests: tens
    ///   of seconds of hand-held stillness with tremor and sway, which a rest detector must
    ///   not take for a rest, and drift while nothing moves.
    /// - `session_30min`, `session_60min`: a whole training session of 30 and 60 minutes
    ///   with the default rests: slow drift and bias walk over an hour, the 16-bit sample
    ///   sequence wrapping every 65.5 s at 1 kHz (the 32-bit µs clock wraps only after
    ///   71.6 min), and the memory and time of whole-recording processing.
    pub fn stress_cases() -> Vec<(&'static str, TaskSettings)> {
        let base = TaskSettings::default();
        vec![
            (
                "no_rests_10min",
                TaskSettings {
                    task_s: 600.0,
                    rest_every_objects: 0,
                    ..base
                },
            ),
            (
                "fastest_moves",
                TaskSettings {
                    task_s: 300.0,
                    peak_tip_speed_m_s: FAST_TRAINEE_PEAK_TIP_SPEED_M_S,
                    ..base
                },
            ),
            (
                "long_holds",
                TaskSettings {
                    task_s: 300.0,
                    rest_every_objects: 0,
                    long_hold_s: 20.0,
                    ..base
                },
            ),
            (
                "session_30min",
                TaskSettings {
                    task_s: 1800.0,
                    ..base
                },
            ),
            (
                "session_60min",
                TaskSettings {
                    task_s: 3600.0,
                    ..base
                },
            ),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Activity, InstrumentGeometry, MotionPlan};

    fn plan(seed: u64, task: &TaskSettings) -> MotionPlan {
        MotionPlan::peg_transfer_task(&mut Rng::new(seed), InstrumentGeometry::default(), task)
    }

    fn stress(name: &str) -> TaskSettings {
        TaskSettings::stress_cases()
            .into_iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("no stress case {name}"))
            .1
    }

    /// `(longest span, count of spans ≥ min_s)` of consecutive `activity`, 10 ms steps.
    fn spans(plan: &MotionPlan, activity: Activity, min_s: f64) -> (f64, usize) {
        let (mut longest, mut count, mut run) = (0.0f64, 0, 0.0);
        for k in 0..=(plan.duration_s() * 100.0) as usize {
            if plan.activity_at(k as f64 * 0.01) == activity {
                run += 0.01;
            } else {
                count += usize::from(run >= min_s);
                longest = longest.max(run);
                run = 0.0;
            }
        }
        (longest.max(run), count)
    }

    /// Peak planned tip speed (no tremor) over the whole plan, 1 ms differences, m/s.
    fn peak_speed_m_s(plan: &MotionPlan) -> f64 {
        (0..(plan.duration_s() * 1000.0) as usize)
            .map(|k| {
                let t = k as f64 * 1e-3;
                (plan.planned_pose_at(t + 1e-3).tip_m - plan.planned_pose_at(t).tip_m).length()
                    / 1e-3
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn stress_cases_are_named_once_and_valid() {
        let cases = TaskSettings::stress_cases();
        assert_eq!(cases.len(), 5);
        for (i, (name, task)) in cases.iter().enumerate() {
            assert!(cases[..i].iter().all(|(n, _)| n != name), "{name} twice");
            // Nothing the case asks for is cut (the skill's unused hesitation length is).
            let sanitized = TaskSettings {
                skill: task.skill,
                ..task.sanitized()
            };
            assert_eq!(sanitized, *task, "{name}");
        }
    }

    #[test]
    fn no_rests_for_ten_minutes() {
        for seed in [1, 2] {
            let p = plan(seed, &stress("no_rests_10min"));
            // Between the rest after the calibration and the final one, none.
            let mut last_rest_s = 0.0f64;
            let mut longest_without_s = 0.0f64;
            for k in 0..(p.duration_s() * 100.0) as usize {
                let t = k as f64 * 0.01;
                if p.is_still_at(t) {
                    longest_without_s = longest_without_s.max(t - last_rest_s);
                    last_rest_s = t;
                }
            }
            assert!(longest_without_s > 600.0, "{longest_without_s}");
        }
    }

    #[test]
    fn fastest_moves_peak_at_the_fast_trainees_speed() {
        for seed in [3, 4] {
            let fast = peak_speed_m_s(&plan(seed, &stress("fastest_moves")));
            let usual = peak_speed_m_s(&plan(
                seed,
                &TaskSettings {
                    task_s: 300.0,
                    ..TaskSettings::default()
                },
            ));
            assert!(
                (fast / FAST_TRAINEE_PEAK_TIP_SPEED_M_S - 1.0).abs() < 0.02,
                "peak {fast} m/s"
            );
            // The planned task's fastest moves (the hand-overs) peak at ~0.22 m/s.
            assert!(
                fast > 2.0 * usual,
                "fast {fast} m/s, as planned {usual} m/s"
            );
        }
    }

    #[test]
    fn long_holds_last_tens_of_seconds_and_tremble() {
        let task = stress("long_holds");
        let p = plan(5, &task);
        let (longest, count) = spans(&p, Activity::Hold, task.long_hold_s - 0.02);
        assert!(
            longest >= task.long_hold_s - 0.02 && count >= 8,
            "{longest} s, {count}"
        );
        // Held by hand, not left alone: the tip moves all through a long hold.
        let t0 = (0..(p.duration_s() * 100.0) as usize)
            .map(|k| k as f64 * 0.01)
            .find(|&t| (0..1000).all(|j| p.activity_at(t + j as f64 * 0.01) == Activity::Hold))
            .expect("a hold of 10 s");
        let moved = (0..1000)
            .map(|j| {
                let t = t0 + j as f64 * 0.01;
                (p.pose_at(t + 0.01).tip_m - p.pose_at(t).tip_m).length()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(moved > 0.0, "still during a hold");
    }

    #[test]
    fn sessions_last_half_an_hour_and_an_hour() {
        for (name, minutes) in [("session_30min", 30.0), ("session_60min", 60.0)] {
            let d = plan(6, &stress(name)).duration_s();
            assert!(
                d > minutes * 60.0 && d < minutes * 60.0 + 60.0,
                "{name}: {d} s"
            );
        }
    }
}
