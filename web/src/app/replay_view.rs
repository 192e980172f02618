//! The replay of a recorded session: fetching it, tracking it with `core` in pieces (the
//! page stays responsive and shows progress), and the controls: play/pause, seek, step,
//! speed, and the keyboard.
//!
//! With an expert session of the same task, the replay also compares
//! ([`crate::compare`]): the closest expert's tip path, as the bridge aligned it, either
//! overlaid on the trainee's or in a second view beside it, its cursor moving with the
//! trainee's along the warping path.

use std::cell::RefCell;
use std::rc::Rc;

use glam::Vec3;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{
    Document, Element, HtmlElement, HtmlInputElement, HtmlProgressElement, KeyboardEvent,
};

use super::api::{self, ApiError};
use super::comparison::Comparison;
use super::dom;
use super::instruments::{self, CardContent};
use super::{App, Mode, Pane};
use crate::compare::{expert_colour, experts_of, AssessmentAnswer, CompareMode, ExpertPath};
use crate::geometry::{device_path_strip, dimmed, marker_segments, ramp_path_strip, LineVertex};
use crate::instrument::{
    calibration_view, port_segments, shaft_segments, shown_depth_m, CalibrationView, ModeChoice,
    Readout,
};
use crate::path::PathPoint;
use crate::playback::{speed_label, Playback, SHORT_STEP_S, SPEEDS};
use crate::replay::{Recording, RecordingBuilder, Track};
use crate::route::ReplaySource;
use crate::sessions::{task_label, Session};
use crate::status::{path_legend_text, replay_legend_text, ReplayState, ReplayStatus};

/// Bytes fed to the tracker between checks of the time budget.
const PIECE_BYTES: usize = 64 * 1024;
/// Longest stretch of tracking before the page gets to paint (ms).
const TRACKING_BUDGET_MS: f64 = 40.0;

/// What the controls and keys ask of the replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Control {
    Toggle,
    StepFrames(i32),
    StepSeconds(f64),
    SeekS(f64),
    Speed(usize),
    Faster,
    Slower,
    /// The user holds the slider: the clock must not move it under them.
    Scrubbing(bool),
    Compare(CompareMode),
    /// The next comparison mode (the `c` key).
    NextCompare,
}

/// Whose path a strip is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Source {
    Device(u8),
    /// Index in `Comparison::experts`.
    Expert(usize),
}

/// Where one path's strips lie in the uploaded vertices.
#[derive(Clone, Copy, Debug)]
struct Layout {
    source: Source,
    /// First vertex of the coloured copy.
    coloured: u32,
    /// First vertex of the dimmed copy.
    dimmed: u32,
    len: u32,
}

/// What the loading task has for the view: it runs from the page's first moment, while the
/// GPU starts, and the view takes its results on the next frame.
#[derive(Debug, Default)]
pub struct Inbox {
    session: Option<Session>,
    progress: Option<u8>,
    outcome: Option<Result<Recording, ApiError>>,
    /// The aligned experts, or why there are none.
    experts: Option<Result<Vec<ExpertPath>, String>>,
}

/// The replay's state and its part of the page.
#[derive(Debug)]
pub struct ReplayView {
    pub status: ReplayStatus,
    inbox: Option<Rc<RefCell<Inbox>>>,
    read_only: bool,
    recording: Option<Recording>,
    playback: Playback,
    t0_s: f64,
    t_range_s: (f64, f64),
    layouts: Vec<Layout>,
    scrubbing: bool,
    drawn_reported: bool,
    /// The expert, overlaid or beside the trainee.
    comparison: Comparison,
    ui: Controls,
}

/// The page's replay elements.
#[derive(Debug)]
struct Controls {
    canvas: Element,
    bar: Element,
    play: HtmlElement,
    seek: HtmlInputElement,
    time: Element,
    duration: Element,
    speeds: Vec<HtmlElement>,
    notice: Element,
    notice_title: Element,
    notice_text: Element,
    notice_progress: HtmlProgressElement,
    /// What the controls show now: (cursor ms, playing, speed index, duration ms).
    shown: Option<(i64, bool, usize, i64)>,
}

