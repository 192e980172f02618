//! The simulator's episodes (withdrawal and reinsertion, a bumped box, a slipped IMU, a
//! knock): the geometry a scorer relies on (the shaft through the port it is in, the tip
//! behind it while out, the new port after a change), the sensor signals they cause (the
//! gyro through a slip, the accelerometer clipping at a knock), and no change at all
//! without them.

use glam::{DQuat, DVec3};
use laptrace_core::instrument::bench;
use laptrace_core::profile::seed_analog::{CHANNEL_ACC_X, CHANNEL_ACC_Y, CHANNEL_ACC_Z};
use laptrace_core::sim::{
    Episode, Instruments, SensorModel, SimConfig, Simulator, TaskSettings, Truth,
    TRAINEE_KNOCK_PEAK_M_S2,
};

fn config(task_s: f64, sensor: SensorModel) -> SimConfig {
    SimConfig {
        sensor,
        task: TaskSettings {
            task_s,
            ..TaskSettings::default()
        },
        ..SimConfig::default()
    }
}

/// Distance of `p` from the line through `a` and `b`.
fn distance_from_line(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let u = (b - a).normalize();
    let d = p - a;
    (d - d.dot(u) * u).length()
}

const SWAP: DVec3 = DVec3::new(0.1, 0.0, 0.0);

fn withdrawal(start_s: f64, port_shift_m: DVec3) -> Episode {
    Episode::Withdrawal {
        start_s,
        pull_s: 0.8,
        clearance_m: 0.02,
        out_s: 4.0,
        port_shift_m,
        wander_m: DVec3::new(0.02, -0.01, 0.04),
    }
}

/// The truth every millisecond over `[from_s, to_s)`.
fn truths(sim: &Simulator, from_s: f64, to_s: f64) -> Vec<Truth> {
    let n = ((to_s - from_s) * 1000.0) as usize;
    (0..n)
        .map(|i| sim.truth_at(from_s + i as f64 * 1e-3))
        .collect()
}

#[test]
fn the_shaft_goes_through_the_port_it_is_in_and_the_tip_is_behind_it_while_out() {
    let episodes = vec![
        withdrawal(40.0, DVec3::ZERO),
        withdrawal(60.0, SWAP),
        Episode::PortBump {
            start_s: 80.0,
            duration_s: 0.1,
            shift_m: DVec3::new(0.0, 0.005, 0.0),
        },
    ];
    let sim = Simulator::with_episodes(config(120.0, SensorModel::Mpu6050), episodes);
    let plain = Simulator::new(config(120.0, SensorModel::Mpu6050));
    let (mut inside, mut outside, mut crossings) = (0, 0, 0);
    let mut was_in = true;
    for t in truths(&sim, 38.0, 90.0) {
        let off_line = distance_from_line(t.pivot_m, t.sensor_position_m, t.tip_position_m);
        // The shaft's line passes through the pivot always (while out: the point that
        // becomes the port it goes into); the tip is |depth| from it.
        assert!(off_line < 1e-9, "t {}: {off_line} m off the shaft", t.t_s);
        assert!(((t.tip_position_m - t.pivot_m).length() - t.depth_m.abs()).abs() < 1e-12);
        let shaft = t.tip_position_m - t.sensor_position_m;
        let ahead = (t.tip_position_m - t.pivot_m).dot(shaft);
        assert_eq!(t.in_port, t.depth_m >= 0.0);
        if t.in_port {
            inside += 1;
            assert!(ahead >= -1e-12, "t {}: in the port, tip behind", t.t_s);
        } else {
            outside += 1;
            assert!(ahead < 0.0, "t {}: out, tip ahead of the pivot", t.t_s);
            assert!(!t.at_rest);
        }
        crossings += usize::from(t.in_port != was_in);
        was_in = t.in_port;
    }
    // Out twice (pull-out to push-in crossings), ~4-5 s each.
    assert_eq!(crossings, 4);
    assert!((8000..12_000).contains(&outside), "{outside}");
    assert!(inside > 40_000);
    // The out spans themselves: 40.8-44.8 s and 60.8-64.8 s, fully out, 2 cm behind.
    for t_s in [41.0, 42.5, 44.7, 61.0, 63.0] {
        let t = sim.truth_at(t_s);
        assert!(
            !t.in_port && (t.depth_m + 0.02).abs() < 1e-12,
            "{t_s}: {}",
            t.depth_m
        );
    }
    // Back in the same port, then in the other one, then bumped 5 mm with it.
    let original = plain.truth_at(50.0).pivot_m;
    assert!((sim.truth_at(50.0).pivot_m - original).length() < 1e-15);
    assert!((sim.truth_at(70.0).pivot_m - (original + SWAP)).length() < 1e-15);
    let bumped = sim.truth_at(85.0).pivot_m - original;
    assert!((bumped - SWAP - DVec3::new(0.0, 0.005, 0.0)).length() < 1e-15);
    // In the new port the tip follows the plan about it: the plan's tip, shifted.
    for t_s in [70.0, 100.0] {
        let (a, b) = (sim.truth_at(t_s), plain.truth_at(t_s));
        let shift = a.pivot_m - b.pivot_m;
        assert!((a.tip_position_m - b.tip_position_m - shift).length() < 1e-12);
        assert!((a.depth_m - b.depth_m).abs() < 1e-15);
    }
}

