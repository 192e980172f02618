//! What a report shows: each metric next to the expert reference of the session's task, in
//! numbers and in a plain sentence; the aligned distance to the closest expert session and
//! its path overlaid; the trainee's progress over sessions.
//!
//! - **Reference.** The expert sessions of the same task (case-insensitive, the session
//!   itself left out), instrument by instrument matched by role (`left`, `right`, ...):
//!   median, min, max and n of each metric.
//! - **Direction.** Whether less is better (time, path, jerk, idle time, ...), more is
//!   better (economy of motion, LDLJ, SPARC, mean speed), or neither (volumes,
//!   accelerations, handedness): [`metric_info`]. The literature's direction, where it
//!   states one (Oropesa et al. 2013; Chmarra et al. 2007; Balasubramanian et al. 2015).
//! - **Sentence.** A ratio to the median for positive quantities ("your tip path was 2.1×
//!   the expert median"), a difference for the log measures whose sign carries meaning
//!   (LDLJ, SPARC); within 5 % is "about the same".
//! - **Closest expert.** [`laptrace_core::compare::align`] of this instrument's tip path
//!   against each expert session's (heading removed, dynamic time warping), at most
//!   [`MAX_EXPERTS_ALIGNED`] of the newest; the closest gives `dtw_distance_m`, the overlay
//!   (its path turned by the found heading) and the warping pairs, downsampled.

use laptrace_core::compare::{self, CompareSettings, TimedPath};
use serde::{Deserialize, Serialize};

use glam::{DQuat, DVec3};

use super::{finite, Assessment, CalibrationSummary, GeometryUsed, InstrumentTraces, NamedValue};
use crate::store::{SessionView, StoredAssessment};

/// Expert sessions aligned at most per report (DTW of a 5-minute pair is ~0.1 s).
pub const MAX_EXPERTS_ALIGNED: usize = 20;
/// Warping pairs kept in a report: all of a 20-minute session's at the path's 5 Hz
/// ([`super::PATH_RATE_HZ`]), so the replay's expert cursor follows every one.
pub const MAX_PAIRS: usize = 6000;
/// Points of an overlaid expert path kept in a report: a 20-minute session at 5 Hz.
pub const MAX_OVERLAY_POINTS: usize = 6000;

/// Which way is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Less is better.
    Lower,
    /// More is better.
    Higher,
    /// Neither: shown for the instructor's reading.
    Neutral,
}

/// How a metric is shown.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MetricInfo {
    /// In a sentence ("tip path length").
    pub label: &'static str,
    /// Unit shown.
    pub unit: &'static str,
    /// Shown value = SI value × this.
    pub scale: f64,
    /// Which way is better.
    pub direction: Direction,
    /// A ratio makes sense (a positive quantity); else a difference is said.
    pub ratio: bool,
}

impl MetricInfo {
    /// The label a table or a progress chart shows: `metric` for an unknown name.
    fn shown_label(&self) -> &'static str {
        if self.label.is_empty() {
            "metric"
        } else {
            self.label
        }
    }
}

