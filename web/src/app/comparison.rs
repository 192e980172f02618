//! The replay's comparison with an expert, on the page: the closest expert's aligned tip
//! path placed at the trainee's ports, its cursor at the time the warping pairs match to
//! the trainee's ([`crate::compare`] decides that; this draws it), the controls (off /
//! overlay / side by side), the note on who the expert is, and the side-by-side captions.
//!
//! The replay view lays out and draws the expert's path strip with the devices' (same
//! colouring by time, same cut at the cursor); this module adds what is the expert's
//! alone: the joining line of the overlay, the port and shaft of the side-by-side view.

use glam::Vec3;
use wasm_bindgen::prelude::*;
use web_sys::{Document, Element, HtmlElement};

use super::dom;
use crate::compare::{expert_colour, CompareMode, ExpertPath};
use crate::geometry::LineVertex;
use crate::instrument::{
    css_gradient_of, css_ramp, legend_stripes, port_segments, DeviceSettings, ModeChoice,
};
use crate::pane::Pane;
use crate::path::PathPoint;
use crate::replay::{Recording, Track};
use crate::sessions::format_seconds;

/// Length of an expert's shaft drawn outside the port, metres (the overlay has the tip
/// alone; the shaft runs from it through the port).
const EXPERT_SHAFT_OUTSIDE_M: f32 = 0.15;
/// Colour of the line joining the trainee's cursor to the expert's aligned one.
const ALIGNED_LINK_SRGBA: [f32; 4] = [0.80, 0.80, 0.82, 1.0];
/// The note while the assessment has not answered.
const LOADING_NOTE: &str = "aligning with the expert…";

/// An expert's path where the replay draws it: at the port of the trainee's instrument it
/// is aligned with.
#[derive(Debug)]
pub struct SceneExpert {
    pub path: ExpertPath,
    /// `path.tip_m` in the scene frame.
    pub scene: Track,
}

impl SceneExpert {
    /// The expert's time matched to the trainee's `t_s`.
    pub fn time_at(&self, t_s: f64) -> f64 {
        self.path.warp.expert_time_s(t_s)
    }
}

/// How far the comparison has come.
#[derive(Debug)]
enum State {
    /// The assessment has not answered yet.
    Loading,
    /// Why there is none, in words for the controls' note.
    Unavailable(String),
    Ready(Vec<SceneExpert>),
}

/// Where an expert's cursor is this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cursor {
    device_id: u8,
    t_expert_s: f64,
    /// Between the trainee's tip and the expert's aligned tip, metres.
    gap_m: Option<f64>,
    /// The expert's depth there (pivot to tip), metres.
    depth_m: Option<f64>,
}

/// The comparison's elements.
#[derive(Debug)]
struct Controls {
    canvas: Element,
    buttons: Vec<HtmlElement>,
    note: Element,
    captions: Element,
    caption_you: Element,
    caption_expert: Element,
    legend_bar: HtmlElement,
    /// What the captions and `data-expert-cursors` show now.
    shown: Option<String>,
}

/// The comparison's state and its part of the page.
#[derive(Debug)]
pub struct Comparison {
    /// The mode asked for (`compare=` in the URL, the controls, `c`).
    asked: CompareMode,
    /// Experts that arrived before the recording (placed once its ports are known).
    waiting: Option<Vec<ExpertPath>>,
    state: State,
    cursors: Vec<Cursor>,
    ui: Controls,
}

impl Comparison {
    pub fn new(document: &Document, canvas: Element, asked: CompareMode) -> Result<Self, JsValue> {
        let buttons = dom::segmented(
            document,
            "rp-compare",
            CompareMode::ALL
                .iter()
                .map(|m| (m.label().to_owned(), ("data-compare", m.key().to_owned())))
                .collect(),
        )?;
        let mut comparison = Self {
            asked,
            waiting: None,
            state: State::Loading,
            cursors: Vec::new(),
            ui: Controls {
                canvas,
                buttons,
                note: dom::element_by_id(document, "rp-compare-note")?,
                captions: dom::element_by_id(document, "pane-captions")?,
                caption_you: dom::element_by_id(document, "pane-you")?,
                caption_expert: dom::element_by_id(document, "pane-expert")?,
                legend_bar: dom::typed_by_id(document, "legend-bar")?,
                shown: None,
            },
        };
        comparison.refresh();
        Ok(comparison)
    }

    /// The assessment's answer: the experts, or why there are none.
    pub fn arrived(&mut self, experts: Result<Vec<ExpertPath>, String>) {
        match experts {
            Ok(experts) => self.waiting = Some(experts),
            Err(why) => self.state = State::Unavailable(why),
        }
    }

    /// True until the assessment has answered and its experts are placed.
    pub fn is_loading(&self) -> bool {
        matches!(self.state, State::Loading)
    }