impl ReplayView {
    /// The view of the replay `inbox` is loading (`None`: a link that cannot exist).
    pub fn new(
        document: &Document,
        canvas: Element,
        inbox: Option<Rc<RefCell<Inbox>>>,
        read_only: bool,
        compare: CompareMode,
    ) -> Result<Self, JsValue> {
        let speeds = dom::segmented(
            document,
            "rp-speeds",
            SPEEDS
                .iter()
                .enumerate()
                .map(|(index, &speed)| (speed_label(speed), ("data-speed", index.to_string())))
                .collect(),
        )?;
        let comparison = Comparison::new(document, canvas.clone(), compare)?;
        let ui = Controls {
            canvas,
            bar: dom::element_by_id(document, "replay-bar")?,
            play: dom::typed_by_id(document, "rp-play")?,
            seek: dom::typed_by_id(document, "rp-seek")?,
            time: dom::element_by_id(document, "rp-time")?,
            duration: dom::element_by_id(document, "rp-duration")?,
            speeds,
            notice: dom::element_by_id(document, "notice")?,
            notice_title: dom::element_by_id(document, "notice-title")?,
            notice_text: dom::element_by_id(document, "notice-text")?,
            notice_progress: dom::typed_by_id(document, "notice-progress")?,
            shown: None,
        };
        let mut view = Self {
            status: ReplayStatus::new(),
            inbox,
            read_only,
            recording: None,
            playback: Playback::new(0.0, 1e-3),
            t0_s: 0.0,
            t_range_s: (0.0, 0.0),
            layouts: Vec::new(),
            scrubbing: false,
            drawn_reported: false,
            comparison,
            ui,
        };
        if view.inbox.is_some() {
            view.notice("Loading the recording…", "", Some(0));
        } else {
            view.set_not_found();
        }
        Ok(view)
    }

    /// Takes what the loading task has brought since the last frame. True when the
    /// recording arrived: its vertices are then in `vertices`, to upload.
    pub fn take_inbox(&mut self, vertices: &mut Vec<LineVertex>) -> bool {
        let Some(inbox) = &self.inbox else {
            return false;
        };
        let (session, progress, outcome, experts) = {
            let mut inbox = inbox.borrow_mut();
            (
                inbox.session.take(),
                inbox.progress.take(),
                inbox.outcome.take(),
                inbox.experts.take(),
            )
        };
        if let Some(session) = session {
            self.set_session(&session);
        }
        if let Some(percent) = progress {
            self.set_progress(percent);
        }
        let mut changed = false;
        if let Some(experts) = experts {
            self.comparison.arrived(experts);
            changed = true;
        }
        if let Some(outcome) = outcome {
            match outcome {
                Ok(recording) => {
                    self.set_recording(recording);
                    changed = true;
                }
                Err(error) if error.not_found() => self.set_not_found(),
                Err(error) => self.set_failed(&error),
            }
        }
        let Some(recording) = &self.recording else {
            return false;
        };
        changed |= self.comparison.place(recording);
        if !self.comparison.is_loading() {
            // Both answers are in.
            self.inbox = None;
        }
        if changed {
            self.lay_out(vertices);
            self.comparison.refresh();
        }
        changed
    }

    fn notice(&self, title: &str, text: &str, progress_percent: Option<u8>) {
        let ui = &self.ui;
        ui.notice_title.set_text_content(Some(title));
        ui.notice_text.set_text_content(Some(text));
        match progress_percent {
            Some(percent) => {
                ui.notice_progress.set_value(f64::from(percent));
                dom::set_shown(&ui.notice_progress, true);
            }
            None => dom::set_shown(&ui.notice_progress, false),
        }
        dom::set_shown(&ui.notice, true);
    }

