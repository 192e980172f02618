//! Episodes: what trainees do besides the planned motion, as overlays on it.
//!
//! A [`MotionPlan`] keeps the shaft through one fixed port for the whole task. Real
//! sessions are not that tidy: the instrument comes out of its port and goes back in (to
//! the same port, or to the other one when the hands swap instruments), the box trainer
//! gets bumped and the ports move with it, the IMU turns on the handle, and the tip knocks
//! into a peg hard enough to saturate the accelerometer. Each [`Episode`] models one of
//! these; [`Overlay::at`] sums those of a device at an instant into what the simulator
//! applies to the plan's pose:
//!
//! - a translation of the instrument's reference point (its pivot: the port it is in, or
//!   while out of every port the point of the shaft that becomes the port it goes into);
//! - a pull-back along the shaft (the withdrawal, the knock), which makes the signed depth
//!   `plan depth − pull-back`;
//! - a turn of the sensor's frame against the instrument (the slip).
//!
//! With `u` the plan's shaft direction, `s` the signed depth and `P` the shifted pivot, the
//! tip is at `P + s·u` and the sensor at `P − (sensor_to_tip − s)·u`, so the shaft line
//! always passes through `P`. Every overlay is smooth (minimum-jerk ramps, a C² bump for
//! the wander, a smooth onset of the knock), so the simulator's numerical derivatives give
//! the specific force and the angular rate they cause.

use glam::{DQuat, DVec3};

use super::motion::{minimum_jerk, MotionPlan};
use super::rng::Rng;
use crate::STANDARD_GRAVITY_M_S2;

/// Highest knock frequency, Hz: the truth's central differences (step 1e-4 s) are within
/// 0.3 % of the analytic acceleration there.
pub const MAX_KNOCK_FREQ_HZ: f64 = 300.0;

/// A knock's displacement is taken as zero this many decay times after its start
/// (e^−40 ≈ 4e-18 of its amplitude).
const KNOCK_SPAN_DECAYS: f64 = 40.0;

/// Shortest ramp, seconds (a zero duration is read as this, so no ramp divides by zero).
const MIN_RAMP_S: f64 = 1e-3;

/// The peak acceleration of [`Episode::trainee_set`]'s knocks, m/s²: 10 g, about twice
/// what either simulated board can read before it clips (the MPU-6050's registers
/// saturate at ±4 g at its ±4 g range; the analog board's ADC at 0 and 3.3 V, ≈ ±5 g
/// about the ADXL335's 1.65 V zero at 0.33 V/g on x and y, +4.5/−5.5 g on z).
pub const TRAINEE_KNOCK_PEAK_M_S2: f64 = 10.0 * STANDARD_GRAVITY_M_S2;

