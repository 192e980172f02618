//! Motion metrics of laparoscopic skill, per instrument and for the pair: the
//! measures the validation literature uses to tell experts from novices, computed from a
//! tracked (or simulated) tip trajectory. Pure: numbers in, numbers out.
//!
//! | file | job |
//! | --- | --- |
//! | `mod.rs` | input, settings, the metrics and their definitions |
//! | `filter.rs` | resampling and the zero-phase Butterworth low-pass |
//! | `path.rs` | path length above the input's white-noise floor |
//! | `segment.rs` | movement segmentation (speed thresholds with hysteresis, as ICSAD) |
//! | `smoothness.rs` | normalised jerk, LDLJ, SPARC (and the FFT it needs) |
//! | `hull.rs` | convex-hull volume |
//! | `eval.rs` | the metrics on the simulator: tracker output against truth, expert vs novice cohorts (effect size, AUC) |
//!
//! ## Processing (before any metric)
//!
//! 1. The samples are interpolated linearly onto a uniform grid at their median rate (a
//!    gap in the input becomes a straight line).
//! 2. Every channel (tip x, y, z; depth; shaft direction x, y, z) is low-pass filtered with
//!    a zero-phase (forward-backward) 2nd-order Butterworth filter, −3 dB at
//!    [`MetricSettings::lowpass_hz`] (5 Hz by default): the usual treatment of hand and
//!    limb kinematics before differentiation (D. A. Winter, "Biomechanics and Motor
//!    Control of Human Movement", 4th ed., 2009, §3.4: 4-8 Hz; voluntary hand motion has
//!    little power above 5 Hz, physiological tremor sits at 8-12 Hz). 5 Hz rather than 6:
//!    1 mm of white noise per axis at 1 kHz then adds 3-4 % to a task's path, not ~5 %
//!    (the added path grows as the cut-off to the power 1.5). Filtering before
//!    differentiating is not optional: on unfiltered 1 kHz data, sensor noise makes the
//!    jerk integral, and so normalised jerk and LDLJ, larger by orders of magnitude, and a
//!    millimetre of white noise adds metres of path.
//! 3. The filtered channels are resampled onto the working grid
//!    ([`MetricSettings::working_rate_hz`], 100 Hz), and velocity, acceleration and jerk
//!    come from central differences on it.
//! 4. Movements are segmented from the tip speed ([`Movement`], `segment.rs`).
//! 5. Path length and depth path count a grid step only beyond a noise floor: 3 standard
//!    deviations of what the recording's own white noise, estimated from its second
//!    differences at the input rate, moves the filtered signal (`path.rs`). The filter
//!    alone leaves the noise inside its pass band, which adds path wherever the true steps
//!    are small: 1 mm per axis at 1 kHz adds 3-4 % to the default task and ~20 % to a task
//!    of long holds; with the floor, within ±2.2 %. Input without white noise has a floor
//!    of (nearly) zero, so its path is the plain polyline.
//!
//! Every metric depends only on distances, angles between shaft directions, depths and
//! times, so all are invariant to a rotation about the vertical through the pivot (the
//! heading the tracker cannot observe) and to a translation; `core/tests/metrics.rs`
//! checks it. Pair metrics need both instruments in one world frame (one common heading).
//!
//! ## Measured (`examples/metrics_bench.rs`, 5-minute simulated tasks, tracker offline)
//!
//! - Tracker output against truth, seeds 11-14, both sensors: task time 0.0 %, path length
//!   ≤ 2.6 %, depth path ≤ 1.9 %, angular path ≤ 1.5 %, normalised jerk ≤ 2.6 %, LDLJ ≤ 1.1 %,
//!   SPARC ≤ 0.2 % (issue targets 5 % and 10 %). Hull volume reads 6-16 % large (tracking
//!   noise widens the hull); the event counts are small numbers and move by several counts.
//! - 1 mm white noise per axis on the truth (`examples/path_length_bench.rs`, 5-minute
//!   tasks, held-out seeds 1000-1031, worst case): at 1 kHz path length +0.3 % (the plain
//!   polyline on the same grid: +3.6 %), +1.0 % on long holds (+21.5 %) and −0.7 % on the
//!   fastest moves (+2.5 %); depth path −0.8, −2.2 and −1.6 %. The same noise per sample
//!   at 100 Hz, ten times the noise power in the pass band: path and depth path within
//!   +5.9 % (plain: +81 %). The floor takes at most 0.3 % off the clean truth's paths,
//!   and the clean paths at 100-500 Hz are within 0.3 % of 1 kHz's.
//! - Limits: `economy_of_motion` depends on the segmentation (slow chained moves split into
//!   straight movements), so it does not separate the simulated cohorts; SPARC barely moves
//!   on the simulator's minimum-jerk sub-movements; the 95 % ellipsoid assumes a normal
//!   spread (two peg fields make it large). Expert vs novice separation: the bench's
//!   third table.

