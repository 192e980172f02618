//! The hand-held IMU calibration procedure of [`crate::calibration`] (Tedaldi, Pretto and
//! Menegatti, ICRA 2014) played through a simulated device: the sensor lies on a table for
//! an initial still period, then is picked up and held still in poses spread over the
//! sphere, turned between them by hand with minimum-jerk rotations (Flash and Hogan 1985)
//! about the wrist, with hand tremor and slow sway throughout. The device is the one
//! [`super::Simulator::new`] draws for the same config and device index (same sensor
//! errors), so a calibration fitted here applies to that simulator's task.

use glam::{DQuat, DVec3};

use super::rng::Rng;
use super::{draw_imu, minimum_jerk, Imu, SensorErrors, SimConfig, Simulator};
use crate::protocol::{encode, Info, Message, Sample};
use crate::STANDARD_GRAVITY_M_S2;

/// Which orientations the hand visits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseSet {
    /// Evenly over the sphere (a Fibonacci lattice of gravity directions, randomly
    /// rotated), visited nearest first.
    Sphere,
    /// Gravity directions in the plane perpendicular to this sensor-frame axis: every pose
    /// reached by turning about one axis (a poor set, for the tests).
    AboutAxis(DVec3),
}

/// The procedure's timing and the hand's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcedureSettings {
    /// The sensor lies on the table this long first, seconds.
    pub initial_still_s: f64,
    /// Poses after the initial still period.
    pub poses: usize,
    /// Which orientations.
    pub pose_set: PoseSet,
    /// Each pose is held for a time drawn uniformly in this range, seconds.
    pub hold_s: (f64, f64),
    /// Each turn lasts a time drawn uniformly in this range, seconds (longer if needed to
    /// keep the mean rate under `max_mean_turn_rate_rad_s`).
    pub turn_s: (f64, f64),
    /// Fastest mean rate of a turn, rad/s (a minimum-jerk turn peaks at 1.875× it).
    pub max_mean_turn_rate_rad_s: f64,
    /// Physiological tremor (8-12 Hz) of the hand, RMS rotation per axis, radians. With
    /// the lever and the translation below it is ~0.03 m/s² RMS per axis at the sensor,
    /// the order of a steadied hand's (Elble and Koller, "Tremor", 1990, ch. 2: normal
    /// postural tremor 0.01-0.1 m/s²).
    pub tremor_rad: f64,
    /// … RMS translation per axis, metres.
    pub tremor_m: f64,
    /// Slow sway of the hand (0.2-0.6 Hz) during holds and turns, amplitude per axis,
    /// radians (a few degrees: the sensor moves during the poses).
    pub sway_rad: f64,
    /// Sensor position relative to the wrist's centre of rotation, sensor frame, metres.
    pub lever_m: DVec3,
}

impl Default for ProcedureSettings {
    fn default() -> Self {
        Self {
            initial_still_s: 15.0,
            poses: 15,
            pose_set: PoseSet::Sphere,
            hold_s: (2.0, 4.0),
            turn_s: (1.0, 3.0),
            max_mean_turn_rate_rad_s: 80f64.to_radians(),
            tremor_rad: 0.01f64.to_radians(),
            tremor_m: 2e-6,
            sway_rad: 0.05f64.to_radians(),
            lever_m: DVec3::new(-0.04, 0.01, 0.02),
        }
    }
}

/// Ground truth at one instant of the procedure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcedureTruth {
    /// Time since the start, seconds.
    pub t_s: f64,
    /// `v_world = world_from_sensor * v_sensor` (world Z up).
    pub world_from_sensor: DQuat,
    /// True specific force, sensor frame, m/s².
    pub specific_force_m_s2: DVec3,
    /// True angular velocity, sensor frame, rad/s.
    pub gyr_rad_s: DVec3,
    /// Whether the sensor is in a pose (on the table or held), not turning.
    pub holding: bool,
}