/// One thing a trainee does that the planned motion does not, from `start_s` (seconds from
/// the start of the simulation). Several may be given; they add up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Episode {
    /// The trainee pulls the instrument out of its port (to change instruments, to clean
    /// the tip, or to hand it to the other hand) and puts it back in, the same port or
    /// another. Pulled back along the shaft over `pull_s` (minimum jerk) until the tip is
    /// `clearance_m` behind the pivot; moved freely for `out_s` by a world translation that
    /// ends at `port_shift_m` (zero: back into the same port; the other port's offset:
    /// reinserted there) with a wander of `wander_m` at its peak half-way; pushed back in
    /// over `pull_s`. From then on the instrument pivots about pivot + `port_shift_m`. The
    /// planned motion goes on underneath (the hand keeps moving while out).
    Withdrawal {
        /// When the pull starts, seconds.
        start_s: f64,
        /// Duration of the pull out, and of the push back in, seconds.
        pull_s: f64,
        /// How far behind the pivot the tip ends up, metres.
        clearance_m: f64,
        /// Time out of the port, seconds.
        out_s: f64,
        /// Where the instrument goes back in, relative to the port it left, metres.
        port_shift_m: DVec3,
        /// Peak deviation from the straight way there while out, metres.
        wander_m: DVec3,
    },
    /// The trainee (or the desk) bumps the box trainer: the port, and the instrument in it,
    /// moves by `shift_m` over `duration_s` (minimum jerk) and stays there.
    PortBump {
        /// When the bump starts, seconds.
        start_s: f64,
        /// How long the port takes to move, seconds.
        duration_s: f64,
        /// How far it moves, world frame, metres.
        shift_m: DVec3,
    },
    /// The IMU's mount slips on the handle (a strap or clip turned by the grip): the
    /// sensor's frame turns against the instrument by the rotation vector `rotation_rad`
    /// (sensor frame, radians; 5-10° is typical) over `duration_s` (minimum jerk), and stays
    /// turned. The sensor stays where it was; the shaft's direction in its frame changes.
    Slip {
        /// When the slip starts, seconds.
        start_s: f64,
        /// How long it takes, seconds.
        duration_s: f64,
        /// The turn, a rotation vector in the sensor's frame, radians.
        rotation_rad: DVec3,
    },
    /// The tip knocks into a peg or the board: the whole instrument rings along its shaft,
    /// moved back by `amplitude_m·sin(2πf·τ)·e^(−τ/decay_s)` (τ from `start_s`; positive:
    /// towards the handle), its onset smoothed by a minimum-jerk ramp over the first
    /// period (so the displacement starts with zero velocity and acceleration). Sized so
    /// the peak acceleration exceeds the accelerometer's range ([`Episode::knock`]), the
    /// samples clip. `freq_hz` is read as at most [`MAX_KNOCK_FREQ_HZ`].
    Knock {
        /// When the tip hits, seconds.
        start_s: f64,
        /// Amplitude of the ringing along the shaft, metres.
        amplitude_m: f64,
        /// Its frequency, Hz.
        freq_hz: f64,
        /// Its decay time, seconds.
        decay_s: f64,
    },
}

impl Episode {
    /// When it starts, seconds.
    pub fn start_s(&self) -> f64 {
        match *self {
            Episode::Withdrawal { start_s, .. }
            | Episode::PortBump { start_s, .. }
            | Episode::Slip { start_s, .. }
            | Episode::Knock { start_s, .. } => start_s,
        }
    }

    /// When it stops moving anything, seconds (what it changed stays changed).
    pub fn end_s(&self) -> f64 {
        match *self {
            Episode::Withdrawal {
                start_s,
                pull_s,
                out_s,
                ..
            } => start_s + 2.0 * ramp_s(pull_s) + out_s.max(0.0),
            Episode::PortBump {
                start_s,
                duration_s,
                ..
            }
            | Episode::Slip {
                start_s,
                duration_s,
                ..
            } => start_s + ramp_s(duration_s),
            Episode::Knock {
                start_s, decay_s, ..
            } => start_s + KNOCK_SPAN_DECAYS * decay_s.max(0.0),
        }
    }

    /// Whether every field is finite and every duration non-negative (the simulator leaves
    /// out an episode that is not).
    pub fn is_valid(&self) -> bool {
        let fine = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
        match *self {
            Episode::Withdrawal {
                start_s,
                pull_s,
                clearance_m,
                out_s,
                port_shift_m,
                wander_m,
            } => {
                fine(&[start_s, pull_s, clearance_m, out_s])
                    && port_shift_m.is_finite()
                    && wander_m.is_finite()
                    && pull_s >= 0.0
                    && out_s >= 0.0
            }
            Episode::PortBump {
                start_s,
                duration_s,
                shift_m,
            } => fine(&[start_s, duration_s]) && shift_m.is_finite() && duration_s >= 0.0,
            Episode::Slip {
                start_s,
                duration_s,
                rotation_rad,
            } => fine(&[start_s, duration_s]) && rotation_rad.is_finite() && duration_s >= 0.0,
            Episode::Knock {
                start_s,
                amplitude_m,
                freq_hz,
                decay_s,
            } => fine(&[start_s, amplitude_m, freq_hz, decay_s]) && freq_hz > 0.0 && decay_s > 0.0,
        }
    }

