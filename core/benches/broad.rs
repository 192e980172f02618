//! Accuracy and throughput on the BROAD trials: LapTrace live and offline, the seed's
//! method, and (with `--peers DIR`) the peers' outputs written by `xtask/peers/run_peers.py`,
//! all scored by the same code (`laptrace_core::accuracy`, BROAD's definitions).
//!
//! `cargo bench -p laptrace-core --bench broad -- [--peers DIR] [--trials SUBSTR]
//! [--only NAME,...] [--set KEY=VALUE ...] [--per-trial]`; `cargo xtask bench` runs it with
//! the peers.

// A program, not the library: it reads its arguments, files and clocks (core/clippy.toml
// keeps those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

#[path = "../tests/support/broad.rs"]
mod broad;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use glam::{DQuat, DVec3};
use laptrace_core::accuracy;
use laptrace_core::free::{self, Algorithm, Output, Settings};
use laptrace_core::Pass;

/// Scores of one algorithm on one trial.
#[derive(Debug, Clone, Default)]
struct Score {
    tilt_deg: f64,
    heading_deg: f64,
    total_deg: f64,
    /// Whole-trial position RMSE (motion samples), metres.
    pos_rmse_m: Option<f64>,
    /// RMSE over the first 5 s of each motion, one value per motion onset, metres.
    pos_5s_m: Vec<f64>,
    /// Tilt and total RMSE with the estimate read `SHIFT_SAMPLES` later (see there).
    shifted_tilt_deg: f64,
    shifted_total_deg: f64,
}

/// The shared BROAD trials' IMU samples lag their optical reference by about 0.7 samples
/// (2.45 ms): reading every algorithm's orientation 0.7 samples later cuts VQF offline's
/// tilt RMSE from 0.47° to 0.30° on them (trial 01 is the exception, at ~0.1 samples). It
/// is a property of the data (the IMU's internal filter delay against the reference), not
/// of any filter, so the headline table does not use it; the second table shows what every
/// algorithm scores with the same shift applied.
const SHIFT_SAMPLES: f64 = 0.7;

/// `q` read `shift` samples later (0 ≤ shift < 1), by slerp between neighbours.
fn shifted(q: &[DQuat], shift: f64) -> Vec<DQuat> {
    (0..q.len())
        .map(|i| {
            let next = q[(i + 1).min(q.len() - 1)];
            let next = if q[i].dot(next) < 0.0 { -next } else { next };
            q[i].slerp(next, shift)
        })
        .collect()
}

struct Row {
    name: String,
    per_trial: Vec<(String, Score)>,
    samples: usize,
    seconds: f64,
    with_breaks: Vec<bool>,
    note: &'static str,
}

