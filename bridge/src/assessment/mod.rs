//! Skill assessment of recorded sessions: metrics computed natively when a
//! session closes, the expert reference of its task, the time-aligned comparison with the
//! closest expert, a trainee's progress, and the exports and report built on them.
//!
//! | file | job |
//! | --- | --- |
//! | `compute.rs` | a recording → tracker → [`laptrace_core::metrics`] per instrument (+ the pair), and what the report plots |
//! | `worker.rs` | the one thread that computes them, off the async runtime, at close and for older sessions at start-up |
//! | `view.rs` | the reference per task (median, range, n), ratios and sentences, the comparison with the closest expert (DTW, stored per expert set), progress |
//! | `http.rs` | `/api/sessions/{id}/assessment`, `metrics.csv`/`.json`, `/api/trainees/{name}/progress`, the shared variants |
//!
//! Stored in the library's `assessments` table (one row per session, the metrics apart
//! from the bulkier plot traces), tagged with [`ASSESSMENT_VERSION`]: a bridge with a
//! newer algorithm recomputes older rows lazily. The raw recording stays the record of
//! truth and is never written here.

mod compute;
pub(crate) mod http;
mod view;
mod worker;

use serde::{Deserialize, Serialize};

pub use compute::assess;
pub use view::{
    build_report, compare_with_experts, experts_key, format_value, metric_info, progress, sentence,
    Comparison, Direction, InstrumentView, MetricInfo, MetricView, Overlay, Progress,
    ProgressPoint, ProgressSeries, Reference, Report, StoredTraces, Viewer,
};
pub use worker::{AssessError, Assessor};

/// Version of the computation; stored rows of another version are recomputed. 2: path
/// length and depth path count only motion above the recording's own noise floor. 3: the
/// time out of the port is left out.
pub const ASSESSMENT_VERSION: i64 = 3;

/// Rate of the stored tip path, Hz: what [`laptrace_core::compare`] resamples to anyway.
pub const PATH_RATE_HZ: f64 = 5.0;

/// `Some(x)` for a finite `x` (JSON has no NaN).
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// One metric by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedValue {
    /// snake_case with the unit, as `laptrace metrics` prints it (`path_length_m`).
    pub name: String,
    /// `None` where it is undefined (no movement, say).
    pub value: Option<f64>,
}

/// The instrument geometry the tracker was given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeometryUsed {
    /// Sensor axis along the shaft towards the tip (`x`, `-y`, ...).
    pub shaft_axis: String,
    /// IMU to tip along the shaft, metres.
    pub sensor_to_tip_m: f64,
    /// `session` or the default's name.
    pub source: String,
}

/// What the pivot calibration found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSummary {
    /// Sensor to pivot along the shaft, metres.
    pub sensor_to_pivot_m: f64,
    /// Its standard deviation, metres.
    pub sensor_to_pivot_sigma_m: f64,
    /// Depth at the end of the calibration, metres.
    pub depth_m: f64,
    /// Mean NIS of the pivot constraints (≈ 1 when the model fits).
    pub mean_nis: f64,
    /// When it ended, seconds on the device's clock from its first sample; the metrics
    /// cover what follows.
    pub ended_at_s: f64,
}

/// What the report plots of one instrument (times on the device's clock from its first
/// sample, seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstrumentTraces {
    /// Time of the first point of every series.
    pub t0_s: f64,
    /// Step of `speed_m_s` and `depth_m`, seconds.
    pub plot_dt_s: f64,
    /// Filtered tip speed, m/s.
    pub speed_m_s: Vec<f32>,
    /// Filtered insertion depth, metres.
    pub depth_m: Vec<f32>,
    /// Idle periods within the task span, `[from, to]` seconds.
    pub idle_s: Vec<[f64; 2]>,
    /// The task span: first movement's onset to the last's end, seconds.
    pub task_span_s: [f64; 2],
    /// Step of `tip_m`, seconds.
    pub path_dt_s: f64,
    /// Filtered tip path in the instrument's pivot frame (Z up), metres.
    pub tip_m: Vec<[f32; 3]>,
}

impl InstrumentTraces {
    /// Times of `tip_m`, seconds.
    pub fn path_times_s(&self) -> Vec<f64> {
        (0..self.tip_m.len())
            .map(|k| self.t0_s + k as f64 * self.path_dt_s)
            .collect()
    }
}

/// One instrument's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstrumentMetrics {
    /// Device id in the frames.
    pub device_id: u8,
    /// `left`, `right`, `instrument` or `device N`: what experts are matched by.
    pub role: String,
    /// The geometry tracked with (none when the settings were unusable).
    pub geometry: Option<GeometryUsed>,
    /// The calibration, when it succeeded.
    pub calibration: Option<CalibrationSummary>,
    /// Samples of this device in the recording.
    pub samples: usize,
    /// Samples lost (sequence gaps).
    pub samples_lost: u64,
    /// Times the instrument was withdrawn from its port during the task.
    #[serde(default)]
    pub withdrawals: u32,
    /// Time it spent out of the port during the task, seconds: left out of every metric
    /// (the task's time is the time in the port).
    #[serde(default)]
    pub out_of_port_s: f64,
    /// Why there are no metrics, in a sentence that says what to do.
    pub error: Option<String>,
    /// The metrics, in `core::metrics`' order.
    pub metrics: Vec<NamedValue>,
    /// Kept in their own column; `None` in the metrics column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub traces: Option<InstrumentTraces>,
}

/// A session's stored assessment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assessment {
    /// [`ASSESSMENT_VERSION`] it was computed with.
    pub version: i64,
    /// When, µs since the Unix epoch.
    pub computed_at_us: i64,
    /// Length of the recording it was computed from.
    pub raw_bytes: u64,
    /// Why nothing could be computed at all (no recording, no samples).
    pub error: Option<String>,
    /// Per instrument, in device-id order.
    pub instruments: Vec<InstrumentMetrics>,
    /// The pair's metrics (left and right instruments), empty otherwise.
    pub pair: Vec<NamedValue>,
    /// The processing before the numbers, in words.
    pub processing: String,
}

impl Assessment {
    /// The assessment of a recording that could not be read.
    pub fn failed(why: String, computed_at_us: i64) -> Self {
        Self {
            version: ASSESSMENT_VERSION,
            computed_at_us,
            raw_bytes: 0,
            error: Some(why),
            instruments: Vec::new(),
            pair: Vec::new(),
            processing: String::new(),
        }
    }

    /// The metrics without the traces, and the traces by device id (the two stored
    /// columns).
    pub fn split(mut self) -> (Self, Vec<(u8, InstrumentTraces)>) {
        let traces = self
            .instruments
            .iter_mut()
            .filter_map(|i| i.traces.take().map(|t| (i.device_id, t)))
            .collect();
        (self, traces)
    }

    /// Puts stored traces back.
    pub fn join(mut self, traces: Vec<(u8, InstrumentTraces)>) -> Self {
        for (id, t) in traces {
            if let Some(i) = self.instruments.iter_mut().find(|i| i.device_id == id) {
                i.traces = Some(t);
            }
        }
        self
    }

    /// The instrument of `role`.
    pub fn instrument(&self, role: &str) -> Option<&InstrumentMetrics> {
        self.instruments.iter().find(|i| i.role == role)
    }
}

impl InstrumentMetrics {
    /// The value of metric `name`.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.metrics
            .iter()
            .find(|m| m.name == name)
            .and_then(|m| m.value)
    }
}