    /// Puts each waiting expert at the port of the trainee's instrument it is aligned
    /// with. A device the replay tracks in free mode has no tip to compare (the bridge
    /// aligned its instrument-mode tip): its expert is left out, and the note says why.
    /// True when experts were placed.
    pub fn place(&mut self, recording: &Recording) -> bool {
        let Some(experts) = self.waiting.take() else {
            return false;
        };
        let settings_of = |id: u8| {
            recording
                .settings
                .get(&id)
                .copied()
                .unwrap_or_else(|| DeviceSettings::default_for(id))
        };
        let (placed, free): (Vec<_>, Vec<_>) = experts
            .into_iter()
            .partition(|e| settings_of(e.device_id).mode == ModeChoice::Instrument);
        if placed.is_empty() {
            let ids: Vec<String> = free.iter().map(|e| e.device_id.to_string()).collect();
            self.state = State::Unavailable(format!(
                "the expert is compared in instrument mode: set device {} to instrument mode",
                ids.join(" and ")
            ));
            return true;
        }
        let placed = placed
            .into_iter()
            .map(|path| {
                let settings = settings_of(path.device_id);
                let scene = Track::from_points(path.tip_m.points().iter().map(|p| PathPoint {
                    t_s: p.t_s,
                    position_m: settings.to_scene(p.position_m),
                }));
                SceneExpert { path, scene }
            })
            .collect();
        self.state = State::Ready(placed);
        true
    }

    /// The experts placed (none until then).
    pub fn experts(&self) -> &[SceneExpert] {
        match &self.state {
            State::Ready(experts) => experts,
            State::Loading | State::Unavailable(_) => &[],
        }
    }

    /// The comparison drawn: the one asked for, when there is an expert.
    pub fn mode(&self) -> CompareMode {
        if self.experts().is_empty() {
            CompareMode::Off
        } else {
            self.asked
        }
    }

    /// Asks for `mode`.
    pub fn ask(&mut self, mode: CompareMode) {
        self.asked = mode;
        self.refresh();
    }

    /// Asks for the next mode, round (the `c` key).
    pub fn ask_next(&mut self) {
        self.ask(self.asked.next());
    }