    /// A knock whose acceleration along the shaft peaks at `peak_m_s2` (its amplitude
    /// solved for, the smoothed onset included), ringing at `freq_hz` (at most
    /// [`MAX_KNOCK_FREQ_HZ`]) and decaying over `decay_s`.
    pub fn knock(start_s: f64, peak_m_s2: f64, freq_hz: f64, decay_s: f64) -> Episode {
        let freq_hz = freq_hz.clamp(1e-3, MAX_KNOCK_FREQ_HZ);
        let decay_s = decay_s.max(1e-4);
        // The peak of the unit-amplitude ringing's second derivative, on a fine grid (the
        // central difference's step is 1/2000 of a period: exact to ~1e-6).
        let h = 1.0 / (2000.0 * freq_hz);
        let span_s = (10.0 * decay_s).max(2.0 / freq_hz);
        let steps = (span_s / h).ceil() as usize;
        let x = |tau: f64| knock_unit_m(freq_hz, decay_s, tau);
        let peak_per_m = (0..=steps)
            .map(|i| {
                let t = i as f64 * h;
                ((x(t + h) - 2.0 * x(t) + x(t - h)) / (h * h)).abs()
            })
            .fold(0.0, f64::max);
        Episode::Knock {
            start_s,
            amplitude_m: peak_m_s2 / peak_per_m,
            freq_hz,
            decay_s,
        }
    }

    /// A realistic set of episodes for one instrument performing `plan`, drawn from
    /// `seed`: one withdrawal back into the same port (out 2-6 s), one into the other port
    /// (at `other_port_m` from this one, e.g. 0.08-0.12 m along world x: the hand swap),
    /// a bump of the box by 3-8 mm, a slip of the IMU by 4-10°, and two knocks at
    /// [`TRAINEE_KNOCK_PEAK_M_S2`] (30-45 Hz, 50-80 ms decay: a lightly damped ringing of the
    /// long shaft, several cycles above the accelerometer's range), in a random order. All lie
    /// in the task: none starts in the first 30 s (where the tracker calibrates) or before
    /// the plan's calibration has ended, none overlaps a rest of the plan, each starts at
    /// least 20 s after the last one ended, and the last ends at least 10 s before the
    /// plan does. A task too short for all six gets those that fit, in the drawn order.
    /// Sorted by start.
    pub fn trainee_set(seed: u64, plan: &MotionPlan, other_port_m: DVec3) -> Vec<Episode> {
        let mut rng = Rng::new(seed ^ 0xE915_0DE5_0000_0003);
        let deg = std::f64::consts::PI / 180.0;
        let mut drawn: Vec<Episode> = Vec::with_capacity(6);
        let withdrawal = |rng: &mut Rng, out_s: f64, port_shift_m: DVec3| {
            let wander_m = DVec3::new(
                rng.range(-0.03, 0.03),
                rng.range(-0.03, 0.03),
                rng.range(0.01, 0.05),
            );
            Episode::Withdrawal {
                start_s: 0.0,
                pull_s: rng.range(0.6, 1.2),
                clearance_m: rng.range(0.01, 0.03),
                out_s,
                port_shift_m,
                wander_m,
            }
        };
        let out_s = rng.range(2.0, 6.0);
        drawn.push(withdrawal(&mut rng, out_s, DVec3::ZERO));
        let out_s = rng.range(3.0, 8.0);
        drawn.push(withdrawal(&mut rng, out_s, other_port_m));
        let heading = rng.range(0.0, std::f64::consts::TAU);
        let bump_m = rng.range(3e-3, 8e-3);
        drawn.push(Episode::PortBump {
            start_s: 0.0,
            duration_s: rng.range(0.05, 0.2),
            shift_m: bump_m * DVec3::new(heading.cos(), heading.sin(), 0.0),
        });
        let axis = rng.unit_vector();
        drawn.push(Episode::Slip {
            start_s: 0.0,
            duration_s: rng.range(0.05, 0.3),
            rotation_rad: rng.range(4.0, 10.0) * deg * axis,
        });
        for _ in 0..2 {
            let freq_hz = rng.range(30.0, 45.0);
            let decay_s = rng.range(0.05, 0.08);
            drawn.push(Episode::knock(
                0.0,
                TRAINEE_KNOCK_PEAK_M_S2,
                freq_hz,
                decay_s,
            ));
        }
        // Fisher-Yates.
        for i in (1..drawn.len()).rev() {
            let j = (rng.next_u64() % (i as u64 + 1)) as usize;
            drawn.swap(i, j);
        }

        let duration_s = plan.duration_s();
        let calibrated_s = plan.calibration_end_s();
        let mut earliest_s = 30.0f64.max(calibrated_s + 5.0);
        let mut set = Vec::with_capacity(drawn.len());
        for episode in drawn {
            let mut start_s = earliest_s + rng.range(0.0, 10.0);
            let length_s = episode.end_s() - episode.start_s();
            // Later and later until clear of the rests (every 0.05 s checked, 1 s margin).
            while start_s + length_s + 10.0 <= duration_s
                && !plan.is_clear_of_rests(start_s - 1.0, start_s + length_s + 1.0)
            {
                start_s += 0.5;
            }
            if start_s + length_s + 10.0 > duration_s {
                break;
            }
            let placed = episode.starting_at(start_s);
            earliest_s = placed.end_s() + 20.0;
            set.push(placed);
        }
        set.sort_by(|a, b| a.start_s().total_cmp(&b.start_s()));
        set
    }

