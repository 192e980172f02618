//! `core::metrics`: definitions pinned on trajectories whose metrics can be worked out by
//! hand (a straight line, a circle, minimum-jerk reaches, a pause, a cube), invariance to
//! the unobservable heading, robustness to noise, and the metrics' accuracy targets on tracker output.

use glam::{DQuat, DVec3};
use laptrace_core::metrics::{
    self, convex_hull_volume, instrument_metrics, kinematics, pair_metrics, Dominant,
    InstrumentMetrics, MetricSettings, TrajectorySample,
};
use laptrace_core::sim::{minimum_jerk, SimConfig, Simulator};

/// A piece of a test trajectory of the tip (the pivot is the origin).
#[derive(Clone, Copy)]
enum Piece {
    /// Still for this long, seconds.
    Hold(f64),
    /// A minimum-jerk straight reach to this point over this long.
    Reach(DVec3, f64),
}

fn trajectory(start: DVec3, pieces: &[Piece], rate_hz: f64) -> Vec<TrajectorySample> {
    let total: f64 = pieces
        .iter()
        .map(|p| match p {
            Piece::Hold(d) | Piece::Reach(_, d) => *d,
        })
        .sum();
    let n = (total * rate_hz).round() as usize + 1;
    (0..n)
        .map(|k| {
            let t = k as f64 / rate_hz;
            let (mut at, mut t0) = (start, 0.0);
            let mut tip = start;
            for p in pieces {
                match *p {
                    Piece::Hold(d) => {
                        if t < t0 + d {
                            tip = at;
                            break;
                        }
                        t0 += d;
                    }
                    Piece::Reach(to, d) => {
                        if t < t0 + d {
                            tip = at.lerp(to, minimum_jerk((t - t0) / d));
                            break;
                        }
                        at = to;
                        t0 += d;
                    }
                }
                tip = at;
            }
            TrajectorySample::through_pivot(t, tip, DVec3::ZERO)
        })
        .collect()
}