/// A sum of sinusoids per axis: smooth, so its derivatives are exact.
#[derive(Debug, Clone, Copy)]
struct Wobble {
    /// (amplitude, angular frequency, phase) × 3 per axis.
    terms: [[(f64, f64, f64); 3]; 3],
}

impl Wobble {
    fn new(rng: &mut Rng, rms: f64, f_hz: (f64, f64)) -> Self {
        // Three equal terms of amplitude a have RMS a·√(3/2).
        let a = rms / 1.5f64.sqrt();
        Self {
            terms: std::array::from_fn(|_| {
                std::array::from_fn(|_| {
                    (
                        a,
                        std::f64::consts::TAU * rng.range(f_hz.0, f_hz.1),
                        rng.range(0.0, std::f64::consts::TAU),
                    )
                })
            }),
        }
    }

    fn at(&self, t_s: f64) -> DVec3 {
        let axis = |k: usize| {
            self.terms[k]
                .iter()
                .map(|(a, w, p)| a * (w * t_s + p).sin())
                .sum::<f64>()
        };
        DVec3::new(axis(0), axis(1), axis(2))
    }
}

/// One segment of the procedure: a hold at `to` or a turn `from → to`.
#[derive(Debug, Clone, Copy)]
struct Segment {
    start_s: f64,
    end_s: f64,
    from: DQuat,
    to: DQuat,
}

/// The procedure played through one simulated device: raw samples and their truth.
#[derive(Debug, Clone)]
pub struct CalibrationProcedure {
    segments: Vec<Segment>,
    holding: Vec<bool>,
    initial_still_s: f64,
    tremor_rot: Wobble,
    tremor_pos: Wobble,
    sway: Wobble,
    lever_m: DVec3,
    imu: Imu,
    noise_rng: Rng,
    info: Info,
    rate_hz: f64,
    analog_shift: u8,
    next_period: u64,
    /// The truth at the start of the next period, if already computed.
    next_truth: Option<(u64, (DVec3, DVec3))>,
}

/// Step of the central differences (as the simulator's truth: exact to ~1e-6 m/s²).
const DIFF_STEP_S: f64 = 1e-4;

/// The tremor and sway fade in over this long after the sensor leaves the table, seconds.
const PICK_UP_S: f64 = 0.5;

impl CalibrationProcedure {
    /// Device 0 of `config` (its seed, sensor model and rate) doing the procedure.
    pub fn new(config: &SimConfig, settings: &ProcedureSettings) -> Self {
        Self::for_device(config, settings, 0)
    }