    fn set_session(&mut self, session: &Session) {
        self.status.trainee = session.trainee_label().to_owned();
        self.status.task = task_label(&session.task);
        if session.task.trim().is_empty() {
            self.status.task = "no task".to_owned();
        }
    }

    fn set_progress(&mut self, percent: u8) {
        self.status.state = ReplayState::Tracking(percent);
        self.notice(
            "Tracking the recording…",
            &format!("{percent} %"),
            Some(percent),
        );
    }

    fn set_not_found(&mut self) {
        self.status.state = ReplayState::NotFound;
        let advice = if self.read_only {
            "Ask whoever sent it for a new link."
        } else {
            "It may have been deleted. Pick another from the sessions list."
        };
        self.notice("This link was revoked or never existed", advice, None);
    }

    fn set_failed(&mut self, error: &ApiError) {
        self.status.state = ReplayState::Failed(error.message.clone());
        self.notice("The recording could not be loaded", &error.message, None);
    }

    /// Takes the tracked recording.
    fn set_recording(&mut self, recording: Recording) {
        self.t_range_s = recording.time_range_s().unwrap_or((0.0, 0.0));
        self.t0_s = self.t_range_s.0;
        self.playback = Playback::new(recording.duration_s(), recording.frame_s);
        // Opens on the whole path, coloured: play starts it again from the beginning.
        self.playback.seek(self.playback.duration_s());
        self.status.duration_s = self.playback.duration_s();
        self.status.state = ReplayState::Ready;
        if recording.stats.samples == 0 {
            self.notice(
                "This recording holds no samples",
                "Nothing was streaming while it recorded.",
                None,
            );
        } else {
            dom::set_shown(&self.ui.notice, false);
        }
        dom::set_shown(&self.ui.bar, true);
        let canvas = &self.ui.canvas;
        let _ = canvas.set_attribute("data-replay-samples", &recording.stats.samples.to_string());
        let _ = canvas.set_attribute("data-replay-points", &recording.point_count().to_string());
        let _ = canvas.set_attribute("data-replay-tracker", recording.tracker);
        self.recording = Some(recording);
    }

    /// How many views the canvas is split into.
    pub fn view_count(&self) -> usize {
        self.comparison.mode().views()
    }

    /// Lays out the vertices to upload into `vertices`: per path (each device's, then each
    /// expert's), the path coloured by time, then the same path dimmed.
    fn lay_out(&mut self, vertices: &mut Vec<LineVertex>) {
        vertices.clear();
        self.layouts.clear();
        let Some(recording) = &self.recording else {
            return;
        };
        let devices = recording
            .tracks
            .iter()
            .map(|(&id, track)| (Source::Device(id), track, self.t_range_s));
        let experts = self
            .comparison
            .experts()
            .iter()
            .enumerate()
            .map(|(k, e)| (Source::Expert(k), &e.scene, e.path.span_s()));
        let layouts = &mut self.layouts;
        for (source, track, t_range_s) in devices.chain(experts) {
            let coloured = vertices.len() as u32;
            strip(source, track.points().iter().copied(), t_range_s, vertices);
            let len = vertices.len() as u32 - coloured;
            let dimmed_start = vertices.len() as u32;
            vertices.extend_from_within(coloured as usize..);
            dim_from(vertices, dimmed_start as usize);
            layouts.push(Layout {
                source,
                coloured,
                dimmed: dimmed_start,
                len,
            });
        }
    }

    /// What the camera frames: the recording, and the experts when they are drawn.
    pub fn bounds_m(&self) -> Option<(Vec3, Vec3)> {
        let experts = self.comparison.bounds_m();
        self.recording
            .as_ref()?
            .bounds_m()
            .into_iter()
            .chain(experts)
            .map(|(lo, hi)| (lo.as_vec3(), hi.as_vec3()))
            .reduce(|(a_lo, a_hi), (b_lo, b_hi)| (a_lo.min(b_lo), a_hi.max(b_hi)))
    }