/// Settings that pin the definitions: the low-pass far above the motion's spectrum and the
/// grid at the input's 1 kHz, so the filter and the grid change nothing that matters.
fn exact() -> MetricSettings {
    MetricSettings {
        lowpass_hz: 40.0,
        working_rate_hz: 1000.0,
        ..MetricSettings::default()
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// `got` within `tol` of `want` (absolute), or a failure naming `what` and both values:
/// the check of every measure against its closed form.
fn assert_near(what: &str, got: f64, want: f64, tol: f64) {
    assert!((got - want).abs() < tol, "{what}: {got} vs {want}");
}

const START: DVec3 = DVec3::new(-0.05, 0.08, -0.15);

#[test]
fn straight_line_reach() {
    let to = DVec3::new(0.04, 0.10, -0.12);
    let samples = trajectory(
        START,
        &[Piece::Hold(1.0), Piece::Reach(to, 1.5), Piece::Hold(1.0)],
        1000.0,
    );
    for settings in [exact(), MetricSettings::default()] {
        let m = instrument_metrics(&samples, &settings).unwrap();
        let length = (to - START).length();
        assert!(rel(m.path_length_m, length) < 1e-3, "{m:?}");
        // Depth falls to the line's closest approach to the pivot, then rises.
        let u = (to - START) / length;
        let closest = START + u * (-START.dot(u)).clamp(0.0, length);
        let depth_path = START.length() + to.length() - 2.0 * closest.length();
        assert!(rel(m.depth_path_m, depth_path) < 1e-3, "{m:?}");
        // The shaft turns in the plane of the pivot and the line: one great-circle arc.
        let angle = START.angle_between(to);
        assert!(rel(m.angular_path_rad, angle) < 1e-3, "{m:?}");
        assert_eq!(m.movements, 1);
        assert!(m.economy_of_motion > 0.999, "{m:?}");
        // Peak speed of a minimum-jerk reach: 1.875 · length / duration.
        assert!(rel(m.peak_speed_m_s, 1.875 * length / 1.5) < 5e-3, "{m:?}");
        // A straight line has no volume.
        assert!(m.working_volume_hull_m3 < 1e-12, "{m:?}");
        assert!(rel(m.duration_s, 3.5) < 1e-3);
    }
}

#[test]
fn circle_path_and_angular_path() {
    // The tip on a horizontal circle of radius r, h below the pivot: path 2πr per turn;
    // the shaft sweeps a cone of half-angle θ = atan(r/h): angular path 2π·sin θ per turn.
    let (r, h, turns, period_s) = (0.03, 0.12, 3.0, 2.0);
    let rate = 500.0;
    let n = (turns * period_s * rate) as usize + 1;
    let samples: Vec<TrajectorySample> = (0..n)
        .map(|k| {
            let t = k as f64 / rate;
            let phi = std::f64::consts::TAU * t / period_s;
            let tip = DVec3::new(r * phi.cos(), r * phi.sin(), -h);
            TrajectorySample::through_pivot(t, tip, DVec3::ZERO)
        })
        .collect();
    let m = instrument_metrics(&samples, &MetricSettings::default()).unwrap();
    let tau = std::f64::consts::TAU;
    assert!(
        rel(m.path_length_m, turns * tau * r) < 2e-3,
        "{} vs {}",
        m.path_length_m,
        turns * tau * r
    );
    let sin_theta = r / (r * r + h * h).sqrt();
    assert!(
        rel(m.angular_path_rad, turns * tau * sin_theta) < 2e-3,
        "{m:?}"
    );
    assert!(m.depth_path_m < 1e-6, "{m:?}");
    let speed = tau * r / period_s;
    assert!(rel(m.mean_speed_m_s, speed) < 2e-3, "{m:?}");
    // Centripetal acceleration v²/r, away from the ends (the filter's end padding, an odd
    // reflection, keeps position and velocity but not the acceleration of a curve).
    let k = kinematics(&samples, &MetricSettings::default()).unwrap();
    let middle = &k.acceleration_m_s2[100..k.len() - 100];
    let mean_middle = middle.iter().map(|a| a.length()).sum::<f64>() / middle.len() as f64;
    assert!(rel(mean_middle, speed * speed / r) < 2e-3, "{mean_middle}");
    assert!(
        rel(m.mean_acceleration_m_s2, speed * speed / r) < 0.03,
        "{m:?}"
    );
    assert!(
        m.task_time_s <= m.duration_s && m.idle_time_s == 0.0,
        "{m:?}"
    );
}

/// SPARC of the minimum-jerk speed profile `30τ²(1−τ)²` from its continuous Fourier
/// transform by quadrature (Simpson, 2000 intervals) on a 0.5 mHz grid: the spectral arc
/// length's definition (Balasubramanian et al. 2012) without any FFT or padding.
fn sparc_of_minimum_jerk_by_quadrature() -> f64 {
    let speed = |tau: f64| 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau);
    let spectrum = |f: f64| {
        let m = 2000;
        let h = 1.0 / m as f64;
        let (mut re, mut im) = (0.0, 0.0);
        for k in 0..=m {
            let tau = k as f64 * h;
            let w = if k == 0 || k == m {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let arg = -std::f64::consts::TAU * f * tau;
            re += w * speed(tau) * arg.cos();
            im += w * speed(tau) * arg.sin();
        }
        (re * h / 3.0).hypot(im * h / 3.0)
    };
    let df = 5e-4;
    let mags: Vec<f64> = (0..=(10.0 / df) as usize)
        .map(|k| spectrum(k as f64 * df))
        .collect();
    let max = mags.iter().copied().fold(0.0, f64::max);
    let sel: Vec<f64> = mags.iter().map(|m| m / max).collect();
    let first = sel.iter().position(|&m| m >= 0.05).unwrap();
    let last = sel.iter().rposition(|&m| m >= 0.05).unwrap();
    let span = (last - first) as f64;
    -sel[first..=last]
        .windows(2)
        .map(|w| ((1.0 / span).powi(2) + (w[1] - w[0]).powi(2)).sqrt())
        .sum::<f64>()
}

#[test]
fn minimum_jerk_reach_smoothness() {
    // Analytic values for x(τ) = A(10τ³ − 15τ⁴ + 6τ⁵), τ = t/T: jerk = A/T³·(60 − 360τ +
    // 360τ²), ∫₀ᵀ jerk² dt = 720·A²/T⁵, peak speed 1.875·A/T. Normalised jerk
    // √(½·720) = √360 (Teulings et al. 1997); LDLJ = −ln(T³/v_peak²·720A²/T⁵) =
    // −ln(720/1.875²) (Balasubramanian et al. 2015). Both independent of A and T.
    let nj_expected = 360f64.sqrt();
    let ldlj_expected = -(720.0f64 / (1.875 * 1.875)).ln();
    let sparc_expected = sparc_of_minimum_jerk_by_quadrature();
    assert!(
        sparc_expected < -1.3 && sparc_expected > -2.0,
        "{sparc_expected}"
    );
    let to = START + DVec3::new(0.08, 0.02, -0.01);
    for duration_s in [1.0, 2.0] {
        let samples = trajectory(
            START,
            &[
                Piece::Hold(1.0),
                Piece::Reach(to, duration_s),
                Piece::Hold(1.0),
            ],
            1000.0,
        );
        let m = instrument_metrics(&samples, &exact()).unwrap();
        assert_eq!(m.movements, 1);
        assert!(
            rel(m.normalized_jerk, nj_expected) < 0.01,
            "T {duration_s}: {} vs {nj_expected}",
            m.normalized_jerk
        );
        let what = |measure: &str| format!("T {duration_s}: {measure}");
        assert_near(&what("LDLJ"), m.ldlj, ldlj_expected, 0.02);
        assert_near(&what("SPARC"), m.sparc, sparc_expected, 0.01);
    }
    // With the default 5 Hz low-pass the jerk at the reach's ends (a step of 60·A/T³) is
    // smoothed: a 2 s reach loses part of its jerk integral (at most the steps' energy
    // above the cut-off, 2·h²/(π²f_c), 10 % here). The measures move by less than that.
    let samples = trajectory(
        START,
        &[Piece::Hold(1.0), Piece::Reach(to, 2.0), Piece::Hold(1.0)],
        1000.0,
    );
    let m = instrument_metrics(&samples, &MetricSettings::default()).unwrap();
    assert!(
        rel(m.normalized_jerk, nj_expected) < 0.05,
        "{}",
        m.normalized_jerk
    );
    assert_near("LDLJ", m.ldlj, ldlj_expected, 0.08);
    assert_near("SPARC", m.sparc, sparc_expected, 0.02);
}

/// Time a minimum-jerk reach of length `a` over `t` spends below `threshold` at one end
/// (`30·a/t·τ²(1−τ)² < threshold`, solved by bisection on τ ∈ [0, ½]).
fn tail_below(a: f64, t: f64, threshold: f64) -> f64 {
    let speed = |tau: f64| 30.0 * a / t * tau * tau * (1.0 - tau) * (1.0 - tau);
    let (mut lo, mut hi) = (0.0, 0.5);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if speed(mid) < threshold {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo * t
}

#[test]
fn idle_time_and_task_time_around_a_pause() {
    let s = MetricSettings::default();
    let (a, t, pause) = (0.06, 1.0, 2.0);
    let mid = START + DVec3::new(a, 0.0, 0.0);
    let end = mid + DVec3::new(0.0, a, 0.0);
    let samples = trajectory(
        START,
        &[
            Piece::Hold(1.0),
            Piece::Reach(mid, t),
            Piece::Hold(pause),
            Piece::Reach(end, t),
            Piece::Hold(1.0),
        ],
        1000.0,
    );
    let m = instrument_metrics(&samples, &s).unwrap();
    // A movement starts above the onset threshold and ends below the offset threshold.
    let head = tail_below(a, t, s.movement_onset_m_s);
    let tail = tail_below(a, t, s.movement_offset_m_s);
    let idle = tail + pause + head;
    let task = 2.0 * t + pause - head - tail;
    assert_eq!(m.movements, 2);
    assert_near("idle time", m.idle_time_s, idle, 0.02);
    assert_near("task time", m.task_time_s, task, 0.02);
    // Path: two sides of a square.
    assert!(rel(m.path_length_m, 2.0 * a) < 2e-3, "{m:?}");
}

#[test]
fn counts_separated_reaches() {
    let mut pieces = vec![Piece::Hold(0.5)];
    let mut at = START;
    for i in 0..7 {
        let angle = i as f64 * 1.1;
        at += DVec3::new(
            0.03 * angle.cos(),
            0.03 * angle.sin(),
            0.005 * (i % 2) as f64,
        );
        pieces.push(Piece::Reach(at, 0.6 + 0.1 * i as f64));
        pieces.push(Piece::Hold(0.5));
    }
    let samples = trajectory(START, &pieces, 500.0);
    let m = instrument_metrics(&samples, &MetricSettings::default()).unwrap();
    assert_eq!(m.movements, 7, "{m:?}");
    let k = kinematics(&samples, &MetricSettings::default()).unwrap();
    // Each movement contains its reach's peak.
    let mut t0 = 0.5;
    for (i, mv) in k.movements.iter().enumerate() {
        let d = 0.6 + 0.1 * i as f64;
        let peak_t = t0 + d / 2.0;
        assert!(k.time_s(mv.active.0) < peak_t && peak_t < k.time_s(mv.active.1));
        t0 += d + 0.5;
    }
}

#[test]
fn convex_hull_of_a_cube() {
    let side = 0.05;
    let mut points = Vec::new();
    for i in 0..8 {
        points.push(
            DVec3::new(
                (i & 1) as f64 * side,
                ((i >> 1) & 1) as f64 * side,
                ((i >> 2) & 1) as f64 * side,
            ) + START,
        );
    }
    // Points inside and on the faces change nothing.
    let mut rng = laptrace_core::sim::rng::Rng::new(3);
    for _ in 0..500 {
        points.push(START + DVec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * side);
    }
    points.push(START + DVec3::new(0.5, 0.5, 1.0) * side);
    let v = convex_hull_volume(&points);
    assert!(rel(v, side.powi(3)) < 1e-9, "{v}");
    // Rotated: the same.
    let q = DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1);
    let rotated: Vec<DVec3> = points.iter().map(|p| q * *p).collect();
    assert!(rel(convex_hull_volume(&rotated), side.powi(3)) < 1e-9);
    // A sphere's sample approaches 4/3·π·r³ from below.
    let sphere: Vec<DVec3> = (0..4000)
        .map(|_| DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize() * 0.02)
        .collect();
    let ratio = convex_hull_volume(&sphere) / (4.0 / 3.0 * std::f64::consts::PI * 0.02f64.powi(3));
    assert!(ratio > 0.98 && ratio < 1.0, "{ratio}");
}

/// A simulated task's truth as metric input, from `from_s` on.
fn truth_samples(
    config: &SimConfig,
    index: usize,
    from_s: f64,
    rate_hz: f64,
) -> Vec<TrajectorySample> {
    let sim = Simulator::new(*config);
    let end_s = sim.plan().duration_s();
    let n = ((end_s - from_s) * rate_hz) as usize;
    (0..n)
        .map(|k| {
            let t = from_s + k as f64 / rate_hz;
            let truth = sim.truth_of(index, t);
            TrajectorySample {
                t_s: t,
                tip_m: truth.tip_position_m,
                depth_m: truth.depth_m,
                shaft_unit: truth.world_from_sensor * DVec3::X,
            }
        })
        .collect()
}

fn assert_same(a: &InstrumentMetrics, b: &InstrumentMetrics, what: &str) {
    for ((name, x), (_, y)) in a.named().into_iter().zip(b.named()) {
        let ok = (x - y).abs() <= 1e-7 * x.abs().max(1e-9) || (x.is_nan() && y.is_nan());
        assert!(ok, "{what}: {name} {x} vs {y}");
    }
}

#[test]
fn every_metric_is_invariant_to_a_rotation_about_the_vertical_through_the_pivot() {
    use laptrace_core::sim::{Instruments, TaskSettings};
    let config = SimConfig {
        seed: 31,
        instruments: Instruments::BOX_TRAINER_PAIR,
        task: TaskSettings::lasting(20.0),
        ..SimConfig::default()
    };
    let s = MetricSettings::default();
    let left = truth_samples(&config, 0, 11.0, 200.0);
    let right = truth_samples(&config, 1, 11.0, 200.0);
    // Both ports' pivots lie on the world x axis; rotate about the vertical through the
    // left one, and about the world origin for the pair.
    let pivot = DVec3::new(-0.05, 0.0, 0.0);
    for psi in [0.7, -2.9] {
        let q = DQuat::from_rotation_z(psi);
        let turn = |samples: &[TrajectorySample], about: DVec3| -> Vec<TrajectorySample> {
            samples
                .iter()
                .map(|p| TrajectorySample {
                    tip_m: about + q * (p.tip_m - about),
                    shaft_unit: q * p.shaft_unit,
                    ..*p
                })
                .collect()
        };
        let a = instrument_metrics(&left, &s).unwrap();
        let b = instrument_metrics(&turn(&left, pivot), &s).unwrap();
        assert!(a.movements > 5 && a.path_length_m > 0.3, "{a:?}");
        assert_same(&a, &b, "left instrument");
        let pa = pair_metrics(&left, &right, Dominant::Right, &s).unwrap();
        let pb = pair_metrics(
            &turn(&left, DVec3::ZERO),
            &turn(&right, DVec3::ZERO),
            Dominant::Right,
            &s,
        )
        .unwrap();
        assert_same(&pa.instruments[1], &pb.instruments[1], "right instrument");
        for ((name, x), (_, y)) in pa.named().into_iter().zip(pb.named()) {
            assert!((x - y).abs() <= 1e-7 * x.abs(), "{name}: {x} vs {y}");
        }
        assert!(pa.mean_tip_distance_m > 0.01 && pa.speed_correlation.abs() <= 1.0);
    }
}

#[test]
fn one_millimetre_of_white_noise_changes_path_length_by_less_than_5_percent() {
    use laptrace_core::sim::TaskSettings;
    let config = SimConfig {
        seed: 12,
        task: TaskSettings::lasting(300.0),
        ..SimConfig::default()
    };
    let clean = truth_samples(&config, 0, 11.0, 1000.0);
    let mut rng = laptrace_core::sim::rng::Rng::new(99);
    // 1 mm standard deviation per axis (1.7 mm in 3-D), independent per 1 kHz sample.
    let noisy = laptrace_core::metrics::eval::with_tip_noise(&clean, 1e-3, &mut rng);
    let s = MetricSettings::default();
    let a = instrument_metrics(&clean, &s).unwrap();
    let b = instrument_metrics(&noisy, &s).unwrap();
    let change = b.path_length_m / a.path_length_m - 1.0;
    assert!(a.path_length_m > 5.0, "{a:?}");
    eprintln!(
        "1 mm noise: path {:.3} → {:.3} m ({:+.2} %)",
        a.path_length_m,
        b.path_length_m,
        change * 100.0
    );
    assert!(
        change.abs() < 0.05,
        "path {} → {} m: {:+.2} %",
        a.path_length_m,
        b.path_length_m,
        change * 100.0
    );
    // Unfiltered, the same noise adds metres: the filter is what makes this work.
    let raw = |v: &[TrajectorySample]| -> f64 {
        v.windows(2)
            .map(|w| (w[1].tip_m - w[0].tip_m).length())
            .sum()
    };
    assert!(raw(&noisy) > 3.0 * raw(&clean));
}

/// The stress task of long holds (20 s held by hand after every object, no rests).
fn long_holds(seed: u64) -> SimConfig {
    let task = laptrace_core::sim::TaskSettings::stress_cases()
        .into_iter()
        .find(|(name, _)| *name == "long_holds")
        .expect("the long_holds stress case")
        .1;
    SimConfig {
        seed,
        task,
        ..SimConfig::default()
    }
}

/// `samples` with white noise of `sigma_m` per axis on the tip, depth and shaft direction
/// recomputed from the noisy tip (the simulator's pivot is the origin).
fn tip_noise(samples: &[TrajectorySample], sigma_m: f64, seed: u64) -> Vec<TrajectorySample> {
    let mut rng = laptrace_core::sim::rng::Rng::new(seed);
    laptrace_core::metrics::eval::with_tip_noise_through_pivot(
        samples,
        sigma_m,
        DVec3::ZERO,
        &mut rng,
    )
}

#[test]
fn one_millimetre_of_white_noise_on_long_holds_leaves_path_and_depth_path_within_2_percent() {
    // Minutes of hand-held stillness: where white noise adds the most path. Seed 1003 is
    // held out (the noise floor was chosen on seeds 1-10); 60 s keep the test short.
    let mut config = long_holds(1003);
    config.task.task_s = 60.0;
    let clean: Vec<TrajectorySample> = truth_samples(&config, 0, 11.0, 1000.0)
        .into_iter()
        .map(|p| TrajectorySample::through_pivot(p.t_s, p.tip_m, DVec3::ZERO))
        .collect();
    let noisy = tip_noise(&clean, 1e-3, 77);
    let s = MetricSettings::default();
    let (a, b) = (
        instrument_metrics(&clean, &s).unwrap(),
        instrument_metrics(&noisy, &s).unwrap(),
    );
    let path = b.path_length_m / a.path_length_m - 1.0;
    let depth = b.depth_path_m / a.depth_path_m - 1.0;
    eprintln!(
        "long holds, 1 mm noise: path {:.3} → {:.3} m ({:+.2} %), depth path {:.3} → {:.3} m ({:+.2} %)",
        a.path_length_m,
        b.path_length_m,
        path * 100.0,
        a.depth_path_m,
        b.depth_path_m,
        depth * 100.0
    );
    assert!(a.path_length_m > 1.0 && a.idle_time_s > 20.0, "{a:?}");
    // The target is ±5 %; the noise floor reaches ±2 %.
    assert!(path.abs() < 0.02, "path {:+.2} %", path * 100.0);
    assert!(depth.abs() < 0.02, "depth path {:+.2} %", depth * 100.0);
    // The plain polyline on the same filtered grid: the bias the floor removes.
    let plain = MetricSettings {
        path_noise_floor: 0.0,
        ..s
    };
    let c = instrument_metrics(&noisy, &plain).unwrap();
    let d = instrument_metrics(&clean, &plain).unwrap();
    assert!(c.path_length_m / d.path_length_m > 1.10, "{c:?} vs {d:?}");
    // On the clean truth the floor is (nearly) zero: it takes nothing off.
    assert!(
        rel(a.path_length_m, d.path_length_m) < 1e-3,
        "{a:?} vs {d:?}"
    );
    assert!(rel(a.depth_path_m, d.depth_path_m) < 2e-3, "{a:?} vs {d:?}");
}

#[test]
fn path_and_depth_path_agree_at_100_and_1000_hz() {
    // The same simulated minute, clean and with white noise of one density (1 mm per
    // axis at 1 kHz, 1/√10 mm at 100 Hz): within 0.5 % clean, 3 % noisy.
    let mut config = long_holds(1004);
    config.task.task_s = 60.0;
    let s = MetricSettings::default();
    let at = |rate_hz: f64, sigma_m: f64| {
        let clean: Vec<TrajectorySample> = truth_samples(&config, 0, 11.0, rate_hz)
            .into_iter()
            .map(|p| TrajectorySample::through_pivot(p.t_s, p.tip_m, DVec3::ZERO))
            .collect();
        instrument_metrics(&tip_noise(&clean, sigma_m, 78), &s).unwrap()
    };
    let (slow, fast) = (at(100.0, 0.0), at(1000.0, 0.0));
    assert!(
        rel(slow.path_length_m, fast.path_length_m) < 0.005,
        "{slow:?} vs {fast:?}"
    );
    assert!(
        rel(slow.depth_path_m, fast.depth_path_m) < 0.005,
        "{slow:?} vs {fast:?}"
    );
    let (slow_noisy, fast_noisy) = (at(100.0, 1e-3 / 10f64.sqrt()), at(1000.0, 1e-3));
    for (name, x, y) in [
        ("path", slow_noisy.path_length_m, fast.path_length_m),
        ("path", fast_noisy.path_length_m, fast.path_length_m),
        ("depth path", slow_noisy.depth_path_m, fast.depth_path_m),
        ("depth path", fast_noisy.depth_path_m, fast.depth_path_m),
    ] {
        assert!(rel(x, y) < 0.03, "{name}: {x} vs {y} clean at 1 kHz");
    }
}

#[test]
fn rejects_bad_input() {
    let s = MetricSettings::default();
    let mut samples = trajectory(START, &[Piece::Reach(START + DVec3::X * 0.01, 1.0)], 100.0);
    assert!(matches!(
        instrument_metrics(&samples[..1], &s),
        Err(metrics::MetricsError::TooFewSamples(1))
    ));
    samples[5].t_s = samples[4].t_s;
    assert!(matches!(
        instrument_metrics(&samples, &s),
        Err(metrics::MetricsError::TimeNotIncreasing { index: 5, .. })
    ));
    samples[5].t_s = f64::NAN;
    assert!(matches!(
        instrument_metrics(&samples, &s),
        Err(metrics::MetricsError::NonFinite { index: 5 })
    ));
    let bad = MetricSettings {
        lowpass_hz: 60.0,
        ..s
    };
    assert!(instrument_metrics(&samples[..4], &bad).is_err());
}

/// Relative error of the tracked metric against the truth's, per targeted metric.
fn misses(p: &laptrace_core::metrics::eval::Paired) -> Vec<String> {
    let (truth, tracked) = (p.truth.named(), p.tracked.named());
    let mut out = Vec::new();
    for (name, target) in laptrace_core::metrics::eval::ACCURACY_TARGETS {
        let k = truth.iter().position(|(n, _)| *n == name).unwrap();
        let e = (tracked[k].1 - truth[k].1) / truth[k].1.abs();
        eprintln!(
            "{name}: truth {:.4} tracked {:.4} ({:+.2} %)",
            truth[k].1,
            tracked[k].1,
            e * 100.0
        );
        if e.is_nan() || e.abs() > target {
            out.push(format!(
                "{name} {:+.1} % (target ±{:.0} %)",
                e * 100.0,
                target * 100.0
            ));
        }
    }
    out
}

fn accuracy_case(sensor: laptrace_core::sim::SensorModel) {
    use laptrace_core::metrics::eval::{accuracy_config, evaluate};
    use laptrace_core::Pass;
    // Seed 15: held out (the bench reports 11-14; nothing was tuned on either).
    let config = accuracy_config(sensor, 1000.0, 15);
    let p = evaluate(&config, Pass::Offline, &MetricSettings::default()).unwrap();
    assert!(p.truth.task_time_s > 290.0, "{:?}", p.truth);
    let missed = misses(&p);
    assert!(missed.is_empty(), "{sensor:?}: {}", missed.join("; "));
}

#[test]
fn tracker_metrics_meet_the_targets_on_a_held_out_5_minute_task_analog() {
    accuracy_case(laptrace_core::sim::SensorModel::SeedAnalog);
}

#[test]
fn tracker_metrics_meet_the_targets_on_a_held_out_5_minute_task_mpu6050() {
    accuracy_case(laptrace_core::sim::SensorModel::Mpu6050);
}

#[test]
fn expert_and_novice_cohorts_separate_on_tracker_output() {
    use laptrace_core::metrics::eval::{auc, cohort_config, evaluate};
    use laptrace_core::sim::{Cohort, SensorModel};
    use laptrace_core::Pass;
    // Held-out subjects (the skill ranges were set on subjects 1-4 and 51-54), MPU-6050 at
    // 250 Hz to keep this quick; the bench runs 1 kHz and both sensors.
    let s = MetricSettings::default();
    let run = |cohort, subject| {
        evaluate(
            &cohort_config(cohort, SensorModel::Mpu6050, 250.0, subject),
            Pass::Offline,
            &s,
        )
        .unwrap()
        .tracked
    };
    let experts: Vec<InstrumentMetrics> = (301..306).map(|k| run(Cohort::Expert, k)).collect();
    let novices: Vec<InstrumentMetrics> = (401..406).map(|k| run(Cohort::Novice, k)).collect();
    for (name, get) in [
        (
            "task_time_s",
            (|m: &InstrumentMetrics| m.task_time_s) as fn(&InstrumentMetrics) -> f64,
        ),
        ("path_length_m", |m| m.path_length_m),
        ("depth_path_m", |m| m.depth_path_m),
    ] {
        let a: Vec<f64> = experts.iter().map(get).collect();
        let b: Vec<f64> = novices.iter().map(get).collect();
        let area = auc(&a, &b);
        assert!(
            area >= 0.95,
            "{name}: AUC {area} (experts {a:?}, novices {b:?})"
        );
    }
}

#[test]
fn skill_knobs_change_the_execution_not_the_task() {
    use laptrace_core::sim::rng::Rng;
    use laptrace_core::sim::{Cohort, InstrumentGeometry, MotionPlan, Skill, TaskSettings};
    let plan = |skill: Skill, objects: u32| {
        let task = TaskSettings {
            objects,
            skill,
            ..TaskSettings::default()
        };
        MotionPlan::peg_transfer_task(&mut Rng::new(9), InstrumentGeometry::default(), &task)
    };
    // The rest and the pivot calibration before the first object take the same time
    // whatever the task; twice the objects take about twice as long after them.
    let defaults = TaskSettings::default();
    let lead_in_s =
        defaults.initial_rest_s + defaults.calibration_s + defaults.post_calibration_rest_s;
    let six = plan(Skill::AS_PLANNED, 6);
    let three = plan(Skill::AS_PLANNED, 3);
    assert!(six.duration_s() - lead_in_s > 1.7 * (three.duration_s() - lead_in_s));
    let expert = plan(Skill::of(Cohort::Expert, 9), 6);
    let novice = plan(Skill::of(Cohort::Novice, 9), 6);
    assert!(novice.duration_s() > 1.2 * expert.duration_s());
    // Same start (rest and calibration) but for the tremor (drawn after the task): the
    // knobs act on the task only.
    for t in [0.5, 4.0, 8.0] {
        assert_eq!(
            expert.planned_pose_at(t).tip_m,
            novice.planned_pose_at(t).tip_m
        );
    }
}
