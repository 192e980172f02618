//! The replay's comparison with an expert. The bridge aligns each instrument's tip path with
//! the closest expert session of the same task (`core::compare::align`: dynamic time warping
//! with the unobservable heading removed) and answers it in
//! `/api/sessions/{id}/assessment`, `instruments[].expert` (docs/SESSIONS-API.md). This
//! module reads that answer and maps the trainee's clock to the expert's through the warping
//! pairs, so that the expert's cursor moves with the trainee's: at every moment both show
//! the points the alignment matched. Pure: the replay view fetches, this decides.

use glam::DVec3;
use serde::Deserialize;

use crate::path::PathPoint;
use crate::replay::Track;

/// How the replay shows the expert.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CompareMode {
    /// The trainee alone.
    Off,
    /// Both paths in one view, a line joining the aligned cursors.
    Overlay,
    /// The trainee on the left, the expert on the right, one camera.
    SideBySide,
}

impl CompareMode {
    /// In the order of the controls (and of the `c` key).
    pub const ALL: [Self; 3] = [Self::Off, Self::Overlay, Self::SideBySide];

    /// The value of the page's `compare=` query parameter and of `data-compare`.
    pub fn key(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Overlay => "overlay",
            Self::SideBySide => "side",
        }
    }

    pub fn from_key(key: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.key() == key)
    }

    /// The control's words.
    pub fn label(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Overlay => "overlay",
            Self::SideBySide => "side by side",
        }
    }

    /// The next mode, round.
    pub fn next(self) -> Self {
        let k = Self::ALL.iter().position(|&m| m == self).unwrap_or(0);
        Self::ALL[(k + 1) % Self::ALL.len()]
    }

    /// How many views the canvas is split into.
    pub fn views(self) -> usize {
        match self {
            Self::SideBySide => 2,
            Self::Off | Self::Overlay => 1,
        }
    }
}

/// The trainee's clock to the expert's: the warping path of the alignment, as pairs of
/// matched times.
#[derive(Clone, Debug, PartialEq)]
pub struct Warp {
    /// `(t_trainee_s, t_expert_s)`, both non-decreasing.
    pairs_s: Vec<(f64, f64)>,
}

impl Warp {
    /// The warping path `[t_trainee_s, t_expert_s]` pairs, as the bridge sends them.
    pub fn new(pairs_s: &[[f64; 2]]) -> Result<Self, String> {
        if pairs_s.is_empty() {
            return Err("the alignment has no warping pairs".to_owned());
        }
        if pairs_s.iter().flatten().any(|t| !t.is_finite()) {
            return Err("a warping pair is not a finite time".to_owned());
        }
        let monotone = pairs_s
            .windows(2)
            .all(|w| w[1][0] >= w[0][0] && w[1][1] >= w[0][1]);
        if !monotone {
            return Err("the warping pairs go back in time".to_owned());
        }
        Ok(Self {
            pairs_s: pairs_s.iter().map(|&[a, b]| (a, b)).collect(),
        })
    }

    /// The expert's time matched to the trainee's `t_s`: linear between the pairs around
    /// it (where the warping holds the trainee still, the last of them), held at the ends.
    pub fn expert_time_s(&self, t_s: f64) -> f64 {
        let pairs = &self.pairs_s;
        let k = pairs.partition_point(|p| p.0 <= t_s);
        if k == 0 {
            return pairs[0].1;
        }
        if k == pairs.len() {
            return pairs[k - 1].1;
        }
        let ((t0, e0), (t1, e1)) = (pairs[k - 1], pairs[k]);
        // `t1 > t_s >= t0`, so the span is positive.
        e0 + (e1 - e0) * (t_s - t0) / (t1 - t0)
    }

    /// The trainee's time span the warping covers.
    pub fn trainee_span_s(&self) -> (f64, f64) {
        (self.pairs_s[0].0, self.pairs_s[self.pairs_s.len() - 1].0)
    }
}

/// One instrument's expert, as the replay draws it.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpertPath {
    /// The trainee's device it is aligned with.
    pub device_id: u8,
    /// `left`, `right`, `instrument`: how the bridge matched the expert's instrument.
    pub role: String,
    /// The expert's name (the lab's view; a share link's is anonymous).
    pub expert_name: Option<String>,
    /// Mean distance between aligned points, metres.
    pub dtw_distance_m: f64,
    /// The expert's tip in the trainee's pivot frame (turned by the aligned heading),
    /// timed on the expert's clock.
    pub tip_m: Track,
    pub warp: Warp,
}