    /// The colour legend's caption.
    pub fn legend_text(&self) -> String {
        if self.recording.is_none() {
            return path_legend_text(0.0);
        }
        self.comparison
            .legend_text(replay_legend_text(self.playback.duration_s()))
    }

    pub fn control(&mut self, control: Control) {
        if self.recording.is_none() {
            return;
        }
        let p = &mut self.playback;
        match control {
            Control::Toggle => p.toggle(),
            Control::StepFrames(n) => p.step_frames(n),
            Control::StepSeconds(dt) => p.step_seconds(dt),
            Control::SeekS(t) => p.seek(t),
            Control::Speed(index) => p.set_speed_index(index),
            Control::Faster => p.faster(),
            Control::Slower => p.slower(),
            Control::Scrubbing(on) => self.scrubbing = on,
            Control::Compare(mode) => self.comparison.ask(mode),
            Control::NextCompare => self.comparison.ask_next(),
        }
    }

    /// Advances the clock and lays out this frame in `panes` (the first, and the second
    /// side by side): which parts of the uploaded strips to draw, and the cursors' markers
    /// plus the two short segments that join each strip to the exact cursor position.
    pub fn frame(
        &mut self,
        dt_s: f64,
        vertices: &[LineVertex],
        (marker_size_m, port_size_m): (f32, f32),
        panes: &mut [Pane],
    ) {
        for pane in panes.iter_mut() {
            pane.ranges.clear();
        }
        let Some(recording) = &self.recording else {
            return;
        };
        if !self.scrubbing {
            self.playback.advance(dt_s);
        }
        let t_s = self.t0_s + self.playback.position_s();
        let mode = self.comparison.mode();
        let experts = self.comparison.experts();
        let expert_pane = self.comparison.pane().min(panes.len() - 1);
        for layout in &self.layouts {
            let (track, t_s, t_range_s, pane) = match layout.source {
                Source::Device(id) => match recording.tracks.get(&id) {
                    Some(track) => (track, t_s, self.t_range_s, 0),
                    None => continue,
                },
                Source::Expert(_) if mode == CompareMode::Off => continue,
                Source::Expert(k) => {
                    let e = &experts[k];
                    (&e.scene, e.time_at(t_s), e.path.span_s(), expert_pane)
                }
            };
            draw_to_cursor(
                layout,
                track,
                (t_s, t_range_s),
                vertices,
                marker_size_m,
                &mut panes[pane],
            );
        }
        // Ports and shafts at the cursor.
        let markers = &mut panes[0].markers;
        for (&device_id, settings) in &recording.settings {
            if settings.mode != ModeChoice::Instrument {
                continue;
            }
            let port_m = settings.port_m();
            port_segments(port_m, port_size_m, markers);
            let at = recording
                .instruments
                .get(&device_id)
                .and_then(|i| i.at(t_s));
            if let Some((fix, _)) = at.filter(|(f, _)| f.tracking) {
                shaft_segments(
                    device_id,
                    fix.outer_m.as_vec3(),
                    port_m,
                    fix.tip_m.as_vec3(),
                    markers,
                );
            }
        }
        self.comparison.draw(recording, t_s, port_size_m, panes);
        self.status.t_s = self.playback.position_s();
        self.status.playing = self.playback.is_playing();
        self.status.speed = self.playback.speed();
    }

    /// Each device's card at the cursor.
    pub fn cards(&self) -> Vec<(u8, CardContent)> {
        let Some(recording) = &self.recording else {
            return Vec::new();
        };
        let t_s = self.t0_s + self.playback.position_s();
        recording
            .settings
            .iter()
            .map(|(&device_id, &settings)| {
                let at = recording
                    .instruments
                    .get(&device_id)
                    .and_then(|i| i.at(t_s));
                let readout = match (settings.mode, at) {
                    (ModeChoice::Instrument, Some((fix, calibration))) => {
                        let as_fix = laptrace_core::stream::InstrumentFix {
                            tip_m: fix.tip_m,
                            depth_m: fix.depth_m,
                            calibration,
                            tracking: fix.tracking,
                        };
                        Readout {
                            device_id,
                            mode: settings.mode,
                            depth_m: shown_depth_m(&as_fix),
                            calibration: calibration_view(settings.mode, Some(&as_fix), None),
                        }
                    }
                    (mode, _) => Readout {
                        device_id,
                        mode,
                        depth_m: None,
                        calibration: if mode == ModeChoice::Free {
                            CalibrationView::Free
                        } else {
                            CalibrationView::WaitingForRest
                        },
                    },
                };
                (device_id, CardContent { settings, readout })
            })
            .collect()
    }