    /// Device `index` (0 the first or left, 1 the right of [`super::Instruments::Two`]).
    pub fn for_device(config: &SimConfig, settings: &ProcedureSettings, index: usize) -> Self {
        let sim = Simulator::new(*config);
        let infos = sim.infos();
        let index = index.min(infos.len() - 1);
        let info = infos[index];
        let rate_hz = sim.config.sample_rate_hz;
        let k = index as u64;
        let mut rng = Rng::new(config.seed ^ 0xCA11_B000_0000_0004 ^ (k << 40));
        // The poses: world_from_sensor with the "up" direction (specific force at rest,
        // sensor frame) of each target, turned about the vertical at random.
        let mut ups = match settings.pose_set {
            PoseSet::Sphere => {
                let n = settings.poses.max(1);
                let spin = DQuat::from_scaled_axis(
                    DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize_or_zero()
                        * rng.range(0.0, std::f64::consts::PI),
                );
                let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
                (0..n)
                    .map(|i| {
                        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                        let r = (1.0 - z * z).sqrt();
                        let a = golden * i as f64;
                        spin * DVec3::new(r * a.cos(), r * a.sin(), z)
                    })
                    .collect::<Vec<_>>()
            }
            PoseSet::AboutAxis(axis) => {
                let axis = axis.normalize_or(DVec3::X);
                let b1 = axis.any_orthonormal_vector();
                let b2 = axis.cross(b1);
                let n = settings.poses.max(1);
                (1..=n)
                    .map(|i| {
                        let a = std::f64::consts::TAU * i as f64 / (n + 1) as f64;
                        b1 * a.cos() + b2 * a.sin()
                    })
                    .collect()
            }
        };
        let first_up = match settings.pose_set {
            PoseSet::Sphere => DVec3::Z,
            PoseSet::AboutAxis(axis) => axis.normalize_or(DVec3::X).any_orthonormal_vector(),
        };
        // Nearest first from the table's pose.
        let mut order = vec![first_up];
        while !ups.is_empty() {
            let last = *order.last().unwrap_or(&first_up);
            let (i, _) = ups
                .iter()
                .enumerate()
                .map(|(i, u)| (i, u.dot(last)))
                .fold((0, f64::NEG_INFINITY), |b, c| if c.1 > b.1 { c } else { b });
            order.push(ups.swap_remove(i));
        }
        let orientation = |up: DVec3, rng: &mut Rng| {
            DQuat::from_rotation_z(rng.range(-0.5, 0.5)) * DQuat::from_rotation_arc(up, DVec3::Z)
        };
        let mut segments = Vec::new();
        let mut holding = Vec::new();
        let start_s = settings.initial_still_s.max(0.0);
        let mut q = orientation(order[0], &mut rng);
        segments.push(Segment {
            start_s: 0.0,
            end_s: start_s,
            from: q,
            to: q,
        });
        holding.push(true);
        let mut t = start_s;
        for &up in &order[1..] {
            // Keep the turn from the previous orientation short: the new yaw is relative.
            let mut next = orientation(up, &mut rng);
            if next.dot(q) < 0.0 {
                next = -next;
            }
            let angle = q.angle_between(next);
            let turn = rng
                .range(settings.turn_s.0, settings.turn_s.1)
                .max(angle / settings.max_mean_turn_rate_rad_s.max(1e-3));
            segments.push(Segment {
                start_s: t,
                end_s: t + turn,
                from: q,
                to: next,
            });
            holding.push(false);
            t += turn;
            let hold = rng.range(settings.hold_s.0, settings.hold_s.1);
            segments.push(Segment {
                start_s: t,
                end_s: t + hold,
                from: next,
                to: next,
            });
            holding.push(true);
            t += hold;
            q = next;
        }
        Self {
            segments,
            holding,
            initial_still_s: start_s,
            tremor_rot: Wobble::new(&mut rng, settings.tremor_rad, (8.0, 12.0)),
            tremor_pos: Wobble::new(&mut rng, settings.tremor_m, (8.0, 12.0)),
            sway: Wobble::new(&mut rng, settings.sway_rad * 1.5f64.sqrt(), (0.2, 0.6)),
            lever_m: settings.lever_m,
            imu: draw_imu(config, k),
            noise_rng: Rng::new(config.seed ^ 0xCA11_B000_0000_0003 ^ (k << 40)),
            info,
            rate_hz,
            analog_shift: sim.analog_shift,
            next_period: 0,
            next_truth: None,
        }
    }

