//! The record form: who, which task, notes, expert or not, and each streaming device's
//! instrument and hand; start and stop, and while a session records its elapsed time. The
//! new session carries each device's mode and geometry as the live view tracks it, so its
//! replay is tracked the same way.

use std::collections::BTreeMap;
use std::rc::Rc;

use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{
    Document, Element, Event, HtmlButtonElement, HtmlInputElement, HtmlSelectElement,
    HtmlTextAreaElement,
};

use super::{add_option, refresh, set_message, Panel, Shared};
use crate::app::{api, dom};
use crate::instrument::DeviceSettings;
use crate::sessions::{
    device_setup, format_clock, DeviceSetup, NewSession, Session, HANDS, INSTRUMENTS,
};

/// The record form's elements and what it shows.
pub(super) struct RecordForm {
    pub(super) document: Document,
    /// Whether the page records at all (the live page; a replay's panel lists only).
    pub(super) enabled: bool,
    pub(super) indicator: Element,
    pub(super) trainee: HtmlInputElement,
    pub(super) task: HtmlSelectElement,
    pub(super) notes: HtmlTextAreaElement,
    pub(super) expert: HtmlInputElement,
    pub(super) devices_box: Element,
    pub(super) start: HtmlButtonElement,
    pub(super) stop: HtmlButtonElement,
    pub(super) elapsed: Element,
    pub(super) message: Element,
    pub(super) shown_devices: Option<Vec<u8>>,
    /// The devices streaming in the live view now.
    pub(super) devices: Box<dyn Fn() -> Vec<(u8, DeviceSettings)>>,
}

/// The form's listeners, for the life of the page.
pub(super) fn wire(shared: &Shared) -> Result<(), JsValue> {
    let p = shared.borrow();
    let form = dom::element_by_id(&p.document, "record-form")?;
    dom::listen(&form, "submit", {
        let shared = Rc::clone(shared);
        move |event: Event| {
            event.prevent_default();
            let shared = Rc::clone(&shared);
            wasm_bindgen_futures::spawn_local(async move { start_recording(shared).await });
        }
    })?;
    dom::listen(&p.record.stop, "click", {
        let shared = Rc::clone(shared);
        move |_event: Event| {
            let shared = Rc::clone(&shared);
            wasm_bindgen_futures::spawn_local(async move { stop_recording(shared).await });
        }
    })?;
    Ok(())
}

/// Starts a session with the form's trainee, task, notes and devices.
async fn start_recording(shared: Shared) {
    let body = {
        let mut p = shared.borrow_mut();
        if p.busy || p.current().is_some() {
            return;
        }
        p.busy = true;
        p.record.start.set_disabled(true);
        let devices = p.record.device_setups();
        NewSession {
            trainee: p.record.trainee.value().trim().to_owned(),
            task: p.record.task.value(),
            notes: p.record.notes.value(),
            expert: p.record.expert.checked(),
            devices,
        }
    };
    let body = serde_json::to_string(&body).unwrap_or_default();
    let result = api::write("POST", "/api/sessions", Some(body)).await;
    {
        let mut p = shared.borrow_mut();
        p.busy = false;
        match result {
            Ok(answer) => {
                if let Ok(session) = serde_json::from_str::<Session>(&answer) {
                    p.sessions.retain(|s| s.id != session.id);
                    p.sessions.push(session);
                }
                set_message(&p.record.message, "", false);
            }
            Err(error) => set_message(&p.record.message, &error.message, true),
        }
        p.render();
    }
    refresh(&shared).await;
}

/// Stops the session recording now.
async fn stop_recording(shared: Shared) {
    let id = {
        let mut p = shared.borrow_mut();
        let Some(id) = p.current().map(|s| s.id.clone()) else {
            return;
        };
        if p.busy {
            return;
        }
        p.busy = true;
        p.record.stop.set_disabled(true);
        id
    };
    let result = api::write("POST", &format!("/api/sessions/{id}/stop"), None).await;
    {
        let mut p = shared.borrow_mut();
        p.busy = false;
        p.record.stop.set_disabled(false);
        match result {
            Ok(_) => set_message(
                &p.record.message,
                "saved; it is at the top of the list",
                false,
            ),
            Err(error) => set_message(&p.record.message, &error.message, true),
        }
    }
    refresh(&shared).await;
}