/// How metric `name` is shown; unknown names are neutral, unscaled.
pub fn metric_info(name: &str) -> MetricInfo {
    use Direction::{Higher, Lower, Neutral};
    let m = |label, unit, scale, direction, ratio| MetricInfo {
        label,
        unit,
        scale,
        direction,
        ratio,
    };
    match name {
        "duration_s" => m("time tracked after calibration", "s", 1.0, Neutral, true),
        "task_time_s" => m("task time", "s", 1.0, Lower, true),
        "path_length_m" => m("tip path length", "m", 1.0, Lower, true),
        "depth_path_m" => m("depth path (along the shaft)", "m", 1.0, Lower, true),
        "angular_path_rad" => m("angular path of the shaft", "rad", 1.0, Lower, true),
        "economy_of_motion" => m("economy of motion", "", 1.0, Higher, true),
        "economy_of_volume" => m("economy of volume", "", 1.0, Neutral, true),
        "mean_speed_m_s" => m("mean tip speed", "mm/s", 1e3, Higher, true),
        "peak_speed_m_s" => m("peak tip speed", "mm/s", 1e3, Neutral, true),
        "mean_acceleration_m_s2" => m("mean acceleration", "m/s²", 1.0, Neutral, true),
        "peak_acceleration_m_s2" => m("peak acceleration", "m/s²", 1.0, Neutral, true),
        "normalized_jerk" => m("normalised jerk", "", 1.0, Lower, true),
        "ldlj" => m("log dimensionless jerk (LDLJ)", "", 1.0, Higher, false),
        "sparc" => m("spectral arc length (SPARC)", "", 1.0, Higher, false),
        "idle_time_s" => m("idle time", "s", 1.0, Lower, true),
        "movements" => m("number of movements", "", 1.0, Lower, true),
        "working_volume_hull_m3" => m("working volume (convex hull)", "cm³", 1e6, Neutral, true),
        "working_volume_ellipsoid95_m3" => {
            m("working volume (95 % ellipsoid)", "cm³", 1e6, Neutral, true)
        }
        "speed_events" => m("extreme-speed events", "", 1.0, Lower, true),
        "acceleration_events" => m("extreme-acceleration events", "", 1.0, Lower, true),
        "dtw_distance_m" => m(
            "aligned distance to the closest expert (DTW)",
            "mm",
            1e3,
            Lower,
            true,
        ),
        "speed_correlation" => m("left/right speed correlation", "", 1.0, Neutral, false),
        "handedness_ratio" => m("handedness (right/left path)", "", 1.0, Neutral, true),
        _ => m("", "", 1.0, Neutral, false),
    }
}

/// The expert reference of one metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reference {
    /// Expert sessions with a value.
    pub n: usize,
    /// Their median.
    pub median: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl Reference {
    /// The reference of `values` (non-finite ones left out); `None` when none is left.
    pub fn of(mut values: Vec<f64>) -> Option<Self> {
        values.retain(|v| v.is_finite());
        if values.is_empty() {
            return None;
        }
        values.sort_by(f64::total_cmp);
        let n = values.len();
        let median = if n % 2 == 1 {
            values[n / 2]
        } else {
            0.5 * (values[n / 2 - 1] + values[n / 2])
        };
        Some(Self {
            n,
            median,
            min: values[0],
            max: values[n - 1],
        })
    }
}

/// One metric as a report shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricView {
    /// snake_case name with the unit.
    pub name: String,
    /// Words.
    pub label: &'static str,
    /// Unit shown in the table (values here stay SI).
    pub unit: &'static str,
    /// Shown value = SI × scale.
    pub scale: f64,
    /// Which way is better.
    pub direction: Direction,
    /// This session's value, SI.
    pub value: Option<f64>,
    /// The expert reference, SI.
    pub reference: Option<Reference>,
    /// `value / median` when both are positive and a ratio makes sense.
    pub ratio: Option<f64>,
    /// `better`, `worse`, `similar` or `neutral` (no direction); `None` without a
    /// reference.
    pub verdict: Option<&'static str>,
    /// The plain sentence.
    pub sentence: String,
}

/// `x` in the metric's display unit, with 3 significant digits (integers as such).
pub fn format_value(info: &MetricInfo, x: f64) -> String {
    let v = x * info.scale;
    let text = if info.unit.is_empty() && v == v.trunc() && v.abs() < 1e6 {
        format!("{v:.0}")
    } else {
        let digits = if v.abs() >= 100.0 {
            0
        } else if v.abs() >= 10.0 {
            1
        } else if v.abs() >= 1.0 {
            2
        } else {
            3
        };
        format!("{v:.digits$}")
    };
    let text = text.replace('-', "−");
    if info.unit.is_empty() {
        text
    } else {
        format!("{text} {}", info.unit)
    }
}