#[test]
fn the_gyro_integrates_through_a_slip_and_the_shaft_turns_in_the_sensor_frame() {
    let angle_rad = 8f64.to_radians();
    let axis = DVec3::new(1.0, 2.0, -0.5).normalize();
    let slip = Episode::Slip {
        start_s: 45.0,
        duration_s: 0.2,
        rotation_rad: angle_rad * axis,
    };
    let sim = Simulator::with_episodes(config(120.0, SensorModel::Mpu6050), vec![slip]);
    let plain = Simulator::new(config(120.0, SensorModel::Mpu6050));
    let dt = 1e-3;
    let start_s = 44.0;
    let mut q = sim.truth_at(start_s).world_from_sensor;
    for i in 0..3000 {
        let t = start_s + i as f64 * dt;
        q = (q * DQuat::from_scaled_axis(sim.truth_at(t + dt / 2.0).gyr_rad_s * dt)).normalize();
    }
    let end = sim.truth_at(start_s + 3000.0 * dt);
    let error_deg = q.angle_between(end.world_from_sensor).to_degrees();
    assert!(error_deg < 0.02, "{error_deg}°");
    // The slip stays: the sensor is turned by it against the unslipped one, the shaft
    // (the unslipped sensor's x) is off the sensor's x by the slip's tilt of x.
    let before = plain.truth_at(end.t_s);
    let turned = before.world_from_sensor.inverse() * end.world_from_sensor;
    assert!(turned.angle_between(DQuat::from_scaled_axis(angle_rad * axis)) < 1e-9);
    assert!(end.instrument_from_sensor.angle_between(turned) < 1e-9);
    let shaft_in_sensor =
        end.world_from_sensor.inverse() * (end.tip_position_m - end.sensor_position_m).normalize();
    let expected = DQuat::from_scaled_axis(angle_rad * axis).inverse() * DVec3::X;
    assert!((shaft_in_sensor - expected).length() < 1e-9);
    assert!(shaft_in_sensor.angle_between(DVec3::X) > 1f64.to_radians());
    // Positions do not slip.
    assert!((end.tip_position_m - before.tip_position_m).length() < 1e-15);
    assert!((end.sensor_position_m - before.sensor_position_m).length() < 1e-15);
}

/// Whether a raw sample's accelerometer sits at the end of its range on some axis.
fn acc_clipped(sensor: SensorModel, shift: u8, raw: &[i16; 6]) -> bool {
    match sensor {
        SensorModel::Mpu6050 => raw[..3].iter().any(|&r| r == i16::MAX || r == i16::MIN),
        SensorModel::SeedAnalog => {
            let top = 1023i16 << shift;
            [CHANNEL_ACC_X, CHANNEL_ACC_Y, CHANNEL_ACC_Z]
                .iter()
                .any(|&ch| raw[ch] >= top || raw[ch] <= 0)
        }
    }
}

