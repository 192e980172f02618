//! A recording's metrics, computed natively: each device's samples read as `laptrace process`
//! reads them ([`crate::tracking::process::read_raw`]), tracked offline in instrument mode
//! ([`laptrace_core::instrument::process_batch`], RTS-smoothed: the most accurate poses we
//! have), then measured by [`laptrace_core::metrics`] over the part after the pivot
//! calibration (pivoting about the port on purpose is not the task).
//!
//! Geometry per device: `shaft_axis` and `sensor_to_tip_m` from the session's device
//! settings (`devices[].geometry`) when given, else the bridge's instrument settings
//! (laptrace.toml's `shaft-axis`, `sensor-to-tip-m`, `[instrument.ID]`, or the `serve` flags,
//! as the tracking service reads them, at the time the metrics are computed), whose default
//! is the simulator's instrument (`x`, 0.40 m), also the web app's default. A failure (no initial rest, a calibration that did not converge, too short) is
//! kept as that instrument's `error` sentence; nothing here panics on a recording, and the
//! recording is only read.

use std::collections::BTreeSet;

use glam::DVec3;
use laptrace_core::instrument::{self, InstrumentPose};
use laptrace_core::metrics::{self, Dominant, Kinematics, MetricSettings, TrajectorySample};
use laptrace_core::protocol::{Decoder, Event, Message, ProfileId};
use laptrace_core::setup::DeviceSetup;

use super::{
    finite, Assessment, CalibrationSummary, GeometryUsed, InstrumentMetrics, InstrumentTraces,
    NamedValue, ASSESSMENT_VERSION, PATH_RATE_HZ,
};
use crate::tracking::process::{read_raw, time_step};
use crate::tracking::{InstrumentConfig, TrackingConfig};

/// Most points of a plotted time series (speed, depth) per instrument: a 10-minute session
/// at 10 Hz; longer ones are averaged over wider bins.
const MAX_PLOT_POINTS: usize = 6000;
/// Rate of the plotted time series, Hz (the metrics' 6 Hz low-pass leaves nothing above).
const PLOT_RATE_HZ: f64 = 10.0;

/// Device ids that have samples in `raw`, ascending.
fn device_ids(raw: &[u8]) -> BTreeSet<u8> {
    let mut ids = BTreeSet::new();
    Decoder::new().push(raw, |event| {
        if let Event::Message(Message::Sample(s)) = event {
            ids.insert(s.device_id);
        }
    });
    ids
}

/// The session's set-up of `device_id`, if the page sent one.
fn setup_of(devices: &[DeviceSetup], device_id: u8) -> Option<&DeviceSetup> {
    devices.iter().find(|d| d.device_id == device_id)
}

/// The geometry to track a device with: each of the session's values, else the bridge's
/// instrument settings (laptrace.toml, `serve` flags; by default the simulator's).
fn geometry(
    setup: Option<&DeviceSetup>,
    fallback: &InstrumentConfig,
) -> Result<GeometryUsed, String> {
    let given = setup.and_then(|s| s.geometry).unwrap_or_default();
    let used = given
        .over(&fallback.geometry())
        .map_err(|e| e.to_string())?;
    let bridge = if *fallback == InstrumentConfig::default() {
        "the simulator's instrument"
    } else {
        "laptrace.toml / serve flags"
    };
    let source = match (given.shaft_axis.is_some(), given.sensor_to_tip_m.is_some()) {
        (true, true) => "session".to_owned(),
        (false, false) => bridge.to_owned(),
        _ => format!("session and {bridge}"),
    };
    Ok(GeometryUsed {
        shaft_axis: used.shaft_axis.to_string(),
        sensor_to_tip_m: used.sensor_to_tip_m,
        source,
    })
}

/// `left`/`right` from the session's `hand`, else by position (two devices: the lower id is
/// the left hand, as the simulator's), else `instrument`; unique per session.
fn roles(ids: &[u8], devices: &[DeviceSetup]) -> Vec<String> {
    let hands: Vec<Option<String>> = ids
        .iter()
        .map(|&id| {
            setup_of(devices, id)
                .map(|m| m.hand.trim().to_ascii_lowercase())
                .filter(|h| h == "left" || h == "right")
        })
        .collect();
    let distinct: BTreeSet<&String> = hands.iter().flatten().collect();
    if hands.iter().all(Option::is_some) && distinct.len() == hands.len() {
        return hands.into_iter().flatten().collect();
    }
    match ids.len() {
        1 => vec!["instrument".to_owned()],
        2 => vec!["left".to_owned(), "right".to_owned()],
        _ => ids.iter().map(|id| format!("device {id}")).collect(),
    }
}