/// The verdict and the sentence for `value` against `reference`.
pub fn sentence(
    name: &str,
    value: Option<f64>,
    reference: Option<&Reference>,
) -> (Option<f64>, Option<&'static str>, String) {
    let info = metric_info(name);
    let label = if info.label.is_empty() {
        name
    } else {
        info.label
    };
    let Some(value) = value else {
        return (
            None,
            None,
            format!("No {label}: undefined for this session."),
        );
    };
    let Some(r) = reference else {
        return (
            None,
            None,
            "No expert sessions of this task yet: record one with “expert reference” ticked."
                .to_owned(),
        );
    };
    let ratio = (info.ratio && value > 0.0 && r.median > 0.0).then(|| value / r.median);
    // +1: more than the experts, −1: less, 0: within 5 % of the median.
    let (relation, comparison) = match ratio {
        Some(q) => {
            let side = if q > 1.05 {
                1
            } else if q < 0.95 {
                -1
            } else {
                0
            };
            (side, format!("{q:.1}× the expert median"))
        }
        None => {
            let d = value - r.median;
            let tolerance = 0.05 * r.median.abs().max(1e-12);
            let side = if d > tolerance {
                1
            } else if d < -tolerance {
                -1
            } else {
                0
            };
            let amount = format_value(&info, d.abs());
            let where_ = if d >= 0.0 { "above" } else { "below" };
            (side, format!("{amount} {where_} the expert median"))
        }
    };
    let verdict = match (info.direction, relation) {
        (Direction::Neutral, _) => "neutral",
        (_, 0) => "similar",
        (Direction::Lower, 1) | (Direction::Higher, -1) => "worse",
        _ => "better",
    };
    let range = if r.n == 1 {
        "one expert session so far".to_owned()
    } else if value >= r.min && value <= r.max {
        "within the experts' range".to_owned()
    } else {
        format!(
            "outside the experts' range ({} to {})",
            format_value(&info, r.min),
            format_value(&info, r.max)
        )
    };
    let judgement = match verdict {
        "better" => " — better",
        "worse" => " — worse",
        "similar" => " — about the same",
        _ => "",
    };
    let (comparison, judgement) = if relation == 0 {
        ("within 5 % of the expert median".to_owned(), "")
    } else {
        (comparison, judgement)
    };
    (
        ratio,
        Some(verdict),
        format!("Your {label} was {comparison}{judgement}; {range}."),
    )
}

fn view_of(name: &str, value: Option<f64>, reference: Option<Reference>) -> MetricView {
    let info = metric_info(name);
    let (ratio, verdict, sentence) = sentence(name, value, reference.as_ref());
    MetricView {
        name: name.to_owned(),
        label: info.shown_label(),
        unit: info.unit,
        scale: info.scale,
        direction: info.direction,
        value,
        reference,
        ratio,
        verdict,
        sentence,
    }
}

/// Who reads the report: the lab (everything) or a share link (this session only: no
/// notes, no other session's id or name, no progress over other sessions).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Viewer {
    /// The lab's own page or API.
    Lab,
    /// A share link's holder.
    Shared,
}

/// The closest expert's path and the alignment to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Overlay {
    /// The expert session (lab view only).
    pub session_id: Option<String>,
    /// Its trainee's name (lab view only).
    pub trainee: Option<String>,
    /// Mean distance between aligned points, metres.
    pub dtw_distance_m: f64,
    /// Rotation about Z applied to the expert's path, radians.
    pub heading_rad: f64,
    /// Expert sessions compared.
    pub experts_compared: usize,
    /// Warping pairs `[t_trainee_s, t_expert_s]`, downsampled to at most `MAX_PAIRS`.
    pub pairs_s: Vec<[f64; 2]>,
    /// The expert's tip path turned by `heading_rad` (in this session's frame), metres,
    /// at most `MAX_OVERLAY_POINTS`.
    pub tip_m: Vec<[f32; 3]>,
    /// The time of each point of `tip_m` on the expert's clock (the second column of
    /// `pairs_s`), seconds: what the browser's synchronised replay moves the expert's
    /// cursor along.
    pub time_s: Vec<f64>,
}

/// One instrument in a report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InstrumentView {
    /// Device id.
    pub device_id: u8,
    /// Role (`left`, ...).
    pub role: String,
    /// Geometry tracked with.
    pub geometry: Option<GeometryUsed>,
    /// The calibration.
    pub calibration: Option<CalibrationSummary>,
    /// Why there are no metrics.
    pub error: Option<String>,
    /// Times the instrument was withdrawn from its port during the task.
    pub withdrawals: u32,
    /// Time out of the port during the task, seconds (left out of the metrics).
    pub out_of_port_s: f64,
    /// The metrics with the reference, then `dtw_distance_m`.
    pub metrics: Vec<MetricView>,
    /// The closest expert.
    pub expert: Option<Overlay>,
    /// What is plotted.
    pub traces: Option<InstrumentTraces>,
}