pub mod eval;
mod filter;
mod hull;
mod path;
mod segment;
mod smoothness;

use glam::DVec3;

pub use hull::convex_hull_volume;
pub use segment::Movement;

/// One pose of one instrument.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectorySample {
    /// Time, seconds (any origin; increasing).
    pub t_s: f64,
    /// Tip position, world frame, metres.
    pub tip_m: DVec3,
    /// Insertion depth (pivot to tip along the shaft), metres.
    pub depth_m: f64,
    /// Unit vector along the shaft towards the tip, world frame.
    pub shaft_unit: DVec3,
}

impl TrajectorySample {
    /// A sample of an instrument whose shaft passes through `pivot_m`: depth and shaft
    /// direction from the tip.
    pub fn through_pivot(t_s: f64, tip_m: DVec3, pivot_m: DVec3) -> Self {
        let r = tip_m - pivot_m;
        Self {
            t_s,
            tip_m,
            depth_m: r.length(),
            shaft_unit: r.normalize_or_zero(),
        }
    }
}

/// Filtering, segmentation and event thresholds, with units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricSettings {
    /// −3 dB frequency of the zero-phase low-pass applied before differentiating, Hz.
    pub lowpass_hz: f64,
    /// Rate of the grid the metrics are computed on, Hz (at least 2.5× `lowpass_hz`).
    pub working_rate_hz: f64,
    /// A movement starts when the tip speed exceeds this, m/s.
    pub movement_onset_m_s: f64,
    /// … and ends when it falls below this, m/s (hysteresis; below the onset).
    pub movement_offset_m_s: f64,
    /// Movements closer than this are one movement, seconds (the shortest idle period).
    pub min_pause_s: f64,
    /// Movements shorter than this are not counted, seconds.
    pub min_movement_s: f64,
    /// How far a movement's ends may be carried out to the local speed minima, seconds.
    pub max_extension_s: f64,
    /// An extreme-speed event: the tip speed above this, m/s (counted once per excursion,
    /// which ends below 80 % of it).
    pub speed_event_m_s: f64,
    /// An extreme-acceleration event: |acceleration| above this, m/s² (same counting).
    pub acceleration_event_m_s2: f64,
    /// The convex hull is built from the tip path at this rate, Hz (a 5 Hz path has no
    /// corners between 20 Hz samples worth a hull's volume).
    pub hull_rate_hz: f64,
    /// Path length counts a step only beyond this many standard deviations of what the
    /// input's estimated white noise moves the filtered tip between two points, and depth
    /// path beyond the floor noise exceeds as often (`path.rs`); 0: the plain polyline
    /// `Σ|Δ|` on the working grid.
    pub path_noise_floor: f64,
}

impl Default for MetricSettings {
    fn default() -> Self {
        Self {
            lowpass_hz: 5.0,
            working_rate_hz: 100.0,
            movement_onset_m_s: 0.02,
            movement_offset_m_s: 0.01,
            min_pause_s: 0.1,
            min_movement_s: 0.1,
            max_extension_s: 0.3,
            speed_event_m_s: 0.2,
            acceleration_event_m_s2: 1.0,
            hull_rate_hz: 20.0,
            path_noise_floor: PATH_NOISE_FLOOR,
        }
    }
}

/// [`MetricSettings::path_noise_floor`]'s default: 3 standard deviations, which the
/// distance between two points of filtered 3-D normal noise exceeds with probability
/// 2.9 % (`path.rs`). Chosen on the simulator's tuning seeds 1-10 (1 mm of white noise
/// on the truth of the default, long-hold and fastest-move tasks at 100-1000 Hz,
/// `examples/path_length_bench.rs --tuning --seeds 10 --floor K`): its worst error over
/// that grid, path or depth path, is 5.8 %, against 14.4 % at 2.5 (noise gets through on
/// long holds at 100 Hz) and 6.7 % at 3.5 (real motion is taken off).
pub const PATH_NOISE_FLOOR: f64 = 3.0;