    /// Length of the whole procedure, seconds.
    pub fn duration_s(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.end_s)
    }

    /// Samples in the whole procedure.
    pub fn periods(&self) -> usize {
        (self.duration_s() * self.rate_hz).floor() as usize
    }

    /// The device's Info message.
    pub fn info(&self) -> Info {
        self.info
    }

    /// The device's sensor errors as they are now.
    pub fn sensor_errors(&self) -> SensorErrors {
        match &self.imu {
            Imu::Analog(imu) => imu.errors(),
            Imu::Mpu(imu) => imu.errors(),
        }
    }

    fn segment_at(&self, t_s: f64) -> usize {
        self.segments
            .partition_point(|s| s.end_s <= t_s)
            .min(self.segments.len() - 1)
    }

    /// How much of the hand's motion applies at `t_s` (0 on the table, 1 once picked up).
    fn hand(&self, t_s: f64) -> f64 {
        minimum_jerk((t_s - self.initial_still_s) / PICK_UP_S)
    }

    fn orientation(&self, t_s: f64) -> DQuat {
        let s = &self.segments[self.segment_at(t_s)];
        let tau = (t_s - s.start_s) / (s.end_s - s.start_s).max(1e-9);
        let base = s.from.slerp(s.to, minimum_jerk(tau));
        let h = self.hand(t_s);
        base * DQuat::from_scaled_axis((self.tremor_rot.at(t_s) + self.sway.at(t_s)) * h)
    }

    fn position_m(&self, t_s: f64) -> DVec3 {
        self.orientation(t_s) * self.lever_m + self.tremor_pos.at(t_s) * self.hand(t_s)
    }

    /// The truth at `t_s`.
    pub fn truth_at(&self, t_s: f64) -> ProcedureTruth {
        let h = DIFF_STEP_S;
        let q = self.orientation(t_s);
        let acc_world = (self.position_m(t_s + h) - 2.0 * self.position_m(t_s)
            + self.position_m(t_s - h))
            / (h * h);
        let specific_force_m_s2 =
            q.inverse() * (acc_world + DVec3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2));
        let (before, after) = (self.orientation(t_s - h), self.orientation(t_s + h));
        let gyr_rad_s = (before.inverse() * after).to_scaled_axis() / (2.0 * h);
        ProcedureTruth {
            t_s,
            world_from_sensor: q,
            specific_force_m_s2,
            gyr_rad_s,
            holding: self.holding[self.segment_at(t_s)],
        }
    }

    /// The next raw sample (as [`Simulator::next_sample`] makes them: the period's reads
    /// spread evenly over it, the truth interpolated linearly between its ends).
    pub fn next_sample(&mut self) -> Sample {
        let n = self.next_period;
        self.next_period += 1;
        let period_s = 1.0 / self.rate_hz;
        let signals = |p: &Self, period: u64| {
            let t = p.truth_at(period as f64 * period_s);
            (t.specific_force_m_s2, t.gyr_rad_s)
        };
        let start = match self.next_truth {
            Some((period, signals)) if period == n => signals,
            _ => signals(self, n),
        };
        let reads = match self.imu {
            Imu::Analog(_) => 1usize << (2 * self.analog_shift),
            Imu::Mpu(_) => 1,
        };
        let mut truths = [start; 64];
        if reads > 1 {
            let end = signals(self, n + 1);
            self.next_truth = Some((n + 1, end));
            for (j, slot) in truths.iter_mut().take(reads).enumerate() {
                let k = j as f64 / reads as f64;
                *slot = (start.0.lerp(end.0, k), start.1.lerp(end.1, k));
            }
        }
        let raw = match &mut self.imu {
            Imu::Analog(imu) => imu.sample_period(&mut self.noise_rng, &truths[..reads], period_s),
            Imu::Mpu(imu) => imu.sample(&mut self.noise_rng, start.0, start.1, period_s),
        };
        Sample {
            device_id: self.info.device_id,
            seq: n as u16,
            t_us: (n as f64 * 1e6 / self.rate_hz).round() as u64 as u32,
            raw,
        }
    }

    /// Appends the wire frames of the next `periods` sample periods to `out`, the Info
    /// message first and every `info_every_periods` (as [`Simulator::encode_periods`]).
    pub fn encode_periods(
        &mut self,
        periods: usize,
        info_every_periods: Option<usize>,
        out: &mut Vec<u8>,
    ) {
        for period in 0..periods {
            if super::infos_due(period, info_every_periods) {
                encode(&Message::Info(self.info), out);
            }
            encode(&Message::Sample(self.next_sample()), out);
        }
    }
}
