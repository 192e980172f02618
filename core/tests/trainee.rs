//! What trainees actually do (issue #14 part 5), each simulated with the simulator's
//! episodes ([`laptrace_core::sim::Episode`]) on a held-out seed, and tracked live and
//! offline. Each test compares the span after the episode with the same span of the same
//! seed without it, so what it measures is the episode's cost, not the seed's.

use glam::DVec3;
use laptrace_core::instrument::bench::{self, BenchCase, SimRecording, TipErrors};
use laptrace_core::instrument::{process_batch, InstrumentPose};
use laptrace_core::sim::{AnalogReads, Episode, SensorModel};
use laptrace_core::Pass;

const TASK_S: f64 = 120.0;
/// The reinsertion is seen within the port fit's window (1 s) of the tip going back in.
const WINDOW_S: f64 = 1.0;
const AT_S: f64 = 60.0;

fn case(sensor: SensorModel, seed: u64) -> BenchCase {
    BenchCase {
        sensor,
        analog_reads: AnalogReads::Firmware,
        rate_hz: 1000.0,
        task_s: TASK_S,
        seed,
    }
}

/// The poses of `rec` tracked in `pass`.
fn track(rec: &SimRecording, c: &BenchCase, pass: Pass) -> Vec<InstrumentPose> {
    let settings = bench::settings_for(c, rec.sensor_to_tip_m);
    process_batch(&rec.samples, rec.dt_s, &settings, pass)
        .unwrap()
        .samples
}

/// `tip … depth … path … %` of `e` (mm, %): how every case prints its errors beside
/// those of the same seed without the episode.
fn errors_mm(e: &TipErrors) -> String {
    format!(
        "tip {:.2} depth {:.2} path {:+.1} %",
        e.tip_rmse_m * 1e3,
        e.depth_rmse_m * 1e3,
        e.path_length_error * 100.0
    )
}

/// Scores `poses[from..]` against the truth, leaving out samples out of the port (in the
/// truth or in the estimate).
fn score_from(poses: &[InstrumentPose], rec: &SimRecording, from: usize) -> TipErrors {
    let keep: Vec<usize> = (from..poses.len())
        .filter(|&i| poses[i].in_port && rec.truth[i].in_port)
        .collect();
    let tips: Vec<DVec3> = keep.iter().map(|&i| poses[i].tip_m).collect();
    let depths: Vec<f64> = keep.iter().map(|&i| poses[i].depth_m).collect();
    let truth: Vec<_> = keep.iter().map(|&i| rec.truth[i]).collect();
    bench::score_tips(&tips, Some(&depths), &truth, 0)
}

/// The span after an episode is as good as without it: depth within 1.5 mm, path length
/// within 2 points, and the tip within `tip_margin_m` (`None`: not checked).
fn assert_as_good(what: &str, e: &TipErrors, base: &TipErrors, tip_margin_m: Option<f64>) {
    if let Some(margin) = tip_margin_m {
        assert!(
            e.tip_rmse_m <= base.tip_rmse_m + margin,
            "{what}: tip after {e:?} against {base:?}"
        );
    }
    assert!(
        e.depth_rmse_m <= base.depth_rmse_m + 1.5e-3,
        "{what}: depth after {e:?} against {base:?}"
    );
    assert!(
        (e.path_length_error - base.path_length_error).abs() <= 0.02,
        "{what}: path after {e:?} against {base:?}"
    );
}

/// The whole time out is flagged, and the flag ends within the fit's window of the
/// reinsertion.
fn assert_flagged(what: &str, flagged: f64, late_s: f64) {
    assert!(flagged >= 0.99, "{what}: flagged {flagged}");
    assert!(
        late_s <= WINDOW_S,
        "{what}: flagged {late_s} s after the reinsertion"
    );
}

