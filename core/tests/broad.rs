//! Accuracy bounds on two shared BROAD trials (real IMU, optical ground truth), scored by
//! BROAD's definitions (`laptrace_core::accuracy`): a regression in the trackers fails here.
//!
//! Trial 14 (slow translation with breaks) and trial 25 (tapping: sharp accelerometer
//! spikes). The bounds sit about 20 % above what the trackers reached when they were set
//! (live 0.37° / 0.36°, offline 0.25° / 0.27°; VQF online gets 0.41° / 0.38° on these). The
//! trials are read from `$LAPTRACE_BROAD_DIR` or `../shared/data/broad`; without them the
//! tests say so and pass, unless `LAPTRACE_REQUIRE_BROAD` is set (as CI does), when they fail.

#[path = "support/broad.rs"]
mod broad;

use glam::DQuat;
use laptrace_core::accuracy;
use laptrace_core::free::{process_batch, Algorithm, Settings};
use laptrace_core::Pass;

fn trial(name: &str) -> Option<broad::Trial> {
    let dir = broad::trials_dir();
    match broad::load(&dir, name) {
        Ok(t) => Some(t),
        Err(e) => {
            broad::unavailable(name, &e);
            None
        }
    }
}

fn tilt_deg(trial: &broad::Trial, mode: Pass, algorithm: Algorithm) -> f64 {
    let out = process_batch(
        &trial.imu,
        trial.dt_s,
        mode,
        algorithm,
        &Settings::default(),
    );
    let quat: Vec<DQuat> = out.iter().map(|o| o.world_from_sensor).collect();
    let e = accuracy::orientation_errors(&quat, &trial.truth_quat, &trial.motion);
    e.tilt_rmse_rad.to_degrees()
}

fn check(name: &str, live_max_deg: f64, offline_max_deg: f64) {
    let Some(trial) = trial(name) else {
        return;
    };
    let live = tilt_deg(&trial, Pass::Live, Algorithm::LapTrace);
    let offline = tilt_deg(&trial, Pass::Offline, Algorithm::LapTrace);
    let seed = tilt_deg(&trial, Pass::Live, Algorithm::Seed);
    eprintln!("{name}: tilt RMSE live {live:.3}°, offline {offline:.3}°, seed {seed:.1}°");
    assert!(
        live < live_max_deg,
        "live tilt {live:.3}° ≥ {live_max_deg}°"
    );
    assert!(
        offline < offline_max_deg,
        "offline tilt {offline:.3}° ≥ {offline_max_deg}°"
    );
    assert!(offline < live, "the smoother is no better than the filter");
    // The seed report's method is the baseline, to be beaten by a wide margin.
    assert!(seed > 10.0 * live, "seed {seed:.1}° vs live {live:.3}°");
}

#[test]
fn slow_translation_with_breaks() {
    check("14_undisturbed_slow_translation_with_breaks_B", 0.44, 0.30);
}

#[test]
fn tapping() {
    check("25_disturbed_tapping_B", 0.43, 0.33);
}