impl InstrumentView {
    /// "Withdrawn 2 times, 7.5 s out of the port (left out of the metrics)." when it was
    /// withdrawn at all.
    pub fn withdrawals_sentence(&self) -> Option<String> {
        withdrawals_sentence(self.withdrawals, self.out_of_port_s)
    }
}

/// "Withdrawn 1 time, 4.0 s out of the port (left out of the metrics)." for `withdrawals`
/// > 0, else none.
pub fn withdrawals_sentence(withdrawals: u32, out_of_port_s: f64) -> Option<String> {
    (withdrawals > 0).then(|| {
        format!(
            "Withdrawn {withdrawals} time{}, {:.1} s out of the port (left out of the metrics).",
            if withdrawals == 1 { "" } else { "s" },
            if out_of_port_s.is_finite() {
                out_of_port_s.max(0.0)
            } else {
                0.0
            }
        )
    })
}

/// A trainee's sessions' values of one metric.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProgressSeries {
    /// Instrument role.
    pub role: String,
    /// Metric name.
    pub name: String,
    /// Words.
    pub label: &'static str,
    /// Unit shown (values stay SI).
    pub unit: &'static str,
    /// Shown = SI × scale.
    pub scale: f64,
    /// Which way is better.
    pub direction: Direction,
    /// One per session, oldest first.
    pub points: Vec<ProgressPoint>,
}

/// One session's value in a progress series.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProgressPoint {
    /// The session.
    pub session_id: String,
    /// When it started, µs since the Unix epoch.
    pub started_at_us: i64,
    /// The value, SI (`None`: undefined or failed).
    pub value: Option<f64>,
}

/// A trainee's progress.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Progress {
    /// The trainee, as asked.
    pub trainee: String,
    /// The task, if one was asked.
    pub task: Option<String>,
    /// Sessions counted.
    pub sessions: usize,
    /// Per role and metric.
    pub series: Vec<ProgressSeries>,
}

/// Everything a report shows (what `/api/sessions/{id}/assessment` answers).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The session (without notes for a share link).
    pub session: SessionView,
    /// Why there is nothing.
    pub error: Option<String>,
    /// The processing, in words.
    pub processing: String,
    /// When the metrics were computed, µs since the Unix epoch.
    pub computed_at_us: i64,
    /// Expert sessions of this task with metrics.
    pub expert_sessions: usize,
    /// Per instrument.
    pub instruments: Vec<InstrumentView>,
    /// The pair's metrics.
    pub pair: Vec<MetricView>,
    /// The trainee's progress on this task (lab view, when there are earlier sessions).
    pub progress: Option<Progress>,
}

/// Plot traces by device id, as stored.
pub type StoredTraces = Vec<(u8, InstrumentTraces)>;

fn parse(stored: &StoredAssessment) -> Option<Assessment> {
    serde_json::from_str(&stored.metrics_json).ok()
}

fn downsample<T: Copy>(items: &[T], max: usize) -> Vec<T> {
    if items.len() <= max || max < 2 {
        return items.to_vec();
    }
    (0..max)
        .map(|k| items[k * (items.len() - 1) / (max - 1)])
        .collect()
}