    /// After a frame was drawn: the first one with the whole path says so (for the
    /// share-link-to-drawn-path time).
    pub fn drawn(&mut self) {
        if self.recording.is_some() && !self.drawn_reported {
            self.drawn_reported = true;
            let _ = self
                .ui
                .canvas
                .set_attribute("data-replay-drawn-ms", &format!("{:.0}", dom::now_ms()));
        }
    }

    /// Brings the controls up to date (only what changed).
    pub fn sync_controls(&mut self) {
        if self.recording.is_none() {
            return;
        }
        let p = &self.playback;
        let now = (
            (p.position_s() * 1000.0).round() as i64,
            p.is_playing(),
            p.speed_index(),
            (p.duration_s() * 1000.0).round() as i64,
        );
        let ui = &mut self.ui;
        let Some(before) = ui.shown.replace(now) else {
            ui.seek.set_max(&now.3.to_string());
            ui.duration
                .set_text_content(Some(&crate::sessions::format_seconds(p.duration_s())));
            return self.sync_all(now);
        };
        if before != now {
            self.sync_all(now);
        }
        let t_s = self.t0_s + self.playback.position_s();
        self.comparison
            .sync_readout(t_s, self.t0_s, &self.status.trainee);
    }

    fn sync_all(&mut self, (ms, playing, speed, duration_ms): (i64, bool, usize, i64)) {
        let ui = &self.ui;
        ui.seek.set_max(&duration_ms.to_string());
        if !self.scrubbing {
            ui.seek.set_value(&ms.to_string());
        }
        ui.time
            .set_text_content(Some(&crate::sessions::format_seconds(ms as f64 / 1000.0)));
        ui.play
            .set_text_content(Some(if playing { "❚❚" } else { "▶" }));
        let _ = ui
            .play
            .set_attribute("aria-label", if playing { "pause" } else { "play" });
        for (index, button) in ui.speeds.iter().enumerate() {
            let _ = button.set_attribute("aria-pressed", &(index == speed).to_string());
        }
    }
}

/// Appends the strip of `source`'s `points`, coloured by time over `t_range_s`: each device
/// in its hue, the experts in ivory.
fn strip(
    source: Source,
    points: impl Iterator<Item = PathPoint>,
    t_range_s: (f64, f64),
    out: &mut Vec<LineVertex>,
) {
    match source {
        Source::Device(id) => device_path_strip(id, points, t_range_s, out),
        Source::Expert(_) => ramp_path_strip(expert_colour, points, t_range_s, out),
    }
}

/// Draws `layout`'s path (tracked as `track`) in `pane` as it is at `t_s`: coloured up to
/// the cursor, dimmed after it, the cursor's marker, and the two short segments that join
/// the strips to the exact cursor position (between kept points).
fn draw_to_cursor(
    layout: &Layout,
    track: &Track,
    (t_s, t_range_s): (f64, (f64, f64)),
    vertices: &[LineVertex],
    marker_size_m: f32,
    pane: &mut Pane,
) {
    let k = (track.count_until(t_s) as u32).min(layout.len);
    pane.ranges.push(layout.coloured..layout.coloured + k);
    pane.ranges
        .push(layout.dimmed + k..layout.dimmed + layout.len);
    let Some(position) = track.position_at(t_s) else {
        return;
    };
    let cursor = position.as_vec3();
    let markers = &mut pane.markers;
    if k > 0 {
        let mut head = Vec::with_capacity(1);
        let point = PathPoint {
            t_s,
            position_m: position,
        };
        strip(layout.source, std::iter::once(point), t_range_s, &mut head);
        let before = vertices[(layout.coloured + k - 1) as usize];
        markers.extend([before, head[0]]);
    }
    if k < layout.len {
        let after = vertices[(layout.dimmed + k) as usize];
        markers.extend([LineVertex::new(cursor, after.colour_srgba), after]);
    }
    marker_segments(cursor, marker_size_m, markers);
}