/// Everything about one recording; `raw` is only read. `instruments` gives the geometry of
/// devices the session's settings say nothing about.
pub fn assess(
    raw: &[u8],
    devices: &[DeviceSetup],
    fallbacks: &TrackingConfig,
    computed_at_us: i64,
) -> Assessment {
    let settings = MetricSettings::default();
    let ids: Vec<u8> = device_ids(raw).into_iter().collect();
    let roles = roles(&ids, devices);
    let mut instruments = Vec::new();
    let mut trajectories: Vec<(String, Vec<TrajectorySample>)> = Vec::new();
    for (&id, role) in ids.iter().zip(&roles) {
        let fallback = fallbacks.instrument(id);
        let (instrument, trajectory) = assess_device(raw, id, role, devices, fallback, &settings);
        if let Some(t) = trajectory {
            trajectories.push((role.clone(), t));
        }
        instruments.push(instrument);
    }
    let pair = pair(&trajectories, &settings);
    let error = if ids.is_empty() {
        Some(format!(
            "the recording has no samples ({} bytes): was a device streaming while it recorded?",
            raw.len()
        ))
    } else {
        None
    };
    Assessment {
        version: ASSESSMENT_VERSION,
        computed_at_us,
        raw_bytes: raw.len() as u64,
        error,
        instruments,
        pair,
        processing: processing_note(&settings),
    }
}

/// What was done before the numbers, for the report and the JSON export.
fn processing_note(s: &MetricSettings) -> String {
    format!(
        "instrument mode, offline (RTS-smoothed) tracker; the part after the pivot calibration; \
         zero-phase 2nd-order Butterworth low-pass at {} Hz before differentiating, on a {} Hz grid; \
         path length and depth path count a step only beyond a noise floor, {} standard deviations \
         of the recording's own white noise after that filter (estimated from second differences), \
         so that noise adds no path while the instrument is held still; \
         movements: tip speed above {} m/s until below {} m/s",
        s.lowpass_hz,
        s.working_rate_hz,
        s.path_noise_floor,
        s.movement_onset_m_s,
        s.movement_offset_m_s
    )
}

fn failed(
    device_id: u8,
    role: &str,
    geometry: Option<GeometryUsed>,
    why: String,
) -> InstrumentMetrics {
    InstrumentMetrics {
        device_id,
        role: role.to_owned(),
        geometry,
        calibration: None,
        samples: 0,
        samples_lost: 0,
        withdrawals: 0,
        out_of_port_s: 0.0,
        error: Some(why),
        metrics: Vec::new(),
        traces: None,
    }
}

fn assess_device(
    raw: &[u8],
    device_id: u8,
    role: &str,
    devices: &[DeviceSetup],
    fallback: &InstrumentConfig,
    settings: &MetricSettings,
) -> (InstrumentMetrics, Option<Vec<TrajectorySample>>) {
    let setup = setup_of(devices, device_id)
        .cloned()
        .unwrap_or_else(|| DeviceSetup::new(device_id));
    let geometry = match geometry(Some(&setup), fallback) {
        Ok(g) => g,
        Err(why) => return (failed(device_id, role, None, why), None),
    };
    let name = format!("device {device_id}");
    let rec = match read_raw(raw, &name, Some(device_id)) {
        Ok(rec) => rec,
        Err(e) => return (failed(device_id, role, Some(geometry), e.to_string()), None),
    };
    let step = time_step(&rec.times_s);
    let profile = rec.profile.unwrap_or(ProfileId::SeedAnalog);
    let tracker = match setup.instrument_settings(&fallback.geometry(), profile) {
        Ok(t) => t,
        Err(e) => return (failed(device_id, role, Some(geometry), e.to_string()), None),
    };
    let out = match instrument::process_batch(
        &rec.samples,
        step.median_s,
        &tracker,
        laptrace_core::Pass::Offline,
    ) {
        Ok(out) => out,
        Err(e) => {
            let why = format!("instrument tracking: {e}");
            let mut m = failed(device_id, role, Some(geometry), why);
            m.samples = rec.samples.len();
            m.samples_lost = rec.samples_lost;
            return (m, None);
        }
    };
    let c = out.calibration;
    let calibration = CalibrationSummary {
        sensor_to_pivot_m: c.sensor_to_pivot_m,
        sensor_to_pivot_sigma_m: c.sensor_to_pivot_sigma_m,
        depth_m: c.depth_m,
        mean_nis: c.mean_nis,
        ended_at_s: c.ended_at_s,
    };
    let (trajectory, withdrawals, out_of_port_s) =
        task_in_port(&rec.times_s, &out.samples, c.ended_at_s, step.median_s);
    let mut result = InstrumentMetrics {
        device_id,
        role: role.to_owned(),
        geometry: Some(geometry),
        calibration: Some(calibration),
        samples: rec.samples.len(),
        samples_lost: rec.samples_lost,
        withdrawals,
        out_of_port_s,
        error: None,
        metrics: Vec::new(),
        traces: None,
    };
    let kinematics = match metrics::kinematics(&trajectory, settings) {
        Ok(k) => k,
        Err(e) => {
            result.error = Some(format!(
                "metrics: {e} after the pivot calibration (ended at {:.1} s); record the task after calibrating",
                c.ended_at_s
            ));
            return (result, None);
        }
    };
    result.metrics = kinematics
        .metrics(settings)
        .named()
        .into_iter()
        .map(|(name, value)| NamedValue {
            name: name.to_owned(),
            value: finite(value),
        })
        .collect();
    result.traces = Some(traces(&kinematics));
    (result, Some(trajectory))
}

