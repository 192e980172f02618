//! The replay's controls: play/pause, seek, step, speed and the comparison's mode, as
//! buttons, the slider and keys ([`attach_controls`] turns each into a [`Control`] for the
//! view), and the [`Bar`] that shows the clock's state, writing only what changed.

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{Document, Element, HtmlElement, HtmlInputElement, KeyboardEvent};

use crate::app::{dom, App, Mode};
use crate::compare::CompareMode;
use crate::playback::{speed_label, Playback, SHORT_STEP_S, SPEEDS};
use crate::sessions::format_seconds;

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

/// The replay bar: play/pause, the slider, the times, the speeds.
#[derive(Debug)]
pub struct Bar {
    bar: Element,
    play: HtmlElement,
    seek: HtmlInputElement,
    time: Element,
    duration: Element,
    speeds: Vec<HtmlElement>,
    /// What the controls show now: (cursor ms, playing, speed index, duration ms).
    shown: Option<(i64, bool, usize, i64)>,
}

impl Bar {
    /// The page's replay bar, hidden until a recording is there ([`Bar::show`]).
    pub fn new(document: &Document) -> Result<Self, JsValue> {
        let speeds = dom::segmented(
            document,
            "rp-speeds",
            SPEEDS
                .iter()
                .enumerate()
                .map(|(index, &speed)| (speed_label(speed), ("data-speed", index.to_string())))
                .collect(),
        )?;
        Ok(Self {
            bar: dom::element_by_id(document, "replay-bar")?,
            play: dom::typed_by_id(document, "rp-play")?,
            seek: dom::typed_by_id(document, "rp-seek")?,
            time: dom::element_by_id(document, "rp-time")?,
            duration: dom::element_by_id(document, "rp-duration")?,
            speeds,
            shown: None,
        })
    }

    pub fn show(&self) {
        dom::set_shown(&self.bar, true);
    }

    /// Brings the bar up to date with `playback` (only what changed; the slider is left
    /// alone while `scrubbing`). False on the first call, which writes everything.
    pub fn sync(&mut self, playback: &Playback, scrubbing: bool) -> bool {
        let p = playback;
        let now = (
            (p.position_s() * 1000.0).round() as i64,
            p.is_playing(),
            p.speed_index(),
            (p.duration_s() * 1000.0).round() as i64,
        );
        let Some(before) = self.shown.replace(now) else {
            self.seek.set_max(&now.3.to_string());
            self.duration
                .set_text_content(Some(&format_seconds(p.duration_s())));
            self.sync_all(now, scrubbing);
            return false;
        };
        if before != now {
            self.sync_all(now, scrubbing);
        }
        true
    }

    fn sync_all(
        &self,
        (ms, playing, speed, duration_ms): (i64, bool, usize, i64),
        scrubbing: bool,
    ) {
        self.seek.set_max(&duration_ms.to_string());
        if !scrubbing {
            self.seek.set_value(&ms.to_string());
        }
        self.time
            .set_text_content(Some(&format_seconds(ms as f64 / 1000.0)));
        self.play
            .set_text_content(Some(if playing { "❚❚" } else { "▶" }));
        let _ = self
            .play
            .set_attribute("aria-label", if playing { "pause" } else { "play" });
        for (index, button) in self.speeds.iter().enumerate() {
            let _ = button.set_attribute("aria-pressed", &(index == speed).to_string());
        }
    }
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