fn points(tip_m: &[[f32; 3]]) -> Vec<DVec3> {
    tip_m
        .iter()
        .map(|p| DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect()
}

/// The expert (of `experts`, with their traces) closest to `mine` by DTW distance, with
/// its id and name (a share link's report leaves them out: [`Overlay::for_viewer`]).
fn closest_expert(
    mine: &InstrumentTraces,
    experts: &[(&StoredAssessment, InstrumentTraces)],
) -> Option<Overlay> {
    let (ta, pa) = (mine.path_times_s(), points(&mine.tip_m));
    let a = TimedPath {
        time_s: &ta,
        tip_m: &pa,
    };
    let mut best: Option<(compare::Alignment, usize)> = None;
    for (k, (_, t)) in experts.iter().enumerate() {
        let (tb, pb) = (t.path_times_s(), points(&t.tip_m));
        let b = TimedPath {
            time_s: &tb,
            tip_m: &pb,
        };
        if let Ok(al) = compare::align(a, b, &CompareSettings::default()) {
            if best
                .as_ref()
                .is_none_or(|(b, _)| al.distance_m < b.distance_m)
            {
                best = Some((al, k));
            }
        }
    }
    let (al, k) = best?;
    let (stored, traces) = &experts[k];
    let turn = DQuat::from_rotation_z(al.heading_rad);
    let turned: Vec<([f32; 3], f64)> = points(&traces.tip_m)
        .into_iter()
        .zip(traces.path_times_s())
        .map(|(p, t_s)| {
            let q = turn * p;
            ([q.x as f32, q.y as f32, q.z as f32], t_s)
        })
        .collect();
    let (tip_m, time_s) = downsample(&turned, MAX_OVERLAY_POINTS).into_iter().unzip();
    let pairs: Vec<[f64; 2]> = al.pairs_s.iter().map(|&(a, b)| [a, b]).collect();
    Some(Overlay {
        session_id: Some(stored.session.id.as_str().to_owned()),
        trainee: Some(stored.session.trainee.clone()),
        dtw_distance_m: al.distance_m,
        heading_rad: al.heading_rad,
        experts_compared: experts.len(),
        pairs_s: downsample(&pairs, MAX_PAIRS),
        tip_m,
        time_s,
    })
}

impl Overlay {
    /// The overlay as `viewer` may see it: a share link's holder learns no other
    /// session's id or trainee.
    #[must_use]
    pub fn for_viewer(mut self, viewer: Viewer) -> Self {
        if viewer != Viewer::Lab {
            self.session_id = None;
            self.trainee = None;
        }
        self
    }
}

/// A session's alignment with the closest expert, per instrument role: computed once by
/// the assessor (DTW against up to 20 experts is seconds of CPU for long sessions) and
/// stored with the expert set it was computed against, so every report reads it, and it
/// is computed again only when that set changes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// [`experts_key`] of the experts it was computed against.
    pub experts_key: String,
    /// The closest expert of each instrument role that has one.
    pub by_role: Vec<(String, Overlay)>,
}

/// Names the expert set a comparison is computed against: the ids of the experts aligned
/// (the newest `MAX_EXPERTS_ALIGNED` (20) of the task, newest first). A session closed,
/// deleted or restored as an expert of the task changes it.
pub fn experts_key(experts: &[StoredAssessment]) -> String {
    key_of_ids(experts.iter().map(|e| e.session.id.as_str()))
}

/// [`experts_key`] from the experts' session ids, newest first: the first
/// `MAX_EXPERTS_ALIGNED` of them, comma-joined.
fn key_of_ids<'a>(ids: impl Iterator<Item = &'a str>) -> String {
    ids.take(MAX_EXPERTS_ALIGNED).collect::<Vec<_>>().join(",")
}

/// Aligns each instrument of `assessment` (with its traces) with the closest of `experts`
/// (the task's, newest first, with their traces) of the same role.
pub fn compare_with_experts(
    assessment: &Assessment,
    experts: &[(StoredAssessment, StoredTraces)],
) -> Comparison {
    let parsed: Vec<(&StoredAssessment, Assessment, &StoredTraces)> = experts
        .iter()
        .take(MAX_EXPERTS_ALIGNED)
        .filter_map(|(s, t)| parse(s).map(|a| (s, a, t)))
        .collect();
    let by_role = assessment
        .instruments
        .iter()
        .filter_map(|inst| {
            let expert_traces: Vec<(&StoredAssessment, InstrumentTraces)> = parsed
                .iter()
                .filter_map(|(s, a, traces)| {
                    let id = a.instrument(&inst.role)?.device_id;
                    let t = traces.iter().find(|(d, _)| *d == id)?;
                    Some((*s, t.1.clone()))
                })
                .collect();
            let overlay = closest_expert(inst.traces.as_ref()?, &expert_traces)?;
            Some((inst.role.clone(), overlay))
        })
        .collect();
    Comparison {
        experts_key: key_of_ids(experts.iter().map(|(s, _)| s.session.id.as_str())),
        by_role,
    }
}