/// The task: tracked poses after the calibration ended (`ended_at_s`), in the port; with
/// the withdrawals and the time out of the port. The time out is cut out (later samples
/// move back by it), so neither the straight line from where the tip left to where it came
/// back nor the time away count in any metric.
fn task_in_port(
    times_s: &[f64],
    poses: &[InstrumentPose],
    ended_at_s: f64,
    dt_s: f64,
) -> (Vec<TrajectorySample>, u32, f64) {
    let task = times_s
        .iter()
        .zip(poses)
        .filter(|(t, p)| p.tracking && **t > ended_at_s);
    let (mut trajectory, mut withdrawals, mut out_of_port_s) = (Vec::new(), 0u32, 0.0);
    let mut last_in: Option<f64> = None;
    let mut was_in = true;
    let mut last_t_s = None;
    for (&t_s, p) in task {
        last_t_s = Some(t_s);
        if !p.in_port {
            withdrawals += u32::from(was_in);
            was_in = false;
            continue;
        }
        if !was_in {
            if let Some(last) = last_in {
                out_of_port_s += t_s - last - dt_s;
            }
            was_in = true;
        }
        last_in = Some(t_s);
        trajectory.push(TrajectorySample {
            t_s: t_s - out_of_port_s,
            tip_m: p.tip_m,
            depth_m: p.depth_m,
            shaft_unit: p.tip_m.normalize_or_zero(),
        });
    }
    if let (false, Some(last), Some(end)) = (was_in, last_in, last_t_s) {
        // Still out at the end of the recording.
        out_of_port_s += end - last;
    }
    (trajectory, withdrawals, out_of_port_s)
}

/// Averages of `values` over bins of `bin` points.
fn binned(values: impl Iterator<Item = f64>, bin: usize) -> Vec<f32> {
    let values: Vec<f64> = values.collect();
    values
        .chunks(bin.max(1))
        .map(|c| (c.iter().sum::<f64>() / c.len() as f64) as f32)
        .collect()
}

/// What the report plots: speed and depth over time, idle periods, the tip path.
fn traces(k: &Kinematics) -> InstrumentTraces {
    let n = k.len();
    let per_plot = ((1.0 / (PLOT_RATE_HZ * k.dt_s)).round() as usize).max(1);
    let bin = per_plot.max(n.div_ceil(MAX_PLOT_POINTS));
    let (t0, t1) = k.task_span();
    let idle_s: Vec<[f64; 2]> = k
        .movements
        .windows(2)
        .map(|w| [k.time_s(w[0].active.1), k.time_s(w[1].active.0)])
        .filter(|[a, b]| b > a)
        .collect();
    let per_path = ((1.0 / (PATH_RATE_HZ * k.dt_s)).round() as usize).max(1);
    let path: Vec<DVec3> = k.tip_m.iter().step_by(per_path).copied().collect();
    InstrumentTraces {
        t0_s: k.t0_s,
        plot_dt_s: bin as f64 * k.dt_s,
        speed_m_s: binned(k.speed_m_s.iter().copied(), bin),
        depth_m: binned(k.depth_m.iter().copied(), bin),
        idle_s,
        task_span_s: [k.time_s(t0), k.time_s(t1.min(n.saturating_sub(1)))],
        path_dt_s: per_path as f64 * k.dt_s,
        tip_m: path
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
    }
}