/// Why metrics could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// Fewer than the samples needed.
    #[error("{0} samples: metrics need at least 2 spanning more than one working-grid step")]
    TooFewSamples(usize),
    /// A time, position, depth or direction that is NaN or infinite.
    #[error("sample {index}: a value is not finite")]
    NonFinite {
        /// Index of the sample.
        index: usize,
    },
    /// A time at or before the previous one.
    #[error("sample {index}: time {t_s} s is not after the previous sample's")]
    TimeNotIncreasing {
        /// Index of the sample.
        index: usize,
        /// Its time, seconds.
        t_s: f64,
    },
    /// Settings that make no sense (the text says which).
    #[error("invalid metric settings: {0}")]
    InvalidSettings(String),
}

/// The processed trajectory every metric is computed from: the filtered tip, depth and
/// shaft direction on the working grid, their derivatives and the movements (what a report
/// plots: speed over time, idle periods).
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    /// Time of the first grid point, seconds.
    pub t0_s: f64,
    /// Grid step, seconds.
    pub dt_s: f64,
    /// Filtered tip, world frame, metres.
    pub tip_m: Vec<DVec3>,
    /// Filtered depth, metres.
    pub depth_m: Vec<f64>,
    /// Filtered shaft direction (unit), world frame.
    pub shaft_unit: Vec<DVec3>,
    /// Tip velocity, m/s.
    pub velocity_m_s: Vec<DVec3>,
    /// Tip acceleration, m/s².
    pub acceleration_m_s2: Vec<DVec3>,
    /// Tip jerk, m/s³.
    pub jerk_m_s3: Vec<DVec3>,
    /// Tip speed, m/s.
    pub speed_m_s: Vec<f64>,
    /// The movements, in order.
    pub movements: Vec<Movement>,
    /// Estimated white noise of the input's tip after the low-pass, standard deviation per
    /// axis, metres (`path.rs`).
    pub tip_noise_m: f64,
    /// The same for the depth, metres.
    pub depth_noise_m: f64,
}