fn score(trial: &broad::Trial, quat: &[DQuat], pos: Option<&[DVec3]>) -> Score {
    let e = accuracy::orientation_errors(quat, &trial.truth_quat, &trial.motion);
    let later = accuracy::orientation_errors(
        &shifted(quat, SHIFT_SAMPLES),
        &trial.truth_quat,
        &trial.motion,
    );
    let mut s = Score {
        tilt_deg: e.tilt_rmse_rad.to_degrees(),
        heading_deg: e.heading_rmse_rad.to_degrees(),
        total_deg: e.total_rmse_rad.to_degrees(),
        shifted_tilt_deg: later.tilt_rmse_rad.to_degrees(),
        shifted_total_deg: later.total_rmse_rad.to_degrees(),
        ..Score::default()
    };
    if let Some(pos) = pos {
        let truth = trial.truth_acc_pos_m();
        s.pos_rmse_m = Some(accuracy::position_rmse_m(
            pos,
            &truth,
            &trial.motion,
            e.heading_offset_rad,
        ));
        // First 5 s of every motion phase, displacements from its onset.
        let n = trial.imu.len();
        let window = (5.0 / trial.dt_s).round() as usize;
        let mut i = 1;
        while i < n {
            if trial.motion[i] && !trial.motion[i - 1] {
                let end = (i + window).min(n);
                let onset = i - 1;
                let scored: Vec<bool> = (onset..end).map(|k| trial.motion[k]).collect();
                let rmse = accuracy::position_rmse_m(
                    &pos[onset..end],
                    &truth[onset..end],
                    &scored,
                    e.heading_offset_rad,
                );
                if rmse.is_finite() {
                    s.pos_5s_m.push(rmse);
                }
                i = end;
            } else {
                i += 1;
            }
        }
    }
    s
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

fn apply_setting(settings: &mut Settings, key: &str, value: f64) -> Result<(), String> {
    if key == "smooth" {
        settings.offline.smooth = value != 0.0;
        return Ok(());
    }
    if key == "backdate" {
        settings.offline.backdate_rests = value != 0.0;
        return Ok(());
    }
    if let Some(k) = key.strip_prefix("pos.") {
        let p = &mut settings.offline.position;
        match k {
            "acc_noise" => p.acc_noise_m_s2_sqrt_hz = value,
            "tilt_walk" => p.tilt_walk_rad_sqrt_s = value,
            "tilt_initial" => p.tilt_initial_rad = value,
            "bias_initial" => p.acc_bias_initial_m_s2 = value,
            "scale_initial" => p.acc_scale_initial = value,
            "zupt" => p.zupt_m_s_sqrt_s = value,
            "kf_period_s" => p.kf_period_s = value,
            "pprior" => p.position_prior_m_sqrt_s = value,
            _ => return Err(format!("unknown setting {key}")),
        }
        return Ok(());
    }
    if let Some(k) = key.strip_prefix("off.") {
        let mut s = Settings {
            live: settings.offline.forward,
            ..*settings
        };
        apply_setting(&mut s, k, value)?;
        settings.offline.forward = s.live;
        return Ok(());
    }
    let ins = &mut settings.live.ins;
    match key {
        "kf_period_s" => ins.kf_period_s = value,
        "gyr_noise" => ins.gyr_noise_rad_s_sqrt_hz = value,
        "gyr_scale" => ins.gyr_scale_noise_sqrt_s = value,
        "gyr_bias_walk" => ins.gyr_bias_walk_rad_s_sqrt_s = value,
        "vert_ratio" => ins.gyr_bias_walk_vertical_ratio = value,
        "acc_noise" => ins.acc_noise_m_s2_sqrt_hz = value,
        "vprior" => ins.velocity_prior_m_s_sqrt_s = value,
        "pprior" => ins.position_prior_m_sqrt_s = value,
        "vprior_acc" => ins.velocity_prior_acc_m_s2 = value,
        "zupt" => ins.zupt_m_s_sqrt_s = value,
        "rest_floor" => ins.rest_bias_floor_rad_s_sqrt_s = value,
        "rest.tau" => settings.live.rest.filter_tau_s = value,
        "rest.gyr_dev" => settings.live.rest.gyr_deviation_rad_s = value,
        "rest.acc_dev" => settings.live.rest.acc_deviation_m_s2 = value,
        "rest.gyr_max" => settings.live.rest.gyr_max_rad_s = value,
        "rest.min_s" => settings.live.rest.min_duration_s = value,
        "rest.onset" => settings.live.rest.onset_factor = value,
        _ => return Err(format!("unknown setting {key}")),
    }
    Ok(())
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let mut peers_dir: Option<PathBuf> = None;
    let mut trial_filter: Option<String> = None;
    let mut only: Option<Vec<String>> = None;
    let mut per_trial = false;
    let mut dump: Option<PathBuf> = None;
    let mut settings = Settings::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--peers" => peers_dir = args.next().map(PathBuf::from),
            "--trials" => trial_filter = args.next(),
            "--only" => {
                only = args
                    .next()
                    .map(|s| s.split(',').map(String::from).collect())
            }
            "--per-trial" => per_trial = true,
            "--dump" => dump = args.next().map(PathBuf::from),
            "--set" => {
                let kv = args.next().ok_or("--set needs KEY=VALUE")?;
                let (k, v) = kv.split_once('=').ok_or("--set needs KEY=VALUE")?;
                let v: f64 = v.parse().map_err(|e| format!("--set {kv}: {e}"))?;
                apply_setting(&mut settings, k, v)?;
            }
            "--bench" => {}
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if let Ok(t) = std::env::var("LT_DEBUG_TRIAL") {
        let dir = broad::trials_dir();
        let trial = broad::load(&dir, &t)?;
        let mut f = free::live::LiveFilter::<9>::new(settings.live);
        let mut text = String::from("t,tilt_deg,bx,by,bz,vx,vy,vz,sth,sb,rest\n");
        for (i, imu) in trial.imu.iter().enumerate() {
            let o = f.update(imu, trial.dt_s);
            let st = f.state();
            let e = accuracy::error_in_world(o.world_from_sensor, trial.truth_quat[i]);
            let n = &st.ins.nominal;
            let c = &st.ins.cov;
            text += &format!(
                "{:.4},{:.4},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:.5},{:.6},{}\n",
                i as f64 * trial.dt_s,
                accuracy::tilt_rad(e).to_degrees(),
                n.gyr_bias_rad_s.x.to_degrees(),
                n.gyr_bias_rad_s.y.to_degrees(),
                n.gyr_bias_rad_s.z.to_degrees(),
                n.velocity_m_s.x,
                n.velocity_m_s.y,
                n.velocity_m_s.z,
                c[0][0].sqrt().to_degrees(),
                c[3][3].sqrt().to_degrees(),
                u8::from(o.at_rest)
            );
        }
        std::fs::write("/tmp/lt/debug.csv", text).map_err(|e| e.to_string())?;
        return Ok(());
    }
    let dir = broad::trials_dir();
    let mut names = broad::trial_names(&dir)?;
    if let Some(f) = &trial_filter {
        names.retain(|n| f.split(',').any(|p| n.contains(p)));
    }
    if names.is_empty() {
        return Err(format!("no BROAD trials in {}", dir.display()));
    }
    let t_load = Instant::now();
    let trials: Vec<broad::Trial> = names
        .iter()
        .map(|n| broad::load(&dir, n))
        .collect::<Result<_, _>>()?;
    eprintln!(
        "loaded {} trials from {} in {:.1} s",
        trials.len(),
        dir.display(),
        t_load.elapsed().as_secs_f64()
    );

    let ours: [(&str, Pass, Algorithm, &'static str); 3] = [
        ("laptrace live", Pass::Live, Algorithm::LapTrace, "Rust"),
        (
            "laptrace offline",
            Pass::Offline,
            Algorithm::LapTrace,
            "Rust",
        ),
        ("seed (Appendix B)", Pass::Live, Algorithm::Seed, "Rust"),
    ];
    let mut rows: Vec<Row> = Vec::new();
    for (name, mode, algorithm, note) in ours {
        if let Some(o) = &only {
            if !o.iter().any(|x| name.contains(x.as_str())) {
                continue;
            }
        }
        let mut row = Row {
            name: name.to_string(),
            per_trial: Vec::new(),
            samples: 0,
            seconds: 0.0,
            with_breaks: Vec::new(),
            note,
        };
        for trial in &trials {
            // Best of five: a busy machine (others compile here) only ever slows a run down.
            let mut best_s = f64::INFINITY;
            let mut out: Vec<Output> = Vec::new();
            for _ in 0..5 {
                let t0 = Instant::now();
                out = free::process_batch(&trial.imu, trial.dt_s, mode, algorithm, &settings);
                best_s = best_s.min(t0.elapsed().as_secs_f64());
            }
            row.seconds += best_s;
            row.samples += trial.imu.len();
            let quat: Vec<DQuat> = out.iter().map(|o| o.world_from_sensor).collect();
            let pos: Vec<DVec3> = out.iter().map(|o| o.position_m).collect();
            if let Some(d) = &dump {
                // Per sample: quaternion w, x, y, z, position x, y, z, rest 0/1; little-endian f64.
                let key = name.split_whitespace().collect::<Vec<_>>().join("_");
                let dir = d.join(key);
                std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                let mut bytes = Vec::with_capacity(out.len() * 64);
                for o in &out {
                    for v in o.to_array() {
                        bytes.extend_from_slice(&v.to_le_bytes());
                    }
                }
                let path = dir.join(format!("{}.f64", trial.name));
                std::fs::write(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
            }
            row.per_trial
                .push((trial.name.clone(), score(trial, &quat, Some(&pos))));
            row.with_breaks.push(trial.with_breaks());
        }
        rows.push(row);
    }

    if only.is_none() {
        // Reference for the position columns: a "tracker" whose position never leaves the
        // start (its orientation is not scored).
        let mut row = Row {
            name: "reference: position stays at the start".to_string(),
            per_trial: Vec::new(),
            samples: 0,
            seconds: f64::NAN,
            with_breaks: Vec::new(),
            note: "–",
        };
        for trial in &trials {
            let zeros = vec![DVec3::ZERO; trial.imu.len()];
            let mut s = score(trial, &trial.truth_quat, Some(&zeros));
            s.tilt_deg = f64::NAN;
            s.heading_deg = f64::NAN;
            s.total_deg = f64::NAN;
            s.shifted_tilt_deg = f64::NAN;
            s.shifted_total_deg = f64::NAN;
            row.per_trial.push((trial.name.clone(), s));
            row.with_breaks.push(trial.with_breaks());
        }
        rows.push(row);
    }
    if let Some(dir) = &peers_dir {
        rows.extend(peer_rows(dir, &trials)?);
    }

    if per_trial {
        for row in &rows {
            println!("\n{}", row.name);
            for (t, s) in &row.per_trial {
                println!(
                    "  {t:48} tilt {:6.3}  heading {:6.3}  total {:6.3}  pos {}",
                    s.tilt_deg,
                    s.heading_deg,
                    s.total_deg,
                    s.pos_rmse_m
                        .map(|p| format!("{:.3} m", p))
                        .unwrap_or_else(|| "-".into())
                );
            }
        }
    }
    print_table(&rows, trials.len());
    Ok(())
}

fn peer_rows(dir: &std::path::Path, trials: &[broad::Trial]) -> Result<Vec<Row>, String> {
    let timings_path = dir.join("timings.json");
    let timings: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&timings_path)
            .map_err(|e| format!("{}: {e}", timings_path.display()))?,
    )
    .map_err(|e| format!("{}: {e}", timings_path.display()))?;
    let algos = timings["algorithms"]
        .as_array()
        .ok_or_else(|| format!("{}: no `algorithms`", timings_path.display()))?;
    let mut rows = Vec::new();
    for a in algos {
        let name = a["name"].as_str().unwrap_or("?").to_string();
        let key = a["key"].as_str().unwrap_or("?").to_string();
        let mut row = Row {
            name,
            per_trial: Vec::new(),
            samples: a["samples"].as_u64().unwrap_or(0) as usize,
            seconds: a["seconds"].as_f64().unwrap_or(f64::NAN),
            with_breaks: Vec::new(),
            note: if a["native"].as_bool().unwrap_or(false) {
                "C/C++ via Python"
            } else {
                "Python loop"
            },
        };
        for trial in trials {
            let path = dir.join(&key).join(format!("{}.f64", trial.name));
            let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            if bytes.len() != trial.imu.len() * 32 {
                return Err(format!(
                    "{}: {} bytes, expected {} (4 f64 per sample)",
                    path.display(),
                    bytes.len(),
                    trial.imu.len() * 32
                ));
            }
            let f = |i: usize| f64::from_le_bytes(bytes[i * 8..i * 8 + 8].try_into().unwrap());
            let quat: Vec<DQuat> = (0..trial.imu.len())
                .map(|k| DQuat::from_xyzw(f(4 * k + 1), f(4 * k + 2), f(4 * k + 3), f(4 * k)))
                .collect();
            let pos = dedrifted_position_m(trial, &quat);
            row.per_trial
                .push((trial.name.clone(), score(trial, &quat, Some(&pos))));
            row.with_breaks.push(trial.with_breaks());
        }
        rows.push(row);
    }
    Ok(rows)
}

/// The free-mode baseline for a peer's orientation: strapdown integration with
/// gravity (the mean world-frame specific force) taken from the preceding rest, velocity
/// zeroed at rest, and a linear velocity de-drift across each motion so that it ends at
/// rest with zero velocity (Foxlin 2005, "Pedestrian tracking with shoe-mounted inertial
/// sensors", the de-drift that zero-velocity updates make possible). The rests are BROAD's
/// own (`!motion`), which favours the baseline.
fn dedrifted_position_m(trial: &broad::Trial, world_from_sensor: &[DQuat]) -> Vec<DVec3> {
    let acc_world: Vec<DVec3> = trial
        .imu
        .iter()
        .zip(world_from_sensor)
        .map(|(s, q)| *q * s.acc_m_s2)
        .collect();
    let n = acc_world.len();
    let at_rest = |i: usize| !trial.motion[i] || !acc_world[i].is_finite();
    let mut position_m = vec![DVec3::ZERO; n];
    let mut p = DVec3::ZERO;
    let mut gravity = DVec3::new(
        0.0,
        0.0,
        trial.imu.first().map_or(9.81, |s| s.acc_m_s2.length()),
    );
    let mut i = 0;
    while i < n {
        let start = i;
        if at_rest(i) {
            let mut sum = DVec3::ZERO;
            while i < n && at_rest(i) {
                if acc_world[i].is_finite() {
                    sum += acc_world[i];
                }
                position_m[i] = p;
                i += 1;
            }
            gravity = sum / (i - start) as f64;
            continue;
        }
        while i < n && !at_rest(i) {
            i += 1;
        }
        let mut v = vec![DVec3::ZERO; i - start + 1];
        for k in start..i {
            v[k - start + 1] = v[k - start] + (acc_world[k] - gravity) * trial.dt_s;
        }
        // A motion that runs to the end of the trial has no rest after it to de-drift to.
        if i < n {
            let v_end = v[i - start];
            let len = (i - start) as f64;
            for (k, vk) in v.iter_mut().enumerate() {
                *vk -= v_end * (k as f64 / len);
            }
        }
        for k in start..i {
            p += v[k - start + 1] * trial.dt_s;
            position_m[k] = p;
        }
    }
    position_m
}

fn print_table(rows: &[Row], n_trials: usize) {
    println!();
    println!(
        "BROAD, {n_trials} trials, 6D, motion samples, one heading offset removed per trial \
         (means over trials; position: accelerometer, free mode, after removing the start \
         and the heading offset)"
    );
    println!(
        "| algorithm | tilt (°) | heading (°) | total (°) | position RMSE, with_breaks median (cm) | \
         position, first 5 s of motion, median (cm) | samples/s | implementation |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut summary = BTreeMap::new();
    for row in rows {
        let n = row.per_trial.len().max(1) as f64;
        let mean =
            |f: &dyn Fn(&Score) -> f64| row.per_trial.iter().map(|(_, s)| f(s)).sum::<f64>() / n;
        let tilt = mean(&|s| s.tilt_deg);
        let heading = mean(&|s| s.heading_deg);
        let total = mean(&|s| s.total_deg);
        let mut pos: Vec<f64> = row
            .per_trial
            .iter()
            .zip(&row.with_breaks)
            .filter(|(_, &b)| b)
            .filter_map(|((_, s), _)| s.pos_rmse_m)
            .collect();
        let pos_txt = if pos.is_empty() {
            "–".to_string()
        } else {
            format!("{:.1}", 100.0 * median(&mut pos))
        };
        let mut p5: Vec<f64> = row
            .per_trial
            .iter()
            .flat_map(|(_, s)| s.pos_5s_m.iter().copied())
            .collect();
        let p5_txt = if p5.is_empty() {
            "–".to_string()
        } else {
            format!("{:.1}", 100.0 * median(&mut p5))
        };
        let rate = row.samples as f64 / row.seconds;
        let rate_txt = if !rate.is_finite() || row.samples == 0 {
            "–".to_string()
        } else if rate >= 1e6 {
            format!("{:.1} M", rate / 1e6)
        } else {
            format!("{:.0} k", rate / 1e3)
        };
        let deg = |v: f64| {
            if v.is_finite() {
                format!("{v:.3}")
            } else {
                "–".to_string()
            }
        };
        println!(
            "| {} | {} | {} | {} | {pos_txt} | {p5_txt} | {rate_txt} | {} |",
            row.name,
            deg(tilt),
            deg(heading),
            deg(total),
            row.note
        );
        summary.insert(row.name.clone(), (tilt, rate));
    }
    println!(
        "position of the peers (they give orientation only): their orientation, gravity from \
         the preceding rest, zero velocity at BROAD's rests and a linear velocity de-drift \
         between them (the issue's free-mode baseline)"
    );
    println!(
        "\nthe same, every orientation read {SHIFT_SAMPLES} samples ({:.2} ms) later \
         (the shared trials' IMU-to-reference lag, see core/benches/broad.rs):",
        SHIFT_SAMPLES * 3.5
    );
    println!("| algorithm | tilt (°) | total (°) |");
    println!("| --- | --- | --- |");
    for row in rows {
        let n = row.per_trial.len().max(1) as f64;
        let tilt = row
            .per_trial
            .iter()
            .map(|(_, s)| s.shifted_tilt_deg)
            .sum::<f64>()
            / n;
        let total = row
            .per_trial
            .iter()
            .map(|(_, s)| s.shifted_total_deg)
            .sum::<f64>()
            / n;
        if tilt.is_finite() {
            println!("| {} | {tilt:.3} | {total:.3} |", row.name);
        }
    }
    let live = summary.get("laptrace live").map(|v| v.1);
    let vqf = summary.get("VQF online (defaults)").map(|v| v.1);
    if let (Some(live), Some(vqf)) = (live, vqf) {
        println!(
            "\nthroughput: LapTrace live {:.1} M samples/s, VQF online (C++ via updateBatch) \
             {:.1} M samples/s: {:.1}× (best of five runs per trial each, same machine, same run)",
            live / 1e6,
            vqf / 1e6,
            live / vqf
        );
    }
}