/// The report of `assessment` (with its traces) against `experts` (the task's expert
/// sessions, newest first) and its stored `comparison` with the closest of them. `session`
/// is the session as the viewer may see it; `progress` is attached as given.
pub fn build_report(
    session: SessionView,
    assessment: &Assessment,
    experts: &[StoredAssessment],
    comparison: &Comparison,
    progress: Option<Progress>,
    viewer: Viewer,
) -> Report {
    let parsed: Vec<(&StoredAssessment, Assessment)> = experts
        .iter()
        .filter_map(|s| parse(s).map(|a| (s, a)))
        .collect();
    let instruments = assessment
        .instruments
        .iter()
        .map(|inst| {
            let peers: Vec<(&StoredAssessment, &super::InstrumentMetrics)> = parsed
                .iter()
                .filter_map(|(s, a)| a.instrument(&inst.role).map(|i| (*s, i)))
                .filter(|(_, i)| i.error.is_none())
                .collect();
            let mut metrics: Vec<MetricView> = inst
                .metrics
                .iter()
                .map(|m| {
                    let values = peers.iter().filter_map(|(_, i)| i.value(&m.name)).collect();
                    view_of(&m.name, m.value, Reference::of(values))
                })
                .collect();
            let expert = comparison
                .by_role
                .iter()
                .find(|(role, _)| *role == inst.role)
                .map(|(_, o)| o.clone().for_viewer(viewer));
            if inst.error.is_none() {
                let dtw = expert.as_ref().map(|o| o.dtw_distance_m);
                let mut v = view_of("dtw_distance_m", dtw, None);
                v.sentence = match &expert {
                    Some(o) => format!(
                        "Mean distance to the closest of {} expert sessions after aligning heading and pace: {}.",
                        o.experts_compared,
                        format_value(&metric_info("dtw_distance_m"), o.dtw_distance_m)
                    ),
                    None => "No expert session of this task to align with yet.".to_owned(),
                };
                metrics.push(v);
            }
            InstrumentView {
                device_id: inst.device_id,
                role: inst.role.clone(),
                geometry: inst.geometry.clone(),
                calibration: inst.calibration,
                error: inst.error.clone(),
                withdrawals: inst.withdrawals,
                out_of_port_s: inst.out_of_port_s,
                metrics,
                expert,
                traces: inst.traces.clone(),
            }
        })
        .collect();
    let pair = assessment
        .pair
        .iter()
        .map(|m| {
            let values = parsed
                .iter()
                .filter_map(|(_, a)| a.pair.iter().find(|p| p.name == m.name)?.value)
                .collect();
            view_of(&m.name, m.value, Reference::of(values))
        })
        .collect();
    Report {
        session,
        error: assessment.error.clone(),
        processing: assessment.processing.clone(),
        computed_at_us: assessment.computed_at_us,
        expert_sessions: parsed.len(),
        instruments,
        pair,
        progress,
    }
}