/// The metrics of one instrument. Sums and averages over the task span (first movement's
/// onset to the last movement's end) unless marked.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InstrumentMetrics {
    /// Span of the input, seconds.
    pub duration_s: f64,
    /// Task time: onset of the first movement to the end of the last, seconds (Chmarra,
    /// Grimbergen & Dankelman, "Systems for tracking minimally invasive surgical
    /// instruments", Minim. Invasive Ther. 16(6), 2007; Oropesa et al., "Methods and tools
    /// for objective assessment of psychomotor skills in laparoscopic surgery", J. Surg.
    /// Res. 171(1), 2011). Leading and trailing idle time is not the trainee's.
    pub task_time_s: f64,
    /// Tip path length, `Σ|Δtip|` over the whole input, metres, counting only steps beyond
    /// the input's white-noise floor (`path.rs`, [`MetricSettings::path_noise_floor`])
    /// (Chmarra et al., TrEndo:
    /// "Force feedback and basic laparoscopic skills", Surg. Endosc. 22, 2008; Chmarra et
    /// al., "The influence of experience and camera holding on laparoscopic instrument
    /// movements measured with the TrEndo tracking system", Surg. Endosc. 21, 2007).
    pub path_length_m: f64,
    /// Depth perception: path along the shaft, `Σ|Δdepth|` above the depth's noise floor
    /// (as the tip path), metres (TrEndo's "depth
    /// perception", Chmarra et al. 2007; Oropesa et al., "EVA: laparoscopic instrument
    /// tracking based on endoscopic video analysis for psychomotor skills assessment",
    /// Surg. Endosc. 27(3), 2013).
    pub depth_path_m: f64,
    /// Angular path of the shaft about the pivot, `Σ angle(uₖ, uₖ₊₁)`, radians (TrEndo's
    /// angular measures, Chmarra et al. 2007; roll about the shaft not included).
    pub angular_path_rad: f64,
    /// Economy of motion: `Σ` straight-line distance between each movement's ends over
    /// `Σ` its path length, in (0, 1]; 1 is every movement a straight line (the
    /// ideal-over-actual path ratio of the economy-of-motion scores, e.g. Stylopoulos et
    /// al., "Computer-enhanced laparoscopic training system (CELTS)", Surg. Endosc. 18,
    /// 2004).
    pub economy_of_motion: f64,
    /// Economy of volume, `∛(hull volume) / path length` (Oropesa et al. 2013).
    pub economy_of_volume: f64,
    /// Mean tip speed over the task span, m/s (Oropesa et al. 2013; eoSim/SurgTrac).
    pub mean_speed_m_s: f64,
    /// Peak tip speed, m/s.
    pub peak_speed_m_s: f64,
    /// Mean |acceleration| over the task span, m/s² (Oropesa et al. 2013; SurgTrac).
    pub mean_acceleration_m_s2: f64,
    /// Peak |acceleration|, m/s².
    pub peak_acceleration_m_s2: f64,
    /// Mean over movements of the normalised jerk `√(½∫|j|²dt·T⁵/L²)` (Teulings et al.
    /// 1997; Hogan & Sternad 2009); 18.97 for minimum-jerk reaches, larger is jerkier.
    pub normalized_jerk: f64,
    /// Mean over movements of the log dimensionless jerk `−ln(T³/v_peak²·∫|j|²dt)`
    /// (Balasubramanian et al. 2012, 2015; Hogan & Sternad 2009); −5.32 for minimum-jerk
    /// reaches, more negative is jerkier.
    pub ldlj: f64,
    /// Mean over movements of the spectral arc length of the speed profile
    /// (Balasubramanian et al. 2012, 2015); closer to −1 is smoother.
    pub sparc: f64,
    /// Idle time: within the task span, time outside every movement, seconds (Oropesa et
    /// al. 2013: time the instrument stays still).
    pub idle_time_s: f64,
    /// Number of movements (velocity-threshold segmentation, as ICSAD: Datta et al. 2001).
    pub movements: usize,
    /// Working volume: convex hull of the tip path, cubic metres (Oropesa et al. 2013).
    pub working_volume_hull_m3: f64,
    /// Working volume: the ellipsoid of the tip's covariance that holds 95 % of a normal
    /// distribution, `4/3·π·χ²₃(0.95)^{3/2}·√det Σ`, cubic metres (the 3-D form of the
    /// 95 % confidence ellipse of posturography: Schubert & Kirchner, "Ellipse area
    /// calculations and their applicability in posturography", Gait Posture 39(1), 2014).
    pub working_volume_ellipsoid95_m3: f64,
    /// Excursions of the tip speed above [`MetricSettings::speed_event_m_s`].
    pub speed_events: usize,
    /// Excursions of |acceleration| above [`MetricSettings::acceleration_event_m_s2`].
    pub acceleration_events: usize,
}

/// χ² with 3 degrees of freedom at 0.95.
const CHI2_3DOF_95: f64 = 7.814_727_903_251_178;

impl InstrumentMetrics {
    /// Every metric by its snake_case name (units in the name), in a fixed order.
    pub fn named(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("duration_s", self.duration_s),
            ("task_time_s", self.task_time_s),
            ("path_length_m", self.path_length_m),
            ("depth_path_m", self.depth_path_m),
            ("angular_path_rad", self.angular_path_rad),
            ("economy_of_motion", self.economy_of_motion),
            ("economy_of_volume", self.economy_of_volume),
            ("mean_speed_m_s", self.mean_speed_m_s),
            ("peak_speed_m_s", self.peak_speed_m_s),
            ("mean_acceleration_m_s2", self.mean_acceleration_m_s2),
            ("peak_acceleration_m_s2", self.peak_acceleration_m_s2),
            ("normalized_jerk", self.normalized_jerk),
            ("ldlj", self.ldlj),
            ("sparc", self.sparc),
            ("idle_time_s", self.idle_time_s),
            ("movements", self.movements as f64),
            ("working_volume_hull_m3", self.working_volume_hull_m3),
            (
                "working_volume_ellipsoid95_m3",
                self.working_volume_ellipsoid95_m3,
            ),
            ("speed_events", self.speed_events as f64),
            ("acceleration_events", self.acceleration_events as f64),
        ]
    }
}