impl Panel {
    /// The recording's elapsed time, the start and stop buttons, and the device rows.
    pub(super) fn render_record(&mut self) {
        let now_us = dom::unix_now_us();
        let current = self
            .current()
            .map(|s| (s.duration_s(now_us), s.trainee_label().to_owned()));
        match &current {
            Some((elapsed_s, trainee)) => {
                let clock = format_clock(*elapsed_s);
                self.record
                    .indicator
                    .set_text_content(Some(&format!("recording {clock} · {trainee}")));
                self.record
                    .elapsed
                    .set_text_content(Some(&format!("recording · {clock}")));
            }
            None => self.record.elapsed.set_text_content(Some("")),
        }
        dom::set_shown(&self.record.indicator, current.is_some());
        dom::set_shown(&self.record.start, current.is_none());
        dom::set_shown(&self.record.stop, current.is_some());
        self.record
            .start
            .set_disabled(self.busy || self.api_off.is_some() || !self.loaded);
        if let Some(reason) = &self.api_off {
            self.record.message.set_text_content(Some(reason));
            let _ = self
                .record
                .message
                .class_list()
                .toggle_with_force("error", false);
        }
        if self.record.enabled {
            self.record.render_devices();
        }
    }
}

impl RecordForm {
    /// The devices of the new session, from the rows of the form.
    pub(super) fn device_setups(&self) -> Vec<DeviceSetup> {
        let settings = (self.devices)();
        let rows = self.devices_box.query_selector_all("[data-device]");
        let Ok(rows) = rows else { return Vec::new() };
        (0..rows.length())
            .filter_map(|i| rows.item(i)?.dyn_into::<Element>().ok())
            .filter_map(|row| {
                let id: u8 = row.get_attribute("data-device")?.parse().ok()?;
                let pick = |name: &str| {
                    row.query_selector(&format!("select[name=\"{name}\"]"))
                        .ok()
                        .flatten()
                        .and_then(|e| e.dyn_into::<HtmlSelectElement>().ok())
                        .map(|s| s.value())
                        .unwrap_or_default()
                };
                // The mode and geometry it is tracked with now, so the replay uses them.
                let tracked = settings.iter().find(|(d, _)| *d == id).map(|(_, s)| s);
                Some(device_setup(
                    id,
                    &pick("instrument"),
                    &pick("hand"),
                    tracked,
                ))
            })
            .collect()
    }

    /// One row (instrument, hand) per device streaming now; rebuilt only when that set
    /// changes, keeping the choices made.
    pub(super) fn render_devices(&mut self) {
        let mut devices: Vec<u8> = (self.devices)().into_iter().map(|(id, _)| id).collect();
        devices.sort_unstable();
        if self.shown_devices.as_ref() == Some(&devices) {
            return;
        }
        let kept: BTreeMap<u8, DeviceSetup> = self
            .device_setups()
            .into_iter()
            .map(|d| (d.device_id, d))
            .collect();
        self.devices_box.set_text_content(None);
        let build = || -> Result<(), JsValue> {
            if devices.is_empty() {
                let note = dom::create(
                    &self.document,
                    "span",
                    "message",
                    Some("no device streaming yet"),
                )?;
                self.devices_box.append_child(&note)?;
            }
            for &id in &devices {
                let row = dom::create(&self.document, "div", "device-row", None)?;
                row.set_attribute("data-device", &id.to_string())?;
                row.set_title(&format!("device {id}"));
                let previous = kept.get(&id);
                for (name, options, chosen) in [
                    (
                        "instrument",
                        &INSTRUMENTS[..],
                        previous.map(|d| d.instrument.as_str()),
                    ),
                    ("hand", &HANDS[..], previous.map(|d| d.hand.as_str())),
                ] {
                    let select: HtmlSelectElement =
                        dom::create(&self.document, "select", "", None)?.unchecked_into();
                    select.set_name(name);
                    select.set_attribute("aria-label", &format!("device {id}: {name}"))?;
                    for option in options {
                        add_option(&self.document, &select, option, option)?;
                    }
                    if let Some(chosen) = chosen {
                        select.set_value(chosen);
                    }
                    row.append_child(&select)?;
                }
                self.devices_box.append_child(&row)?;
            }
            Ok(())
        };
        if build().is_ok() {
            self.shown_devices = Some(devices);
        }
    }
}