impl ExpertPath {
    /// The expert's time span.
    pub fn span_s(&self) -> (f64, f64) {
        let t = |p: Option<&PathPoint>| p.map_or(0.0, |p| p.t_s);
        (
            t(self.tip_m.points().first()),
            t(self.tip_m.points().last()),
        )
    }
}

/// The part of the assessment answer read here.
#[derive(Debug, Deserialize)]
pub struct AssessmentAnswer {
    #[serde(default)]
    pub expert_sessions: usize,
    #[serde(default)]
    pub instruments: Vec<InstrumentAnswer>,
}

/// One instrument of the answer.
#[derive(Debug, Deserialize)]
pub struct InstrumentAnswer {
    pub device_id: u8,
    pub role: String,
    #[serde(default)]
    pub error: Option<String>,
    #[serde(default)]
    pub expert: Option<OverlayAnswer>,
}

/// `instruments[].expert`.
#[derive(Debug, Deserialize)]
pub struct OverlayAnswer {
    #[serde(default)]
    pub trainee: Option<String>,
    pub dtw_distance_m: f64,
    pub pairs_s: Vec<[f64; 2]>,
    pub tip_m: Vec<[f32; 3]>,
    #[serde(default)]
    pub time_s: Vec<f64>,
}

/// The experts to draw, or why there are none, in a sentence for the page.
pub fn experts_of(answer: AssessmentAnswer) -> Result<Vec<ExpertPath>, String> {
    if answer.expert_sessions == 0 {
        return Err(
            "no expert session of this task yet: record one with \"expert reference\" ticked"
                .to_owned(),
        );
    }
    let mut experts = Vec::new();
    let mut reasons = Vec::new();
    for inst in answer.instruments {
        let Some(overlay) = inst.expert else {
            reasons.push(match inst.error {
                Some(error) => format!("{}: {error}", inst.role),
                None => format!("{}: no expert path to align with", inst.role),
            });
            continue;
        };
        if overlay.time_s.len() != overlay.tip_m.len() {
            reasons.push(format!(
                "{}: the bridge sent {} expert points and {} times; update the bridge",
                inst.role,
                overlay.tip_m.len(),
                overlay.time_s.len()
            ));
            continue;
        }
        let warp = match Warp::new(&overlay.pairs_s) {
            Ok(warp) => warp,
            Err(why) => {
                reasons.push(format!("{}: {why}", inst.role));
                continue;
            }
        };
        let points = overlay
            .tip_m
            .iter()
            .zip(&overlay.time_s)
            .map(|(p, &t_s)| PathPoint {
                t_s,
                position_m: DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])),
            });
        experts.push(ExpertPath {
            device_id: inst.device_id,
            role: inst.role,
            expert_name: overlay.trainee.filter(|n| !n.trim().is_empty()),
            dtw_distance_m: overlay.dtw_distance_m,
            tip_m: Track::from_points(points),
            warp,
        });
    }
    if experts.is_empty() {
        return Err(reasons.join("; "));
    }
    Ok(experts)
}

