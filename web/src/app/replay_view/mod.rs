//! The replay of a recorded session on the page: the view's state as the recording and
//! the experts arrive, and each frame at the time cursor (the paths through
//! `crate::replay_scene`, the instruments and their cards through `crate::instrument`,
//! as the live view draws them). Loading is `loading`, the controls are `controls`.
//!
//! With an expert session of the same task, the replay also compares
//! ([`crate::compare`]): the closest expert's tip path, as the bridge aligned it, either
//! overlaid on the trainee's or in a second view beside it, its cursor moving with the
//! trainee's along the warping path.

mod controls;
mod loading;

use std::cell::RefCell;
use std::rc::Rc;

use glam::Vec3;
use wasm_bindgen::prelude::*;
use web_sys::{Document, Element, HtmlProgressElement};

use super::api::ApiError;
use super::comparison::Comparison;
use super::dom;
use super::instruments::CardContent;
use crate::compare::CompareMode;
use crate::geometry::LineVertex;
use crate::instrument::{
    instrument_segments, tip_is_known, MarkerSizes, ModeChoice, Readout, ShaftAt,
};
use crate::pane::Pane;
use crate::playback::Playback;
use crate::replay::Recording;
use crate::replay_scene::{draw_to_cursor, lay_out, Layout, PathSource};
use crate::sessions::{task_label, Session};
use crate::status::{path_legend_text, replay_legend_text, ReplayState, ReplayStatus};

use self::controls::Bar;
pub use self::controls::{attach_controls, Control};
pub use self::loading::{start_loading, Inbox};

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
    /// The canvas, whose `data-replay-*` attributes tell the tests how loading went.
    canvas: Element,
    bar: Bar,
    notice: Notice,
}

/// The box over the canvas that says what the replay is waiting for or why it failed.
#[derive(Debug)]
struct Notice {
    root: Element,
    title: Element,
    text: Element,
    progress: HtmlProgressElement,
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
        let comparison = Comparison::new(document, canvas.clone(), compare)?;
        let notice = Notice {
            root: dom::element_by_id(document, "notice")?,
            title: dom::element_by_id(document, "notice-title")?,
            text: dom::element_by_id(document, "notice-text")?,
            progress: dom::typed_by_id(document, "notice-progress")?,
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
            canvas,
            bar: Bar::new(document)?,
            notice,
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
        let notice = &self.notice;
        notice.title.set_text_content(Some(title));
        notice.text.set_text_content(Some(text));
        match progress_percent {
            Some(percent) => {
                notice.progress.set_value(f64::from(percent));
                dom::set_shown(&notice.progress, true);
            }
            None => dom::set_shown(&notice.progress, false),
        }
        dom::set_shown(&notice.root, true);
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
            dom::set_shown(&self.notice.root, false);
        }
        self.bar.show();
        let canvas = &self.canvas;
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
        let Some(recording) = &self.recording else {
            vertices.clear();
            self.layouts.clear();
            return;
        };
        let devices = recording
            .tracks
            .iter()
            .map(|(&id, track)| (PathSource::Device(id), track, self.t_range_s));
        let experts = self
            .comparison
            .experts()
            .iter()
            .enumerate()
            .map(|(k, e)| (PathSource::Expert(k), &e.scene, e.path.span_s()));
        lay_out(devices.chain(experts), vertices, &mut self.layouts);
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
    /// side by side): which parts of the uploaded strips to draw, the cursors' markers plus
    /// the two short segments that join each strip to the exact cursor position, and each
    /// instrument's port, shaft and tip marker as the live view draws them.
    pub fn frame(
        &mut self,
        dt_s: f64,
        vertices: &[LineVertex],
        sizes: MarkerSizes,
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
                PathSource::Device(id) => match recording.tracks.get(&id) {
                    Some(track) => (track, t_s, self.t_range_s, 0),
                    None => continue,
                },
                PathSource::Expert(_) if mode == CompareMode::Off => continue,
                PathSource::Expert(k) => {
                    let e = &experts[k];
                    (&e.scene, e.time_at(t_s), e.path.span_s(), expert_pane)
                }
            };
            draw_to_cursor(
                layout,
                track,
                (t_s, t_range_s),
                vertices,
                sizes.marker_m,
                &mut panes[pane],
            );
        }
        // Ports, shafts and tip markers at the cursor.
        let markers = &mut panes[0].markers;
        for (&device_id, settings) in &recording.settings {
            if settings.mode != ModeChoice::Instrument {
                continue;
            }
            let shaft = recording
                .instruments
                .get(&device_id)
                .and_then(|i| i.at(t_s))
                .filter(|(f, _)| f.tracking)
                .map(|(fix, calibration)| ShaftAt {
                    outer_m: fix.outer_m.as_vec3(),
                    tip_m: fix.tip_m.as_vec3(),
                    tip_known: tip_is_known(&fix.instrument_fix(calibration)),
                });
            instrument_segments(device_id, settings.port_m(), shaft, sizes, markers);
        }
        self.comparison.draw(recording, t_s, sizes.port_m, panes);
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
                let fix = at.map(|(fix, calibration)| fix.instrument_fix(calibration));
                let readout = Readout::of(device_id, settings.mode, fix.as_ref(), None);
                (device_id, CardContent { settings, readout })
            })
            .collect()
    }

    /// Brings the controls and the comparison's readout up to date (only what changed).
    pub fn sync_controls(&mut self) {
        if self.recording.is_none() {
            return;
        }
        if self.bar.sync(&self.playback, self.scrubbing) {
            let t_s = self.t0_s + self.playback.position_s();
            self.comparison
                .sync_readout(t_s, self.t0_s, &self.status.trainee);
        }
    }

    /// After a frame was drawn: the first one with the whole path says so (for the
    /// share-link-to-drawn-path time).
    pub fn drawn(&mut self) {
        if self.recording.is_some() && !self.drawn_reported {
            self.drawn_reported = true;
            let _ = self
                .canvas
                .set_attribute("data-replay-drawn-ms", &format!("{:.0}", dom::now_ms()));
        }
    }
}