/// Which hand holds the dominant instrument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Dominant {
    /// The left (first) instrument.
    Left,
    /// The right (second) instrument.
    #[default]
    Right,
}

/// The metrics of two instruments used together.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMetrics {
    /// Each instrument's own: `[left, right]`.
    pub instruments: [InstrumentMetrics; 2],
    /// Pearson correlation of the two tip speeds over the common time span (bimanual
    /// coordination; eoSim/SurgTrac report the instruments' motion side by side, the
    /// correlation of speed profiles is the usual summary).
    pub speed_correlation: f64,
    /// Handedness: dominant over non-dominant tip path length (as eoSim's handedness).
    pub handedness_ratio: f64,
    /// Mean distance between the tips over the common span, metres (eoSim/SurgTrac's
    /// "distance between instruments").
    pub mean_tip_distance_m: f64,
}

impl PairMetrics {
    /// The pair's own metrics by name (each instrument's are in [`Self::instruments`]).
    pub fn named(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("speed_correlation", self.speed_correlation),
            ("handedness_ratio", self.handedness_ratio),
            ("mean_tip_distance_m", self.mean_tip_distance_m),
        ]
    }
}

fn validate_settings(s: &MetricSettings) -> Result<(), MetricsError> {
    let bad = |what: &str| Err(MetricsError::InvalidSettings(what.to_owned()));
    let positive = [
        s.lowpass_hz,
        s.working_rate_hz,
        s.movement_onset_m_s,
        s.movement_offset_m_s,
        s.speed_event_m_s,
        s.acceleration_event_m_s2,
        s.hull_rate_hz,
    ];
    if positive.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return bad("rates, cut-off and thresholds must be positive and finite");
    }
    if [
        s.min_pause_s,
        s.min_movement_s,
        s.max_extension_s,
        s.path_noise_floor,
    ]
    .iter()
    .any(|x| !(x.is_finite() && *x >= 0.0))
    {
        return bad("durations and the path's noise floor must be non-negative and finite");
    }
    if s.movement_offset_m_s > s.movement_onset_m_s {
        return bad("movement_offset_m_s must not exceed movement_onset_m_s");
    }
    if s.lowpass_hz * 2.5 > s.working_rate_hz {
        return bad("working_rate_hz must be at least 2.5 × lowpass_hz");
    }
    Ok(())
}