/// Colour of the expert's path, old (`age` 0) to new (1): ivory. Warm, so it is never taken
/// for the scene's neutral whites and greys (cursor markers, ports, drop lines, the grid),
/// and far lighter and less saturated than device 0's orange; dark to bright keeps "newer
/// is brighter".
pub fn expert_colour(age: f32) -> [f32; 3] {
    let (old, new) = ([0.40, 0.36, 0.28], [0.97, 0.90, 0.72]);
    let age = if age.is_nan() {
        1.0
    } else {
        age.clamp(0.0, 1.0)
    };
    [0, 1, 2].map(|c| old[c] + (new[c] - old[c]) * age)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answer(json: serde_json::Value) -> AssessmentAnswer {
        serde_json::from_value(json).unwrap()
    }

    #[test]
    fn the_warp_interpolates_between_pairs_and_holds_at_the_ends() {
        // The expert took twice as long over the first part, then held still.
        let warp = Warp::new(&[[10.0, 5.0], [12.0, 9.0], [12.0, 10.0], [14.0, 10.0]]).unwrap();
        assert_eq!(warp.expert_time_s(0.0), 5.0);
        assert_eq!(warp.expert_time_s(11.0), 7.0);
        // Where the trainee stands still the expert jumps to the last pair at that time.
        assert_eq!(warp.expert_time_s(12.0), 10.0);
        assert_eq!(warp.expert_time_s(13.0), 10.0);
        assert_eq!(warp.expert_time_s(99.0), 10.0);
        assert_eq!(warp.trainee_span_s(), (10.0, 14.0));
        // Monotone all along.
        let times: Vec<f64> = (0..300)
            .map(|k| warp.expert_time_s(k as f64 * 0.05))
            .collect();
        assert!(times.windows(2).all(|w| w[1] >= w[0]));
    }

    #[test]
    fn a_warp_that_goes_back_or_is_empty_is_refused() {
        assert!(Warp::new(&[]).is_err());
        assert!(Warp::new(&[[1.0, 2.0], [0.5, 3.0]]).is_err());
        assert!(Warp::new(&[[1.0, 2.0], [1.5, 1.0]]).is_err());
        assert!(Warp::new(&[[1.0, f64::NAN]]).is_err());
    }

    #[test]
    fn an_assessment_answer_becomes_one_expert_per_aligned_instrument() {
        let a = answer(serde_json::json!({
            "expert_sessions": 2,
            "instruments": [
                {"device_id": 0, "role": "left", "error": null, "expert": {
                    "trainee": "Expert A", "dtw_distance_m": 0.012, "heading_rad": 0.3,
                    "experts_compared": 2,
                    "pairs_s": [[8.0, 7.0], [20.0, 15.0]],
                    "tip_m": [[0.0, 0.0, -0.1], [0.01, 0.0, -0.1], [0.02, 0.0, -0.1]],
                    "time_s": [7.0, 11.0, 15.0]}},
                {"device_id": 1, "role": "right", "error": "right: the calibration did not converge", "expert": null}
            ]
        }));
        let experts = experts_of(a).unwrap();
        assert_eq!(experts.len(), 1);
        let e = &experts[0];
        assert_eq!((e.device_id, e.role.as_str()), (0, "left"));
        assert_eq!(e.expert_name.as_deref(), Some("Expert A"));
        assert_eq!(e.span_s(), (7.0, 15.0));
        // Halfway through the trainee's span is halfway through the expert's: the middle point.
        let t_e = e.warp.expert_time_s(14.0);
        assert_eq!(t_e, 11.0);
        let p = e.tip_m.position_at(t_e).unwrap();
        assert!((p - DVec3::new(0.01, 0.0, -0.1)).length() < 1e-7);
    }

    #[test]
    fn no_expert_says_why_in_words() {
        let none = answer(serde_json::json!({"expert_sessions": 0, "instruments": []}));
        assert!(experts_of(none).unwrap_err().contains("expert reference"));
        let unaligned = answer(serde_json::json!({
            "expert_sessions": 1,
            "instruments": [{"device_id": 0, "role": "left", "error": "no initial rest", "expert": null}]
        }));
        assert_eq!(experts_of(unaligned).unwrap_err(), "left: no initial rest");
        let old_bridge = answer(serde_json::json!({
            "expert_sessions": 1,
            "instruments": [{"device_id": 0, "role": "left", "expert": {
                "dtw_distance_m": 0.01, "pairs_s": [[0.0, 0.0]], "tip_m": [[0.0, 0.0, 0.0]]}}]
        }));
        assert!(experts_of(old_bridge)
            .unwrap_err()
            .contains("update the bridge"));
    }

    #[test]
    fn modes_round_trip_through_their_keys_and_cycle() {
        for mode in CompareMode::ALL {
            assert_eq!(CompareMode::from_key(mode.key()), Some(mode));
        }
        assert_eq!(CompareMode::from_key("sideways"), None);
        assert_eq!(CompareMode::Off.next(), CompareMode::Overlay);
        assert_eq!(CompareMode::SideBySide.next(), CompareMode::Off);
        assert_eq!(CompareMode::SideBySide.views(), 2);
        assert_eq!(CompareMode::Overlay.views(), 1);
    }

    #[test]
    fn the_expert_is_ivory_dark_to_bright() {
        let (old, new) = (expert_colour(0.0), expert_colour(1.0));
        assert!(new.iter().zip(&old).all(|(n, o)| n > o));
        for age in [0.0, 0.5, 1.0] {
            let [r, g, b] = expert_colour(age);
            // Warm (red over blue), unlike the neutral markers; not saturated like orange.
            assert!(
                r - b > 0.1 && r - b < 0.3 && g < r && g > r - 0.1,
                "{age}: {r} {g} {b}"
            );
        }
    }
}