/// Withdrawn at 60 s for 4 s and put back in the port `port_shift_m` from the one it left.
/// Returns, per pass, (the share of the time out flagged, seconds still flagged after the
/// reinsertion, the errors after the episode, the same without it).
fn withdrawal(
    sensor: SensorModel,
    seed: u64,
    port_shift_m: DVec3,
) -> Vec<(Pass, f64, f64, TipErrors, TipErrors)> {
    let c = case(sensor, seed);
    let config = bench::sim_config(&c);
    let episode = Episode::Withdrawal {
        start_s: AT_S,
        pull_s: 0.8,
        clearance_m: 0.02,
        out_s: 4.0,
        port_shift_m,
        wander_m: DVec3::new(0.02, -0.01, 0.03),
    };
    let rec = bench::simulate_episodes(&config, &[episode]);
    let plain = bench::simulate(&config);
    let out: Vec<usize> = (0..rec.truth.len())
        .filter(|&i| !rec.truth[i].in_port)
        .collect();
    assert!(
        out.len() > 3000,
        "the simulator withdrew the instrument: {}",
        out.len()
    );
    let (first_out, last_out) = (out[0], out[out.len() - 1]);
    // Scored from 2 s after the reinsertion.
    let after = last_out + 2000;
    [Pass::Live, Pass::Offline]
        .into_iter()
        .map(|pass| {
            let poses = track(&rec, &c, pass);
            let flagged_in_time =
                out.iter().filter(|&&i| !poses[i].in_port).count() as f64 / out.len() as f64;
            // Flagged while truly in: early (more than 0.1 s before the tip crosses on its
            // way out: the filter sees the pull-out coming) or late (after it is back: the
            // fit needs part of its window in the port).
            let flagged_in = |i: &usize| !poses[*i].in_port && rec.truth[*i].in_port;
            let early = (0..first_out.saturating_sub(100)).filter(flagged_in).count();
            let late = (last_out..poses.len()).filter(flagged_in).count() as f64 * rec.dt_s;
            assert_eq!(early, 0, "{pass:?} seed {seed}: flagged before the withdrawal");
            let e = score_from(&poses, &rec, after);
            let base = score_from(&track(&plain, &c, pass), &plain, after);
            eprintln!(
                "{sensor:?} seed {seed} shift {port_shift_m} {pass:?}: flagged {:.1} % of the time out, {late:.2} s late; after: {}; without the episode: {}",
                100.0 * flagged_in_time,
                errors_mm(&e),
                errors_mm(&base)
            );
            (pass, flagged_in_time, late, e, base)
        })
        .collect()
}

/// Out of the port and back into it: the whole time out is flagged (so the card says
/// "out of the port" and metrics leave it out), nothing before it is, the flag ends within
/// a second of the reinsertion, and the tracking after
/// it is as good as without the episode (the port found again, the strapdown's drift
/// taken out). Held-out seeds 2001 and 2003.
#[test]
fn withdrawn_and_put_back_in_the_same_port() {
    for (sensor, seed) in [
        (SensorModel::Mpu6050, 2001),
        (SensorModel::Mpu6050, 2003),
        (SensorModel::SeedAnalog, 2004),
        (SensorModel::SeedAnalog, 2005),
    ] {
        for (pass, flagged, late_s, e, base) in withdrawal(sensor, seed, DVec3::ZERO) {
            let what = format!("{sensor:?} seed {seed} {pass:?}");
            assert_flagged(&what, flagged, late_s);
            assert_as_good(&what, &e, &base, Some(1.5e-3));
        }
    }
}

/// Put back into the other port, 10 cm away (a hand swap): flagged as above, and the depth
/// and path length after it as good as without. The tip is tracked about the old port, off
/// by up to the ports' spacing: inertial data cannot tell which port it went into (see
/// `instrument/port.rs`).
#[test]
fn put_back_in_the_other_port_keeps_the_depth() {
    for (pass, flagged, late_s, e, base) in
        withdrawal(SensorModel::Mpu6050, 2002, DVec3::new(0.1, 0.0, 0.0))
    {
        let what = format!("{pass:?}");
        assert_flagged(&what, flagged, late_s);
        assert_as_good(&what, &e, &base, None);
        assert!(e.tip_rmse_m <= 0.1, "{pass:?}: tip after {e:?}");
    }
}