/// Makes the tail of `vertices` from `start` the dimmed copy.
fn dim_from(vertices: &mut [LineVertex], start: usize) {
    for v in &mut vertices[start..] {
        *v = dimmed(*v);
    }
}

/// Starts fetching and tracking the replay of `source` now; the view takes the results
/// from the returned inbox.
pub fn start_loading(source: ReplaySource) -> Rc<RefCell<Inbox>> {
    let inbox = Rc::new(RefCell::new(Inbox::default()));
    wasm_bindgen_futures::spawn_local({
        let inbox = Rc::clone(&inbox);
        let source = source.clone();
        async move {
            let outcome = load(&inbox, &source).await;
            inbox.borrow_mut().outcome = Some(outcome);
        }
    });
    wasm_bindgen_futures::spawn_local({
        let inbox = Rc::clone(&inbox);
        async move {
            let experts = load_experts(&source).await;
            inbox.borrow_mut().experts = Some(experts);
        }
    });
    inbox
}

/// The experts the bridge aligned this session with, or why there are none.
async fn load_experts(source: &ReplaySource) -> Result<Vec<ExpertPath>, String> {
    let answer = async {
        let response = api::response(api::start("GET", &source.assessment_url(), None)?).await?;
        api::json_of::<AssessmentAnswer>(&response).await
    };
    match answer.await {
        Ok(answer) => experts_of(answer),
        Err(error) => Err(format!("no expert comparison: {}", error.message)),
    }
}

async fn load(inbox: &Rc<RefCell<Inbox>>, source: &ReplaySource) -> Result<Recording, ApiError> {
    // Both requests start now; the recording downloads while the details are read.
    let meta = api::start("GET", &source.meta_url(), None);
    let raw = api::start("GET", &source.raw_url(), None);
    let meta = api::response(meta?).await?;
    let session: Session = api::json_of(&meta).await?;
    // Each device as the session recorded it, else as this browser remembers it.
    let book = session.settings_book(instruments::remembered());
    inbox.borrow_mut().session = Some(session);
    let raw = api::response(raw?).await?;
    let bytes = api::bytes_of(&raw).await?;
    let fetched_ms = dom::now_ms();

    let mut builder = RecordingBuilder::new(book);
    let mut slice_start_ms = dom::now_ms();
    let mut done = 0;
    for piece in bytes.chunks(PIECE_BYTES) {
        builder.push(piece);
        done += piece.len();
        if dom::now_ms() - slice_start_ms > TRACKING_BUDGET_MS {
            inbox.borrow_mut().progress = Some((done * 100 / bytes.len().max(1)) as u8);
            dom::next_task().await;
            slice_start_ms = dom::now_ms();
        }
    }
    let recording = builder.finish();
    let tracked_ms = dom::now_ms();
    web_sys::console::info_1(
        &format!(
            "LapTrace replay: {} bytes fetched {fetched_ms:.0} ms after the page opened; {} \
             samples tracked ({} tracker) in {:.0} ms; {} path points",
            bytes.len(),
            recording.stats.samples,
            recording.tracker,
            tracked_ms - fetched_ms,
            recording.point_count()
        )
        .into(),
    );
    if let Some(canvas) = dom::document().and_then(|d| d.get_element_by_id("view")) {
        let _ = canvas.set_attribute("data-replay-fetched-ms", &format!("{fetched_ms:.0}"));
        let _ = canvas.set_attribute("data-replay-tracked-ms", &format!("{tracked_ms:.0}"));
    }
    Ok(recording)
}