#[test]
fn a_knock_clips_the_accelerometer() {
    for sensor in [SensorModel::Mpu6050, SensorModel::SeedAnalog] {
        let knock = Episode::knock(35.0, TRAINEE_KNOCK_PEAK_M_S2, 40.0, 0.06);
        let mut sim = Simulator::with_episodes(config(60.0, sensor), vec![knock]);
        let shift = sim.info().adc_bits - 10;
        let (mut clipped_before, mut clipped_during) = (0, 0);
        let mut peak_m_s2 = 0.0f64;
        for n in 0..36_000 {
            let s = sim.next_sample();
            let clipped = acc_clipped(sensor, shift, &s.raw);
            if n < 35_000 {
                clipped_before += usize::from(clipped);
            } else {
                clipped_during += usize::from(clipped);
                let t = sim.truth_at(f64::from(n) * 1e-3);
                peak_m_s2 = peak_m_s2.max(t.specific_force_m_s2.x.abs());
            }
        }
        assert_eq!(clipped_before, 0, "{sensor:?}");
        assert!(clipped_during >= 3, "{sensor:?}: {clipped_during} clipped");
        // ~2.5x the MPU-6050's ±4 g, ~2x the analog ADC's ±5 g, along the shaft (10 g, give
        // or take the part of gravity along it).
        let g = laptrace_core::STANDARD_GRAVITY_M_S2;
        assert!(
            peak_m_s2 > 8.5 * g && peak_m_s2 < 11.5 * g,
            "{}",
            peak_m_s2 / g
        );
    }
}

#[test]
fn a_trainee_set_runs_through_the_bench_and_clips_at_its_knocks() {
    for sensor in [SensorModel::Mpu6050, SensorModel::SeedAnalog] {
        let config = config(300.0, sensor);
        let plan = Simulator::new(config);
        let episodes = Episode::trainee_set(7, plan.plan(), SWAP);
        assert_eq!(episodes.len(), 6);
        let shift = plan.info().adc_bits - 10;
        let mut raws = Vec::new();
        let rec = bench::simulate_episodes_with(&config, &episodes, |s| raws.push(s.raw));
        let dt = rec.dt_s;
        let last = rec.truth.last().unwrap();
        let bump_m: DVec3 = episodes
            .iter()
            .map(|e| match e {
                Episode::PortBump { shift_m, .. } => *shift_m,
                _ => DVec3::ZERO,
            })
            .sum();
        let ends_in = last.pivot_m - bump_m;
        assert!((ends_in - SWAP).length() < 1e-12, "ends in the other port");
        assert!(rec.truth.iter().any(|t| !t.in_port));
        for e in &episodes {
            let from = (e.start_s() / dt) as usize;
            let to = (e.end_s() / dt) as usize + 1;
            let clipped = (from..to).any(|i| acc_clipped(sensor, shift, &raws[i]));
            assert_eq!(
                clipped,
                matches!(e, Episode::Knock { .. }),
                "{sensor:?}: {e:?}"
            );
        }
        // Only knocks clip.
        let clips = raws
            .iter()
            .filter(|r| acc_clipped(sensor, shift, r))
            .count();
        assert!(clips > 0);
    }
}

#[test]
fn without_episodes_the_samples_are_unchanged() {
    for sensor in [SensorModel::SeedAnalog, SensorModel::Mpu6050] {
        let config = config(20.0, sensor);
        let mut a = Simulator::new(config);
        let mut b = Simulator::with_episodes(config, Vec::new());
        for i in 0..20_000 {
            assert_eq!(a.next_sample(), b.next_sample());
            if i % 997 == 0 {
                let t = f64::from(i) * 1e-3;
                assert_eq!(a.truth_at(t), b.truth_at(t));
            }
        }
        assert_eq!(
            bench::simulate(&config),
            bench::simulate_episodes(&config, &[])
        );
    }
    // Two instruments, episodes on the right one only: the left one's samples stay.
    let two = SimConfig {
        instruments: Instruments::BOX_TRAINER_PAIR,
        ..config(60.0, SensorModel::Mpu6050)
    };
    let mut a = Simulator::new(two);
    let mut b = Simulator::new(two);
    b.set_episodes(1, vec![Episode::knock(20.0, 100.0, 50.0, 0.02)]);
    assert_eq!(b.episodes(0).len(), 0);
    let mut right_differs = false;
    for _ in 0..25_000 {
        assert_eq!(a.next_sample(), b.next_sample());
        let (ra, rb) = (a.next_sample(), b.next_sample());
        right_differs |= ra != rb;
    }
    assert!(right_differs);
}