    /// The same episode from `start_s`.
    pub fn starting_at(mut self, start_s: f64) -> Episode {
        match &mut self {
            Episode::Withdrawal { start_s: s, .. }
            | Episode::PortBump { start_s: s, .. }
            | Episode::Slip { start_s: s, .. }
            | Episode::Knock { start_s: s, .. } => *s = start_s,
        }
        self
    }
}

/// A ramp's duration as used (at least [`MIN_RAMP_S`]).
fn ramp_s(duration_s: f64) -> f64 {
    duration_s.max(MIN_RAMP_S)
}

/// A C² bump, 0 → 1 → 0 over τ ∈ [0, 1] with zero slope and curvature at both ends:
/// 64·τ³(1 − τ)³.
fn bump(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    let s = t * (1.0 - t);
    64.0 * s * s * s
}

/// The knock's displacement per metre of amplitude, `tau_s` after it (zero before).
fn knock_unit_m(freq_hz: f64, decay_s: f64, tau_s: f64) -> f64 {
    if tau_s <= 0.0 || tau_s >= KNOCK_SPAN_DECAYS * decay_s {
        return 0.0;
    }
    let onset = minimum_jerk(tau_s * freq_hz);
    (std::f64::consts::TAU * freq_hz * tau_s).sin() * (-tau_s / decay_s).exp() * onset
}

/// What the episodes of one device change at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Overlay {
    /// Translation of the instrument's pivot from its original port, world frame, metres.
    pub pivot_shift_m: DVec3,
    /// How far the instrument is moved back along its shaft, metres.
    pub pull_back_m: f64,
    /// The sensor's frame against the instrument's: `v_instrument = this * v_sensor`.
    pub instrument_from_sensor: DQuat,
    /// Whether some episode is moving the instrument or the sensor now.
    pub moving: bool,
}

impl Overlay {
    /// No episode.
    pub const NONE: Overlay = Overlay {
        pivot_shift_m: DVec3::ZERO,
        pull_back_m: 0.0,
        instrument_from_sensor: DQuat::IDENTITY,
        moving: false,
    };