/// Filters, resamples and differentiates one instrument's trajectory and segments its
/// movements (see the module's "Processing").
pub fn kinematics(
    samples: &[TrajectorySample],
    settings: &MetricSettings,
) -> Result<Kinematics, MetricsError> {
    validate_settings(settings)?;
    for (i, s) in samples.iter().enumerate() {
        if !(s.t_s.is_finite()
            && s.tip_m.is_finite()
            && s.depth_m.is_finite()
            && s.shaft_unit.is_finite())
        {
            return Err(MetricsError::NonFinite { index: i });
        }
        if i > 0 && s.t_s <= samples[i - 1].t_s {
            return Err(MetricsError::TimeNotIncreasing {
                index: i,
                t_s: s.t_s,
            });
        }
    }
    let dt_s = 1.0 / settings.working_rate_hz;
    let n = samples.len();
    if n < 2 || samples[n - 1].t_s - samples[0].t_s < dt_s {
        return Err(MetricsError::TooFewSamples(n));
    }
    let times: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
    let mut steps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let input_dt_s = steps[steps.len() / 2];
    let input_rate_hz = 1.0 / input_dt_s;
    if settings.lowpass_hz >= 0.5 * input_rate_hz * filter::DUAL_PASS_CORRECTION {
        return Err(MetricsError::InvalidSettings(format!(
            "lowpass_hz {} is too close to the input's Nyquist frequency ({:.1} Hz)",
            settings.lowpass_hz,
            0.5 * input_rate_hz
        )));
    }
    let t0_s = times[0];
    let span_s = times[n - 1] - t0_s;
    let input_count = (span_s / input_dt_s).floor() as usize + 1;
    let count = (span_s / dt_s).floor() as usize + 1;
    let channels: [fn(&TrajectorySample) -> f64; 7] = [
        |s| s.tip_m.x,
        |s| s.tip_m.y,
        |s| s.tip_m.z,
        |s| s.depth_m,
        |s| s.shaft_unit.x,
        |s| s.shaft_unit.y,
        |s| s.shaft_unit.z,
    ];
    let input_times: Vec<f64> = (0..input_count)
        .map(|k| t0_s + k as f64 * input_dt_s)
        .collect();
    // The white noise of the tip (3-D) and of the depth at the input's rate, for the
    // path's noise floor (`path.rs`).
    let (mut tip_second_differences, mut depth_noise) = (Vec::new(), 0.0);
    let filtered: Vec<Vec<f64>> = channels
        .iter()
        .enumerate()
        .map(|(channel, get)| {
            let raw: Vec<f64> = samples.iter().map(get).collect();
            let uniform = filter::resample(&times, &raw, t0_s, input_dt_s, input_count);
            match channel {
                0..=2 => {
                    path::add_squared_second_differences(&uniform, &mut tip_second_differences)
                }
                3 => depth_noise = path::white_noise_sigma(&uniform),
                _ => {}
            }
            let smooth = filter::filtfilt(&uniform, settings.lowpass_hz, input_rate_hz);
            filter::resample(&input_times, &smooth, t0_s, dt_s, count)
        })
        .collect();
    let noise_gain = path::filtered_noise_gain(settings.lowpass_hz, input_rate_hz);
    let tip_noise_m = path::white_noise_sigma_3d(tip_second_differences) * noise_gain;
    let depth_noise_m = depth_noise * noise_gain;
    let tip_m: Vec<DVec3> = (0..count)
        .map(|k| DVec3::new(filtered[0][k], filtered[1][k], filtered[2][k]))
        .collect();
    let depth_m = filtered[3].clone();
    let shaft_unit: Vec<DVec3> = (0..count)
        .map(|k| DVec3::new(filtered[4][k], filtered[5][k], filtered[6][k]).normalize_or_zero())
        .collect();
    let velocity_m_s = smoothness::derivative(&tip_m, dt_s);
    let acceleration_m_s2 = second_difference(&tip_m, dt_s);
    let jerk_m_s3 = smoothness::derivative(&acceleration_m_s2, dt_s);
    let speed_m_s: Vec<f64> = velocity_m_s.iter().map(|v| v.length()).collect();
    let movements = segment::segment(&speed_m_s, dt_s, settings);
    Ok(Kinematics {
        t0_s,
        dt_s,
        tip_m,
        depth_m,
        shaft_unit,
        velocity_m_s,
        acceleration_m_s2,
        jerk_m_s3,
        speed_m_s,
        movements,
        tip_noise_m,
        depth_noise_m,
    })
}

/// `(x[k+1] − 2x[k] + x[k−1]) / dt²`, the ends copied from their neighbours.
fn second_difference(x: &[DVec3], dt_s: f64) -> Vec<DVec3> {
    let n = x.len();
    if n < 3 {
        return vec![DVec3::ZERO; n];
    }
    let mut out: Vec<DVec3> = (0..n)
        .map(|k| {
            let k = k.clamp(1, n - 2);
            (x[k + 1] - 2.0 * x[k] + x[k - 1]) / (dt_s * dt_s)
        })
        .collect();
    out[0] = out[1];
    out[n - 1] = out[n - 2];
    out
}

fn polyline_length(points: &[DVec3]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).length()).sum()
}

/// Mean of the finite values (NaN if none): smoothness is averaged over movements, as
/// Balasubramanian et al. (2015) and Oropesa et al. (2013) report it.
fn mean_of(values: Vec<f64>) -> f64 {
    let finite: Vec<f64> = values.into_iter().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return f64::NAN;
    }
    finite.iter().sum::<f64>() / finite.len() as f64
}

/// Excursions above `threshold` (each ends below 80 % of it).
fn excursions(values: impl Iterator<Item = f64>, threshold: f64) -> usize {
    let mut above = false;
    let mut count = 0;
    for v in values {
        if !above && v > threshold {
            above = true;
            count += 1;
        } else if above && v < 0.8 * threshold {
            above = false;
        }
    }
    count
}

impl Kinematics {
    /// Number of grid points.
    pub fn len(&self) -> usize {
        self.tip_m.len()
    }