/// The pair's metrics, when there are a left and a right instrument. The tips'
/// distance is left out: each instrument's world has its own pivot and heading.
fn pair(
    trajectories: &[(String, Vec<TrajectorySample>)],
    settings: &MetricSettings,
) -> Vec<NamedValue> {
    let find = |role: &str| trajectories.iter().find(|(r, _)| r == role).map(|(_, t)| t);
    let (Some(left), Some(right)) = (find("left"), find("right")) else {
        return Vec::new();
    };
    match metrics::pair_metrics(left, right, Dominant::Right, settings) {
        Ok(p) => p
            .named()
            .into_iter()
            .filter(|(name, _)| *name != "mean_tip_distance_m")
            .map(|(name, value)| NamedValue {
                name: name.to_owned(),
                value: finite(value),
            })
            .collect(),
        Err(_) => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::instrument::ShaftAxis;
    use serde_json::json;

    fn setup(v: serde_json::Value) -> DeviceSetup {
        serde_json::from_value(v).unwrap()
    }

    fn setups(v: serde_json::Value) -> Vec<DeviceSetup> {
        serde_json::from_value(v).unwrap()
    }

    #[test]
    fn the_time_out_of_the_port_is_cut_out_of_the_task() {
        // 10 ms samples along x at 1 m/s; out of the port from 1.00 to 1.49 s, and again
        // from 2.50 s to the end. Calibrated at 0.2 s.
        let dt = 0.01;
        let times: Vec<f64> = (0..300).map(|i| i as f64 * dt).collect();
        let poses: Vec<InstrumentPose> = times
            .iter()
            .map(|&t| InstrumentPose {
                index: 0,
                world_from_sensor: glam::DQuat::IDENTITY,
                tip_m: DVec3::new(t, 0.0, -0.1),
                depth_m: 0.1,
                sensor_position_m: DVec3::ZERO,
                at_rest: false,
                tracking: true,
                in_port: !((1.0..1.495).contains(&t) || t >= 2.495),
            })
            .collect();
        let (task, withdrawals, out_s) = task_in_port(&times, &poses, 0.2, dt);
        assert_eq!(withdrawals, 2);
        // 50 samples out in the middle, 50 at the end (the last one in is at 2.49 s).
        assert!((out_s - 1.0).abs() < 1e-9, "{out_s}");
        assert_eq!(task.len(), 300 - 21 - 100);
        // Time runs on without a hole: the sample after the first withdrawal follows the
        // one before it by one step.
        let gap = task
            .windows(2)
            .map(|w| w[1].t_s - w[0].t_s)
            .fold(0.0, f64::max);
        assert!((gap - dt).abs() < 1e-9, "{gap}");
    }

    #[test]
    fn geometry_from_the_session_or_the_simulators() {
        let sim = InstrumentConfig::default();
        let g = geometry(None, &sim).unwrap();
        assert_eq!((g.shaft_axis.as_str(), g.sensor_to_tip_m), ("x", 0.40));
        assert_eq!(g.source, "the simulator's instrument");
        let meta = setup(
            json!({"device_id": 0, "geometry": {"shaft_axis": "-y", "sensor_to_tip_m": 0.35}}),
        );
        let g = geometry(Some(&meta), &sim).unwrap();
        assert_eq!(
            (g.shaft_axis.as_str(), g.sensor_to_tip_m, g.source.as_str()),
            ("-y", 0.35, "session")
        );
        // The page's usual settings name only the length: the axis comes from the bridge.
        let file = InstrumentConfig {
            shaft_axis: ShaftAxis::NegZ,
            ..InstrumentConfig::default()
        };
        let only_length = setup(json!({"device_id": 0, "geometry": {"sensor_to_tip_m": 0.38}}));
        let g = geometry(Some(&only_length), &file).unwrap();
        assert_eq!((g.shaft_axis.as_str(), g.sensor_to_tip_m), ("-z", 0.38));
        assert_eq!(g.source, "session and laptrace.toml / serve flags");
        // A length out of range (an old row; new sessions are checked when they start).
        let bad = setup(json!({"device_id": 0, "geometry": {"sensor_to_tip_m": -1.0}}));
        let why = geometry(Some(&bad), &sim).unwrap_err();
        assert!(
            why.contains("sensor_to_tip_m") && why.contains("0.1-0.7 m"),
            "{why}"
        );
    }

    #[test]
    fn roles_from_hands_or_order() {
        let none = setups(json!([]));
        assert_eq!(roles(&[0, 1], &none), ["left", "right"]);
        assert_eq!(roles(&[3], &none), ["instrument"]);
        let swapped =
            setups(json!([{"device_id": 0, "hand": "Right"}, {"device_id": 1, "hand": "left"}]));
        assert_eq!(roles(&[0, 1], &swapped), ["right", "left"]);
        let twice =
            setups(json!([{"device_id": 0, "hand": "right"}, {"device_id": 1, "hand": "right"}]));
        assert_eq!(roles(&[0, 1], &twice), ["left", "right"]);
    }

    #[test]
    fn an_empty_recording_is_a_reason_not_a_panic() {
        let a = assess(&[], &[], &TrackingConfig::default(), 0);
        assert!(a.error.unwrap().contains("no samples"));
        assert!(a.instruments.is_empty());
    }
}