    /// The experts' scene bounds, when they are drawn (the camera frames them too).
    pub fn bounds_m(&self) -> impl Iterator<Item = (glam::DVec3, glam::DVec3)> + '_ {
        let drawn = self.mode() != CompareMode::Off;
        self.experts()
            .iter()
            .filter(move |_| drawn)
            .filter_map(|e| e.scene.bounds_m())
    }

    /// The colour legend's caption, `replay` being the replay's own.
    pub fn legend_text(&self, replay: String) -> String {
        match self.mode() {
            CompareMode::Off => replay,
            CompareMode::Overlay => {
                format!("{replay} · ivory: the expert, aligned; the grey line joins matched points")
            }
            CompareMode::SideBySide => format!("{replay} · right: the expert, aligned"),
        }
    }

    /// Which pane the experts are drawn in.
    pub fn pane(&self) -> usize {
        self.mode().views() - 1
    }

    /// Each expert's cursor at the trainee's `t_s`: joined to the trainee's cursor in one
    /// view, or through the same port in the second (`panes[1]`).
    pub fn draw(&mut self, recording: &Recording, t_s: f64, port_size_m: f32, panes: &mut [Pane]) {
        self.cursors.clear();
        let mode = self.mode();
        let experts = match &self.state {
            State::Ready(experts) => experts,
            State::Loading | State::Unavailable(_) => return,
        };
        for e in experts {
            let t_expert_s = e.time_at(t_s);
            let expert_tip = e.scene.position_at(t_expert_s);
            let trainee_tip = recording
                .tracks
                .get(&e.path.device_id)
                .and_then(|t| t.position_at(t_s));
            self.cursors.push(Cursor {
                device_id: e.path.device_id,
                t_expert_s,
                gap_m: expert_tip.zip(trainee_tip).map(|(a, b)| a.distance(b)),
                // The overlay is in the pivot frame: the tip's distance from the origin.
                depth_m: e.path.tip_m.position_at(t_expert_s).map(|p| p.length()),
            });
            let Some(expert_tip) = expert_tip.map(|p| p.as_vec3()) else {
                continue;
            };
            match mode {
                CompareMode::Off => {}
                CompareMode::Overlay => {
                    if let Some(trainee_tip) = trainee_tip {
                        panes[0].markers.extend([
                            LineVertex::new(trainee_tip.as_vec3(), ALIGNED_LINK_SRGBA),
                            LineVertex::new(expert_tip, ALIGNED_LINK_SRGBA),
                        ]);
                    }
                }
                CompareMode::SideBySide => {
                    if let (Some(settings), Some(pane)) =
                        (recording.settings.get(&e.path.device_id), panes.get_mut(1))
                    {
                        port_segments(settings.port_m(), port_size_m, &mut pane.markers);
                        expert_shaft(expert_tip, settings.port_m(), &mut pane.markers);
                    }
                }
            }
        }
    }

    /// The buttons and the note, the legend's stripes, and `data-compare`, `data-experts`,
    /// as the state and the mode are now.
    pub fn refresh(&mut self) {
        let mode = self.mode();
        let count = self.experts().len();
        let ready = count > 0;
        for (button, choice) in self.ui.buttons.iter().zip(CompareMode::ALL) {
            let _ = if ready {
                button.remove_attribute("disabled")
            } else {
                button.set_attribute("disabled", "")
            };
            let _ = button.set_attribute("aria-pressed", &(choice == mode).to_string());
        }
        let note = match &self.state {
            State::Loading => LOADING_NOTE.to_owned(),
            State::Unavailable(why) => why.clone(),
            State::Ready(experts) => experts
                .iter()
                .map(|e| {
                    let who = e.path.expert_name.as_deref().unwrap_or("closest expert");
                    format!(
                        "{}: {who}, {:.0} mm apart on average",
                        e.path.role,
                        e.path.dtw_distance_m * 1e3
                    )
                })
                .collect::<Vec<_>>()
                .join(" · "),
        };
        let ui = &mut self.ui;
        ui.note.set_text_content(Some(&note));
        let _ = ui.canvas.set_attribute("data-compare", mode.key());
        let _ = ui.canvas.set_attribute("data-experts", &count.to_string());
        dom::set_shown(&ui.captions, mode == CompareMode::SideBySide);
        // The legend gains the expert's ramp while it is drawn.
        let mut ramps = vec![css_ramp(0), css_ramp(1)];
        if mode != CompareMode::Off {
            ramps.push(css_gradient_of(expert_colour));
        }
        let _ = ui
            .legend_bar
            .style()
            .set_property("background", &legend_stripes(&ramps));
        ui.shown = None;
    }

    /// Where the expert cursors are: the side-by-side captions, and `data-expert-cursors`
    /// (JSON: the trainee's time and each expert's matched time, depth and distance) for
    /// tests. `t_s` is the trainee's time on the device clock, `t0_s` the recording's
    /// start on it, `trainee` their name.
    pub fn sync_readout(&mut self, t_s: f64, t0_s: f64, trainee: &str) {
        let mode = self.mode();
        if mode == CompareMode::Off {
            return;
        }
        let readout = serde_json::json!({
            "t_s": (t_s * 1e3).round() / 1e3,
            "experts": self.cursors.iter().map(|c| serde_json::json!({
                "device_id": c.device_id,
                "t_expert_s": (c.t_expert_s * 1e3).round() / 1e3,
                "gap_mm": c.gap_m.map(|g| (g * 1e4).round() / 10.0),
                "depth_mm": c.depth_m.map(|d| (d * 1e4).round() / 10.0),
            })).collect::<Vec<_>>(),
        })
        .to_string();
        if self.ui.shown.as_deref() == Some(readout.as_str()) {
            return;
        }
        let _ = self
            .ui
            .canvas
            .set_attribute("data-expert-cursors", &readout);
        if mode == CompareMode::SideBySide {
            let (you, expert) = self.captions(t_s - t0_s, trainee);
            self.ui.caption_you.set_text_content(Some(&you));
            self.ui.caption_expert.set_text_content(Some(&expert));
        }
        self.ui.shown = Some(readout);
    }

    /// The two views' captions: who and when (`replay_s` into the replay), and for the
    /// expert where each instrument is in its own recording, how deep, and how far from
    /// the trainee's.
    fn captions(&self, replay_s: f64, trainee: &str) -> (String, String) {
        let you = match trainee {
            "" => format!("You · {}", format_seconds(replay_s)),
            name => format!("You · {name} · {}", format_seconds(replay_s)),
        };
        let mut names: Vec<&str> = self
            .experts()
            .iter()
            .filter_map(|e| e.path.expert_name.as_deref())
            .collect();
        names.dedup();
        let who = if names.is_empty() {
            "Expert".to_owned()
        } else {
            format!("Expert · {}", names.join(", "))
        };
        let mm = |x: Option<f64>, what: &str| {
            x.map_or(String::new(), |x| format!(", {:.0} mm {what}", x * 1e3))
        };
        let at = self
            .experts()
            .iter()
            .zip(&self.cursors)
            .map(|(e, c)| {
                format!(
                    "{} at {}{}{}",
                    e.path.role,
                    format_seconds(c.t_expert_s),
                    mm(c.depth_m, "deep"),
                    mm(c.gap_m, "apart")
                )
            })
            .collect::<Vec<_>>()
            .join(" · ");
        (you, format!("{who} · aligned: {at}"))
    }
}

/// An expert's shaft: from its tip through the port, and on outside it.
fn expert_shaft(tip_m: Vec3, port_m: Vec3, out: &mut Vec<LineVertex>) {
    let outward = (port_m - tip_m).normalize_or_zero();
    let [r, g, b] = expert_colour(1.0);
    let outer_m = port_m + outward * EXPERT_SHAFT_OUTSIDE_M;
    out.extend([tip_m, port_m, port_m, outer_m].map(|p| LineVertex::new(p, [r, g, b, 1.0])));
}