/// Wires the replay controls and keys to the app.
pub fn attach_controls(app: &Rc<RefCell<App>>, document: &Document) -> Result<(), JsValue> {
    let send = {
        let app = Rc::clone(app);
        move |control: Control| {
            if let Mode::Replay(view) = &mut app.borrow_mut().mode {
                view.control(control);
            }
        }
    };
    let bar = dom::element_by_id(document, "replay-bar")?;
    dom::listen(&bar, "click", {
        let send = send.clone();
        move |event: web_sys::Event| {
            let Some(button) = event
                .target()
                .and_then(|t| t.dyn_into::<Element>().ok())
                .and_then(|t| t.closest("button").ok().flatten())
            else {
                return;
            };
            let attribute = |name: &str| button.get_attribute(name);
            if button.id() == "rp-play" {
                send(Control::Toggle);
            } else if let Some(dt) = attribute("data-step-s").and_then(|v| v.parse().ok()) {
                send(Control::StepSeconds(dt));
            } else if let Some(n) = attribute("data-step-frames").and_then(|v| v.parse().ok()) {
                send(Control::StepFrames(n));
            } else if let Some(i) = attribute("data-speed").and_then(|v| v.parse().ok()) {
                send(Control::Speed(i));
            } else if let Some(mode) = attribute("data-compare")
                .as_deref()
                .and_then(CompareMode::from_key)
            {
                send(Control::Compare(mode));
            }
            // Focus goes back to the page, so the space bar plays and pauses rather than
            // pressing this button again.
            if let Some(button) = button.dyn_ref::<HtmlElement>() {
                let _ = button.blur();
            }
        }
    })?;
    let seek: HtmlInputElement = dom::typed_by_id(document, "rp-seek")?;
    dom::listen(&seek, "input", {
        let send = send.clone();
        let seek = seek.clone();
        move |_event: web_sys::Event| {
            if let Ok(ms) = seek.value().parse::<f64>() {
                send(Control::SeekS(ms / 1000.0));
            }
        }
    })?;
    for (name, on) in [
        ("pointerdown", true),
        ("pointerup", false),
        ("change", false),
    ] {
        let send = send.clone();
        dom::listen(&seek, name, move |_event: web_sys::Event| {
            send(Control::Scrubbing(on))
        })?;
    }
    let window = web_sys::window().ok_or_else(|| JsValue::from_str("no window"))?;
    dom::listen(&window, "keydown", move |event: KeyboardEvent| {
        if event.ctrl_key() || event.meta_key() || event.alt_key() {
            return;
        }
        let target = event.target().and_then(|t| t.dyn_into::<Element>().ok());
        let tag = target.as_ref().map(|t| t.tag_name().to_lowercase());
        let typing = match tag.as_deref() {
            Some("textarea" | "select") => true,
            Some("input") => target
                .as_ref()
                .and_then(|t| t.get_attribute("type"))
                .is_none_or(|kind| kind != "range" && kind != "checkbox"),
            _ => false,
        };
        if typing {
            return;
        }
        // Space on a focused button or link is that control's own (keyboard users press
        // them so); everywhere else it plays and pauses.
        let on_control = matches!(tag.as_deref(), Some("button" | "a"));
        let control = match (event.key().as_str(), event.shift_key()) {
            (" ", _) if on_control => return,
            (" ", _) => Control::Toggle,
            ("ArrowLeft", false) => Control::StepSeconds(-SHORT_STEP_S),
            ("ArrowRight", false) => Control::StepSeconds(SHORT_STEP_S),
            ("ArrowLeft", true) | (",", _) => Control::StepFrames(-1),
            ("ArrowRight", true) | (".", _) => Control::StepFrames(1),
            ("+" | "]", _) => Control::Faster,
            ("-" | "[", _) => Control::Slower,
            ("c", _) => Control::NextCompare,
            _ => return,
        };
        event.prevent_default();
        send(control);
    })?;
    Ok(())
}