    /// Whether the grid is empty (never, for a value [`kinematics`] returned).
    pub fn is_empty(&self) -> bool {
        self.tip_m.is_empty()
    }

    /// Time of grid point `k`, seconds.
    pub fn time_s(&self, k: usize) -> f64 {
        self.t0_s + k as f64 * self.dt_s
    }

    /// Grid range of the task span: first movement's onset to the last's end (empty when
    /// there is no movement).
    pub fn task_span(&self) -> (usize, usize) {
        match (self.movements.first(), self.movements.last()) {
            (Some(a), Some(b)) => (a.active.0, b.active.1),
            _ => (0, 0),
        }
    }

    /// The metrics of this instrument.
    pub fn metrics(&self, settings: &MetricSettings) -> InstrumentMetrics {
        let dt = self.dt_s;
        let n = self.len();
        let (t0, t1) = self.task_span();
        // A movement that runs to the end of the input ends at its last sample.
        let last = n - 1;
        let task_time_s = (t1.min(last).saturating_sub(t0)) as f64 * dt;
        let moving_s: f64 = self
            .movements
            .iter()
            .map(|m| (m.active.1.min(last).saturating_sub(m.active.0)) as f64 * dt)
            .sum();
        // The floors are on the difference of two noisy points: √2 of one point's noise.
        let k = settings.path_noise_floor;
        let two = std::f64::consts::SQRT_2;
        let path_length_m = path::tip_path(&self.tip_m, k * two * self.tip_noise_m);
        let depth_floor_m = path::matched_scalar_floor(k) * two * self.depth_noise_m;
        let depth_path_m = path::scalar_path(&self.depth_m, depth_floor_m);
        let angular_path_rad: f64 = self
            .shaft_unit
            .windows(2)
            .map(|w| w[0].cross(w[1]).length().atan2(w[0].dot(w[1])))
            .sum();
        let (mut chord, mut arc) = (0.0, 0.0);
        let (mut nj, mut ld, mut sp) = (Vec::new(), Vec::new(), Vec::new());
        for m in &self.movements {
            let (a, b) = (m.extended.0, m.extended.1.min(n));
            if b < a + 3 {
                continue;
            }
            let duration_s = (b - a) as f64 * dt;
            let len = polyline_length(&self.tip_m[a..b]);
            chord += (self.tip_m[b - 1] - self.tip_m[a]).length();
            arc += len;
            let jerk_sq: f64 = self.jerk_m_s3[a..b]
                .iter()
                .map(|j| j.length_squared())
                .sum::<f64>()
                * dt;
            let peak = self.speed_m_s[a..b].iter().copied().fold(0.0, f64::max);
            nj.push(smoothness::normalized_jerk(jerk_sq, duration_s, len));
            ld.push(smoothness::ldlj(jerk_sq, duration_s, peak));
            sp.push(smoothness::sparc(&self.speed_m_s[a..b], 1.0 / dt));
        }
        let hull_step = ((1.0 / (settings.hull_rate_hz * dt)).round() as usize).max(1);
        let hull_points: Vec<DVec3> = self.tip_m.iter().step_by(hull_step).copied().collect();
        let hull_m3 = convex_hull_volume(&hull_points);
        let mean = self.tip_m.iter().sum::<DVec3>() / n as f64;
        let mut cov = glam::DMat3::ZERO;
        for p in &self.tip_m {
            let d = *p - mean;
            cov += glam::DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        }
        cov *= 1.0 / n as f64;
        let ellipsoid_m3 = 4.0 / 3.0
            * std::f64::consts::PI
            * CHI2_3DOF_95.powf(1.5)
            * cov.determinant().max(0.0).sqrt();
        let span = t0..t1.min(n);
        let (mean_speed_m_s, mean_acceleration_m_s2) = if span.is_empty() {
            (0.0, 0.0)
        } else {
            let count = span.len() as f64;
            (
                self.speed_m_s[span.clone()].iter().sum::<f64>() / count,
                self.acceleration_m_s2[span.clone()]
                    .iter()
                    .map(|a| a.length())
                    .sum::<f64>()
                    / count,
            )
        };
        InstrumentMetrics {
            duration_s: (n - 1) as f64 * dt,
            task_time_s,
            path_length_m,
            depth_path_m,
            angular_path_rad,
            economy_of_motion: if arc > 0.0 { chord / arc } else { f64::NAN },
            economy_of_volume: if path_length_m > 0.0 {
                hull_m3.cbrt() / path_length_m
            } else {
                f64::NAN
            },
            mean_speed_m_s,
            peak_speed_m_s: self.speed_m_s.iter().copied().fold(0.0, f64::max),
            mean_acceleration_m_s2,
            peak_acceleration_m_s2: self
                .acceleration_m_s2
                .iter()
                .map(|a| a.length())
                .fold(0.0, f64::max),
            normalized_jerk: mean_of(nj),
            ldlj: mean_of(ld),
            sparc: mean_of(sp),
            idle_time_s: (task_time_s - moving_s).max(0.0),
            movements: self.movements.len(),
            working_volume_hull_m3: hull_m3,
            working_volume_ellipsoid95_m3: ellipsoid_m3,
            speed_events: excursions(self.speed_m_s.iter().copied(), settings.speed_event_m_s),
            acceleration_events: excursions(
                self.acceleration_m_s2.iter().map(|a| a.length()),
                settings.acceleration_event_m_s2,
            ),
        }
    }
}