/// A trainee's progress over `sessions` (theirs, oldest first): per role and metric, one
/// point per session that has the instrument.
pub fn progress(trainee: &str, task: Option<&str>, sessions: &[StoredAssessment]) -> Progress {
    let parsed: Vec<(&StoredAssessment, Assessment)> = sessions
        .iter()
        .filter_map(|s| parse(s).map(|a| (s, a)))
        .collect();
    let mut series: Vec<ProgressSeries> = Vec::new();
    for (stored, a) in &parsed {
        let named = a.instruments.iter().flat_map(|i| {
            i.metrics
                .iter()
                .map(move |m| (i.role.clone(), m.name.clone(), m.value))
        });
        let pair = a
            .pair
            .iter()
            .map(|m: &NamedValue| ("pair".to_owned(), m.name.clone(), m.value));
        for (role, name, value) in named.chain(pair) {
            let point = ProgressPoint {
                session_id: stored.session.id.as_str().to_owned(),
                started_at_us: stored.session.started_at_us,
                value: value.and_then(finite),
            };
            match series.iter_mut().find(|s| s.role == role && s.name == name) {
                Some(s) => s.points.push(point),
                None => {
                    let info = metric_info(&name);
                    series.push(ProgressSeries {
                        role,
                        label: info.shown_label(),
                        unit: info.unit,
                        scale: info.scale,
                        direction: info.direction,
                        name,
                        points: vec![point],
                    });
                }
            }
        }
    }
    Progress {
        trainee: trainee.to_owned(),
        task: task.map(str::to_owned),
        sessions: parsed.len(),
        series,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn withdrawals_are_said_only_when_there_were_some() {
        assert_eq!(withdrawals_sentence(0, 0.0), None);
        assert_eq!(
            withdrawals_sentence(1, 4.04).as_deref(),
            Some("Withdrawn 1 time, 4.0 s out of the port (left out of the metrics).")
        );
        assert_eq!(
            withdrawals_sentence(3, 12.25).as_deref(),
            Some("Withdrawn 3 times, 12.2 s out of the port (left out of the metrics).")
        );
        assert_eq!(
            withdrawals_sentence(2, f64::NAN).as_deref(),
            Some("Withdrawn 2 times, 0.0 s out of the port (left out of the metrics).")
        );
    }

    fn reference(values: &[f64]) -> Reference {
        Reference::of(values.to_vec()).unwrap()
    }

    #[test]
    fn median_range_and_n() {
        let r = reference(&[3.0, 1.0, f64::NAN, 2.0, 10.0]);
        assert_eq!((r.n, r.median, r.min, r.max), (4, 2.5, 1.0, 10.0));
        assert!(Reference::of(vec![f64::NAN]).is_none());
    }

    #[test]
    fn the_sentence_follows_the_ratio_and_the_direction() {
        let r = reference(&[1.0, 1.2, 1.4]);
        let (ratio, verdict, text) = sentence("path_length_m", Some(2.52), Some(&r));
        assert!((ratio.unwrap() - 2.1).abs() < 1e-9);
        assert_eq!(verdict, Some("worse"));
        assert_eq!(
            text,
            "Your tip path length was 2.1× the expert median — worse; outside the experts' range (1.00 m to 1.40 m)."
        );
        let (_, verdict, text) = sentence("economy_of_motion", Some(0.5), Some(&reference(&[0.8])));
        assert!(text.ends_with("; one expert session so far."), "{text}");
        assert_eq!(verdict, Some("worse"), "{text}");
        let (_, verdict, text) = sentence("task_time_s", Some(1.21), Some(&r));
        assert_eq!(verdict, Some("similar"));
        assert!(
            text.contains("was within 5 % of the expert median; within the experts' range"),
            "{text}"
        );
        // LDLJ: negative, said as a difference; more negative is jerkier.
        let (ratio, verdict, text) = sentence("ldlj", Some(-7.1), Some(&reference(&[-5.8])));
        assert_eq!((ratio, verdict), (None, Some("worse")));
        assert!(text.contains("1.30 below the expert median"), "{text}");
        let (_, verdict, _) = sentence(
            "working_volume_hull_m3",
            Some(2e-4),
            Some(&reference(&[1e-4])),
        );
        assert_eq!(verdict, Some("neutral"));
        let (_, verdict, text) = sentence("path_length_m", Some(1.0), None);
        assert_eq!(verdict, None);
        assert!(text.contains("No expert sessions"), "{text}");
    }

    #[test]
    fn the_experts_key_is_the_newest_ids_comma_joined() {
        let ids: Vec<String> = (0..MAX_EXPERTS_ALIGNED + 5)
            .map(|i| format!("s{i}"))
            .collect();
        let key = key_of_ids(ids.iter().map(String::as_str));
        assert_eq!(key.split(',').count(), MAX_EXPERTS_ALIGNED);
        assert!(key.starts_with("s0,s1,"), "{key}");
        assert!(
            key.ends_with(&format!(",s{}", MAX_EXPERTS_ALIGNED - 1)),
            "{key}"
        );
        assert_eq!(key_of_ids(std::iter::empty()), "");
    }

    #[test]
    fn values_in_display_units() {
        assert_eq!(
            format_value(&metric_info("mean_speed_m_s"), 0.0423),
            "42.3 mm/s"
        );
        assert_eq!(format_value(&metric_info("movements"), 17.0), "17");
        assert_eq!(format_value(&metric_info("ldlj"), -6.123), "−6.12");
    }
}