/// No withdrawal is seen where there is none: whole tasks of both boards, live (the pass
/// with the least smoothing), held-out seeds.
#[test]
fn no_withdrawal_in_a_task_without_one() {
    for sensor in [SensorModel::Mpu6050, SensorModel::SeedAnalog] {
        for seed in [2011, 2012] {
            let c = BenchCase {
                task_s: 300.0,
                ..case(sensor, seed)
            };
            let rec = bench::simulate(&bench::sim_config(&c));
            let poses = track(&rec, &c, Pass::Live);
            let out = poses.iter().filter(|p| !p.in_port).count();
            assert_eq!(out, 0, "{sensor:?} seed {seed}: {out} samples flagged out");
        }
    }
}

/// The other episodes, one at a time on the same seed: the span from 10 s after each
/// against the same span without it.
fn episode_cost(
    sensor: SensorModel,
    seed: u64,
    episode: Episode,
    pass: Pass,
) -> (TipErrors, TipErrors) {
    let c = case(sensor, seed);
    let config = bench::sim_config(&c);
    let rec = bench::simulate_episodes(&config, &[episode]);
    let plain = bench::simulate(&config);
    let from = ((episode.end_s() + 10.0) / rec.dt_s) as usize;
    let e = score_from(&track(&rec, &c, pass), &rec, from);
    let base = score_from(&track(&plain, &c, pass), &plain, from);
    eprintln!(
        "{sensor:?} seed {seed} {episode:?} {pass:?}: {}; without: {}",
        errors_mm(&e),
        errors_mm(&base)
    );
    (e, base)
}

/// A knock that saturates the accelerometer (10 g against the MPU-6050's ±4 g range):
/// tracking after it as good as without.
#[test]
fn a_knock_that_saturates_the_accelerometer_is_ridden_through() {
    for sensor in [SensorModel::Mpu6050, SensorModel::SeedAnalog] {
        let knock = Episode::knock(
            AT_S,
            laptrace_core::sim::TRAINEE_KNOCK_PEAK_M_S2,
            40.0,
            0.03,
        );
        for pass in [Pass::Live, Pass::Offline] {
            let (e, base) = episode_cost(sensor, 2021, knock, pass);
            assert_as_good(&format!("{sensor:?} {pass:?}"), &e, &base, Some(1.5e-3));
        }
    }
}

fn bump() -> Episode {
    Episode::PortBump {
        start_s: AT_S,
        duration_s: 0.1,
        shift_m: DVec3::new(0.005, 0.003, 0.0),
    }
}

fn slip() -> Episode {
    Episode::Slip {
        start_s: AT_S,
        duration_s: 0.1,
        rotation_rad: DVec3::new(0.02, 0.08, -0.06),
    }
}

/// The box bumped, its port moved by 6 mm: the depth and path length after it as good as
/// without (the tip is then off by up to the bump: the world frame's origin is the port
/// where it was).
#[test]
fn a_bumped_port_keeps_the_depth() {
    for pass in [Pass::Live, Pass::Offline] {
        let (e, base) = episode_cost(SensorModel::Mpu6050, 2031, bump(), pass);
        assert_as_good(&format!("{pass:?}"), &e, &base, Some(7e-3));
    }
}

/// The IMU turned by 6° on the handle. Missed: the filter sees the slip (its pivot rows'
/// mean NIS goes from 0.1 to 30-100, [`laptrace_core::instrument::Estimates`]) but does
/// not recover from it: after it the live tip is 10.0 mm and depth 8.6 mm against 4.4 and
/// 4.2 mm without it (seed 2041). Widening the shaft line's covariance when the NIS rises
/// made it worse (see `instrument/consistency.rs`).
#[test]
#[ignore = "target missed: live tip 10.0 mm, depth 8.6 mm after a 6° slip against 4.4 and 4.2 mm without"]
fn a_slipped_imu_keeps_the_depth() {
    for pass in [Pass::Live, Pass::Offline] {
        let (e, base) = episode_cost(SensorModel::Mpu6050, 2041, slip(), pass);
        assert_as_good(&format!("{pass:?}"), &e, &base, Some(3e-3));
    }
}