    /// The overlay of `episodes` (sorted by start) at `t_s`, on a plan whose depth is
    /// `plan_depth_m` then.
    pub fn at(episodes: &[Episode], t_s: f64, plan_depth_m: f64) -> Overlay {
        let mut o = Overlay::NONE;
        for episode in episodes {
            if episode.start_s() > t_s {
                break;
            }
            o.moving |= t_s <= episode.end_s();
            match *episode {
                Episode::Withdrawal {
                    start_s,
                    pull_s,
                    clearance_m,
                    out_s,
                    port_shift_m,
                    wander_m,
                } => {
                    let pull_s = ramp_s(pull_s);
                    let out_s = out_s.max(0.0);
                    let pulled_out_s = start_s + pull_s;
                    let pushed_s = pulled_out_s + out_s;
                    let full_m = plan_depth_m + clearance_m;
                    let (out, shift) = if t_s < pulled_out_s {
                        (minimum_jerk((t_s - start_s) / pull_s), DVec3::ZERO)
                    } else if t_s < pushed_s {
                        let tau = (t_s - pulled_out_s) / out_s;
                        (1.0, port_shift_m * minimum_jerk(tau) + wander_m * bump(tau))
                    } else {
                        (1.0 - minimum_jerk((t_s - pushed_s) / pull_s), port_shift_m)
                    };
                    o.pull_back_m += full_m * out;
                    o.pivot_shift_m += shift;
                }
                Episode::PortBump {
                    start_s,
                    duration_s,
                    shift_m,
                } => {
                    o.pivot_shift_m += shift_m * minimum_jerk((t_s - start_s) / ramp_s(duration_s));
                }
                Episode::Slip {
                    start_s,
                    duration_s,
                    rotation_rad,
                } => {
                    let k = minimum_jerk((t_s - start_s) / ramp_s(duration_s));
                    o.instrument_from_sensor *= DQuat::from_scaled_axis(rotation_rad * k);
                }
                Episode::Knock {
                    start_s,
                    amplitude_m,
                    freq_hz,
                    decay_s,
                } => {
                    let f = freq_hz.min(MAX_KNOCK_FREQ_HZ);
                    o.pull_back_m += amplitude_m * knock_unit_m(f, decay_s, t_s - start_s);
                }
            }
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SimConfig, Simulator, TaskSettings};
    use super::*;

    fn long_task() -> SimConfig {
        SimConfig {
            task: TaskSettings {
                task_s: 300.0,
                ..TaskSettings::default()
            },
            ..SimConfig::default()
        }
    }

    #[test]
    fn a_knock_peaks_at_the_asked_acceleration() {
        let k = Episode::knock(10.0, 100.0, 40.0, 0.06);
        let Episode::Knock {
            amplitude_m,
            freq_hz,
            decay_s,
            ..
        } = k
        else {
            unreachable!()
        };
        // About peak / ω² (the decay during the onset makes it larger by tens of percent).
        let w = std::f64::consts::TAU * 40.0;
        let ratio = amplitude_m * w * w / 100.0;
        assert!((1.0..2.0).contains(&ratio), "{amplitude_m} m: {ratio}");
        let h = 1e-5;
        let peak = (0..20_000)
            .map(|i| {
                let t = 10.0 + i as f64 * h;
                let x = |t: f64| Overlay::at(&[k], t, 0.1).pull_back_m;
                ((x(t + h) - 2.0 * x(t) + x(t - h)) / (h * h)).abs()
            })
            .fold(0.0, f64::max);
        assert!((peak - 100.0).abs() < 0.5, "{peak}");
        // Nothing before, nothing long after; its onset is smooth.
        assert_eq!(Overlay::at(&[k], 9.999, 0.1), Overlay::NONE);
        assert_eq!(
            Overlay::at(&[k], 10.0 + 41.0 * decay_s, 0.1).pull_back_m,
            0.0
        );
        let early = Overlay::at(&[k], 10.0 + 1e-4, 0.1).pull_back_m;
        assert!(early.abs() < 1e-4 * amplitude_m * freq_hz, "{early}");
    }

    #[test]
    fn withdrawal_phases() {
        let e = Episode::Withdrawal {
            start_s: 1.0,
            pull_s: 0.5,
            clearance_m: 0.02,
            out_s: 2.0,
            port_shift_m: DVec3::new(0.1, 0.0, 0.0),
            wander_m: DVec3::new(0.0, 0.01, 0.03),
        };
        assert_eq!(e.end_s(), 4.0);
        let depth = 0.12;
        let at = |t: f64| Overlay::at(&[e], t, depth);
        assert_eq!(at(0.9), Overlay::NONE);
        // Out: the tip 2 cm behind the pivot, the pivot on its way with the wander.
        let out = at(2.5);
        assert!((depth - out.pull_back_m + 0.02).abs() < 1e-15);
        assert!((out.pivot_shift_m - DVec3::new(0.05, 0.01, 0.03)).length() < 1e-12);
        // In the new port, pivoting about it, no pull-back, still.
        let after = at(4.5);
        assert_eq!(after.pull_back_m, 0.0);
        assert_eq!(after.pivot_shift_m, DVec3::new(0.1, 0.0, 0.0));
        assert!(!after.moving && at(3.9).moving);
    }

    #[test]
    fn trainee_sets_keep_their_places() {
        let sim = Simulator::new(long_task());
        let plan = sim.plan();
        for seed in 0..8 {
            let set = Episode::trainee_set(seed, plan, DVec3::new(0.1, 0.0, 0.0));
            assert_eq!(set.len(), 6, "seed {seed}: {set:?}");
            assert_eq!(
                set,
                Episode::trainee_set(seed, plan, DVec3::new(0.1, 0.0, 0.0))
            );
            for w in set.windows(2) {
                assert!(w[1].start_s() >= w[0].end_s() + 20.0, "{w:?}");
            }
            let mut kinds = [0usize; 4];
            for e in &set {
                assert!(e.is_valid());
                assert!(e.start_s() >= 30.0 && e.end_s() <= plan.duration_s() - 10.0);
                assert!(plan.is_clear_of_rests(e.start_s(), e.end_s()), "{e:?}");
                kinds[match e {
                    Episode::Withdrawal { .. } => 0,
                    Episode::PortBump { .. } => 1,
                    Episode::Slip { .. } => 2,
                    Episode::Knock { .. } => 3,
                }] += 1;
            }
            assert_eq!(kinds, [2, 1, 1, 2]);
        }
        // A 40 s task (51 s with the rests and the calibration) has room for a knock at
        // most.
        let short = Simulator::new(SimConfig::default());
        assert!(Episode::trainee_set(1, short.plan(), DVec3::X * 0.1).len() <= 1);
    }

    #[test]
    fn slips_compose_in_order_and_stay() {
        let a = Episode::Slip {
            start_s: 1.0,
            duration_s: 0.1,
            rotation_rad: DVec3::new(0.1, 0.0, 0.0),
        };
        let b = Episode::Slip {
            start_s: 2.0,
            duration_s: 0.1,
            rotation_rad: DVec3::new(0.0, 0.1, 0.0),
        };
        let q = Overlay::at(&[a, b], 5.0, 0.1).instrument_from_sensor;
        let expected = DQuat::from_scaled_axis(DVec3::new(0.1, 0.0, 0.0))
            * DQuat::from_scaled_axis(DVec3::new(0.0, 0.1, 0.0));
        assert!(q.angle_between(expected) < 1e-12);
        let half = Overlay::at(&[a], 1.05, 0.1).instrument_from_sensor;
        assert!((half.angle_between(DQuat::IDENTITY) - 0.05).abs() < 1e-12);
    }
}