/// The metrics of one instrument's trajectory.
pub fn instrument_metrics(
    samples: &[TrajectorySample],
    settings: &MetricSettings,
) -> Result<InstrumentMetrics, MetricsError> {
    Ok(kinematics(samples, settings)?.metrics(settings))
}

/// The metrics of two instruments (both in one world frame): each one's, and the pair's
/// over their common time span.
pub fn pair_metrics(
    left: &[TrajectorySample],
    right: &[TrajectorySample],
    dominant: Dominant,
    settings: &MetricSettings,
) -> Result<PairMetrics, MetricsError> {
    let kl = kinematics(left, settings)?;
    let kr = kinematics(right, settings)?;
    let instruments = [kl.metrics(settings), kr.metrics(settings)];
    // Right's values at left's grid times, over the common span.
    let end_l = kl.time_s(kl.len() - 1);
    let end_r = kr.time_s(kr.len() - 1);
    let (from, to) = (kl.t0_s.max(kr.t0_s), end_l.min(end_r));
    let right_times: Vec<f64> = (0..kr.len()).map(|k| kr.time_s(k)).collect();
    let rx: [Vec<f64>; 3] = [0, 1, 2].map(|i| kr.tip_m.iter().map(|p| p[i]).collect());
    let (mut hint_s, mut hints) = (0, [0usize; 3]);
    let (mut sl, mut sr, mut dist) = (Vec::new(), Vec::new(), 0.0);
    for k in 0..kl.len() {
        let t = kl.time_s(k);
        if t < from || t > to {
            continue;
        }
        sl.push(kl.speed_m_s[k]);
        sr.push(filter::interpolate(
            &right_times,
            &kr.speed_m_s,
            t,
            &mut hint_s,
        ));
        let tip_r = DVec3::new(
            filter::interpolate(&right_times, &rx[0], t, &mut hints[0]),
            filter::interpolate(&right_times, &rx[1], t, &mut hints[1]),
            filter::interpolate(&right_times, &rx[2], t, &mut hints[2]),
        );
        dist += (kl.tip_m[k] - tip_r).length();
    }
    let count = sl.len() as f64;
    let speed_correlation = if sl.len() < 2 {
        f64::NAN
    } else {
        let (ml, mr) = (
            sl.iter().sum::<f64>() / count,
            sr.iter().sum::<f64>() / count,
        );
        let (mut cov, mut vl, mut vr) = (0.0, 0.0, 0.0);
        for (a, b) in sl.iter().zip(&sr) {
            cov += (a - ml) * (b - mr);
            vl += (a - ml).powi(2);
            vr += (b - mr).powi(2);
        }
        cov / (vl * vr).sqrt()
    };
    let (dom, non) = match dominant {
        Dominant::Left => (instruments[0], instruments[1]),
        Dominant::Right => (instruments[1], instruments[0]),
    };
    Ok(PairMetrics {
        instruments,
        speed_correlation,
        handedness_ratio: dom.path_length_m / non.path_length_m,
        mean_tip_distance_m: if count > 0.0 { dist / count } else { f64::NAN },
    })
}
