//! The sessions panel: the record form (start/stop) and the session library (filters,
//! sort, replay, share links, delete), over the bridge's sessions API.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;

use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{
    Document, Element, Event, HtmlButtonElement, HtmlElement, HtmlInputElement, HtmlSelectElement,
    HtmlTextAreaElement,
};

use super::api::{self, ApiError};
use super::dom;
use crate::instrument::DeviceSettings;
use crate::route::session_page_url;
use crate::sessions::{
    format_clock, format_start, headline, task_label, Day, DeviceSetup, ListFilter, NewSession,
    Session, Share, SortOrder, HANDS, INSTRUMENTS, SORTS, TASKS,
};

/// Share links are looked up for at most this many sessions of the list at a time (one
/// request each), the ones shown first.
const SHARE_LOOKUPS_AT_ONCE: usize = 50;
/// Where the page remembers whether the panel was open.
const OPEN_KEY: &str = "laptrace.panel";
/// The panel opens by itself on screens at least this wide (CSS px) until the user says.
const OPEN_BY_DEFAULT_MIN_WIDTH_PX: f64 = 1280.0;
/// The list is re-read this often while the panel is open or a session records (s).
const REFRESH_EVERY_S: u32 = 5;

/// The panel's elements and state.
pub struct Panel {
    document: Document,
    body: HtmlElement,
    panel: Element,
    toggle: HtmlElement,
    indicator: Element,
    record_enabled: bool,
    trainee: HtmlInputElement,
    task: HtmlSelectElement,
    notes: HtmlTextAreaElement,
    expert: HtmlInputElement,
    devices_box: Element,
    start: HtmlButtonElement,
    stop: HtmlButtonElement,
    elapsed: Element,
    rec_message: Element,
    f_trainee: HtmlInputElement,
    f_task: HtmlSelectElement,
    f_from: HtmlInputElement,
    f_to: HtmlInputElement,
    f_sort: HtmlSelectElement,
    count: Element,
    lib_message: Element,
    list: Element,
    /// The page's `location.search`, for the keys replay links carry over.
    search: String,
    sessions: Vec<Session>,
    /// Why there is no library (no `--data-dir`, an older bridge); `None` when there is.
    api_off: Option<String>,
    loaded: bool,
    /// Live share links per session id, as `GET /api/sessions/{id}/shares` gave them.
    shares: BTreeMap<String, Vec<Share>>,
    /// A line under a share link ("copied"), by token.
    share_notes: BTreeMap<String, String>,
    shown_devices: Option<Vec<u8>>,
    /// The devices streaming in the live view now.
    devices: Box<dyn Fn() -> Vec<(u8, DeviceSettings)>>,
    busy: bool,
    ticks: u32,
}

impl std::fmt::Debug for Panel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Panel")
            .field("sessions", &self.sessions.len())
            .field("api_off", &self.api_off)
            .finish_non_exhaustive()
    }
}

type Shared = Rc<RefCell<Panel>>;

/// Builds the panel into the page's markup and starts keeping it current. `record_enabled`
/// shows the record form (the live page); `devices` says which devices stream now.
pub fn attach(
    document: &Document,
    search: &str,
    record_enabled: bool,
    devices: impl Fn() -> Vec<(u8, DeviceSettings)> + 'static,
) -> Result<Shared, JsValue> {
    let body = document
        .body()
        .ok_or_else(|| JsValue::from_str("the page has no body"))?;
    let get = |id: &str| dom::element_by_id(document, id);
    let panel = Panel {
        document: document.clone(),
        body,
        panel: get("panel")?,
        toggle: dom::typed_by_id(document, "panel-toggle")?,
        indicator: get("rec-indicator")?,
        record_enabled,
        trainee: dom::typed_by_id(document, "rec-trainee")?,
        task: dom::typed_by_id(document, "rec-task")?,
        notes: dom::typed_by_id(document, "rec-notes")?,
        expert: dom::typed_by_id(document, "rec-expert")?,
        devices_box: get("rec-devices")?,
        start: dom::typed_by_id(document, "rec-start")?,
        stop: dom::typed_by_id(document, "rec-stop")?,
        elapsed: get("rec-elapsed")?,
        rec_message: get("rec-message")?,
        f_trainee: dom::typed_by_id(document, "f-trainee")?,
        f_task: dom::typed_by_id(document, "f-task")?,
        f_from: dom::typed_by_id(document, "f-from")?,
        f_to: dom::typed_by_id(document, "f-to")?,
        f_sort: dom::typed_by_id(document, "f-sort")?,
        count: get("lib-count")?,
        lib_message: get("lib-message")?,
        list: get("lib-list")?,
        search: search.to_owned(),
        sessions: Vec::new(),
        api_off: None,
        loaded: false,
        shares: BTreeMap::new(),
        share_notes: BTreeMap::new(),
        shown_devices: None,
        devices: Box::new(devices),
        busy: false,
        ticks: 0,
    };
    for task in TASKS {
        add_option(document, &panel.task, task, task)?;
        add_option(document, &panel.f_task, task, task)?;
    }
    for (_, key, label) in SORTS {
        add_option(document, &panel.f_sort, key, label)?;
    }
    dom::set_shown(&get("record")?, record_enabled);
    dom::set_shown(&panel.toggle, true);
    let open = stored_open().unwrap_or_else(|| {
        web_sys::window()
            .and_then(|w| w.inner_width().ok()?.as_f64())
            .is_some_and(|w| w >= OPEN_BY_DEFAULT_MIN_WIDTH_PX)
    });
    panel.set_open(open);

    let shared = Rc::new(RefCell::new(panel));
    wire(&shared)?;
    shared.borrow_mut().render();
    spawn_refresh(&shared);
    dom::every(1000, {
        let shared = Rc::clone(&shared);
        move || tick(&shared)
    })?;
    Ok(shared)
}

fn add_option(
    document: &Document,
    select: &HtmlSelectElement,
    value: &str,
    label: &str,
) -> Result<(), JsValue> {
    let option = dom::create(document, "option", "", Some(label))?;
    option.set_attribute("value", value)?;
    select.append_child(&option)?;
    Ok(())
}

fn storage() -> Option<web_sys::Storage> {
    web_sys::window()?.local_storage().ok()?
}

fn stored_open() -> Option<bool> {
    Some(storage()?.get_item(OPEN_KEY).ok()?? == "open")
}

/// Listeners for the life of the page.
fn wire(shared: &Shared) -> Result<(), JsValue> {
    let p = shared.borrow();
    dom::listen(&p.toggle, "click", {
        let shared = Rc::clone(shared);
        move |_event: Event| {
            let open = !shared.borrow().is_open();
            shared.borrow().set_open(open);
            if let Some(storage) = storage() {
                let _ = storage.set_item(OPEN_KEY, if open { "open" } else { "closed" });
            }
            if open {
                spawn_refresh(&shared);
            }
        }
    })?;
    let form = dom::element_by_id(&p.document, "record-form")?;
    dom::listen(&form, "submit", {
        let shared = Rc::clone(shared);
        move |event: Event| {
            event.prevent_default();
            let shared = Rc::clone(&shared);
            wasm_bindgen_futures::spawn_local(async move { start_recording(shared).await });
        }
    })?;
    dom::listen(&p.stop, "click", {
        let shared = Rc::clone(shared);
        move |_event: Event| {
            let shared = Rc::clone(&shared);
            wasm_bindgen_futures::spawn_local(async move { stop_recording(shared).await });
        }
    })?;
    for (element, event_name) in [
        (p.f_trainee.unchecked_ref::<Element>(), "input"),
        (p.f_task.unchecked_ref(), "change"),
        (p.f_from.unchecked_ref(), "change"),
        (p.f_to.unchecked_ref(), "change"),
        (p.f_sort.unchecked_ref(), "change"),
    ] {
        dom::listen(element, event_name, {
            let shared = Rc::clone(shared);
            move |_event: Event| shared.borrow_mut().render_list()
        })?;
    }
    dom::listen(&p.list, "click", {
        let shared = Rc::clone(shared);
        move |event: Event| {
            let Some(target) = event.target().and_then(|t| t.dyn_into::<Element>().ok()) else {
                return;
            };
            let Some(button) = target.closest("button[data-action]").ok().flatten() else {
                return;
            };
            let action = button.get_attribute("data-action").unwrap_or_default();
            let Some(id) = button
                .closest("li[data-id]")
                .ok()
                .flatten()
                .and_then(|li| li.get_attribute("data-id"))
            else {
                return;
            };
            let token = button.get_attribute("data-token");
            let shared = Rc::clone(&shared);
            wasm_bindgen_futures::spawn_local(async move {
                act(shared, &action, id, token).await;
            });
        }
    })?;
    Ok(())
}

/// Once a second: the elapsed time of a recording, the device rows, and now and then the
/// list.
fn tick(shared: &Shared) {
    let refresh = {
        let Ok(mut p) = shared.try_borrow_mut() else {
            return;
        };
        p.ticks += 1;
        p.render_record();
        let recording = p.current().is_some();
        p.ticks % REFRESH_EVERY_S == 0 && (p.is_open() || recording) && !p.busy
    };
    if refresh {
        spawn_refresh(shared);
    }
}

fn spawn_refresh(shared: &Shared) {
    let shared = Rc::clone(shared);
    wasm_bindgen_futures::spawn_local(async move { refresh(&shared).await });
}

/// Re-reads the library.
async fn refresh(shared: &Shared) {
    let result = api::get_json::<Vec<Session>>("/api/sessions").await;
    {
        let mut p = shared.borrow_mut();
        p.loaded = true;
        match result {
            Ok(sessions) => {
                p.api_off = None;
                p.sessions = sessions;
                p.set_message(&p.lib_message, "", false);
            }
            Err(error) if error.status == 503 => p.api_off = Some(error.message),
            Err(error) if error.status == 404 || error.status == 405 => {
                p.api_off = Some("this bridge has no session library: update laptrace".to_owned());
            }
            Err(error) => p.set_message(&p.lib_message, &error.message, true),
        }
        p.render();
    }
    load_shares(shared).await;
}

/// Looks up the share links of listed sessions not looked up yet.
async fn load_shares(shared: &Shared) {
    let ids: Vec<String> = {
        let p = shared.borrow();
        let filter = p.filter();
        filter
            .apply(&p.sessions, dom::utc_offset_min(), dom::unix_now_us())
            .into_iter()
            .filter(|s| !p.shares.contains_key(&s.id))
            .take(SHARE_LOOKUPS_AT_ONCE)
            .map(|s| s.id.clone())
            .collect()
    };
    if ids.is_empty() {
        return;
    }
    for id in ids {
        let url = format!("/api/sessions/{id}/shares");
        let shares = api::get_json::<Vec<Share>>(&url).await;
        // A session deleted meanwhile, or an older bridge: no links to show.
        shared
            .borrow_mut()
            .shares
            .insert(id, shares.unwrap_or_default());
    }
    shared.borrow_mut().render_list();
}

async fn start_recording(shared: Shared) {
    let body = {
        let mut p = shared.borrow_mut();
        if p.busy || p.current().is_some() {
            return;
        }
        p.busy = true;
        p.start.set_disabled(true);
        let devices = p.device_setups();
        NewSession {
            trainee: p.trainee.value().trim().to_owned(),
            task: p.task.value(),
            notes: p.notes.value(),
            expert: p.expert.checked(),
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
                p.set_message(&p.rec_message, "", false);
            }
            Err(error) => p.set_message(&p.rec_message, &error.message, true),
        }
        p.render();
    }
    refresh(&shared).await;
}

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
        p.stop.set_disabled(true);
        id
    };
    let result = api::write("POST", &format!("/api/sessions/{id}/stop"), None).await;
    {
        let mut p = shared.borrow_mut();
        p.busy = false;
        p.stop.set_disabled(false);
        match result {
            Ok(_) => p.set_message(&p.rec_message, "saved; it is at the top of the list", false),
            Err(error) => p.set_message(&p.rec_message, &error.message, true),
        }
    }
    refresh(&shared).await;
}

/// A button in the list.
async fn act(shared: Shared, action: &str, id: String, token: Option<String>) {
    if !crate::route::is_session_id(&id) {
        return;
    }
    let result: Result<(), ApiError> = match action {
        "share" => share(&shared, &id).await,
        "copy" => {
            if let Some(token) = token {
                copy_link(&shared, &token).await;
            }
            Ok(())
        }
        "revoke" => match token.filter(|t| crate::route::is_share_token(t)) {
            Some(token) => {
                let result = api::write("DELETE", &format!("/api/shares/{token}"), None).await;
                // Gone either way: a 404 means it was already revoked.
                if result.is_ok() || result.as_ref().is_err_and(ApiError::not_found) {
                    let mut p = shared.borrow_mut();
                    p.forget_share(&token);
                    p.set_message(&p.lib_message, "share link revoked", false);
                    p.render_list();
                    Ok(())
                } else {
                    result.map(|_| ())
                }
            }
            None => Ok(()),
        },
        "delete" => {
            let question = {
                let p = shared.borrow();
                let Some(s) = p.sessions.iter().find(|s| s.id == id) else {
                    return;
                };
                format!(
                    "Delete the session of {} ({}, {})?\n\nIts recording and share links are \
                     removed for good.",
                    s.trainee_label(),
                    task_label(&s.task),
                    format_start(s.started_at_us, dom::utc_offset_min())
                )
            };
            let confirmed = web_sys::window()
                .and_then(|w| w.confirm_with_message(&question).ok())
                .unwrap_or(false);
            if !confirmed {
                return;
            }
            let result = api::write("DELETE", &format!("/api/sessions/{id}"), None).await;
            if result.is_ok() {
                let mut p = shared.borrow_mut();
                p.shares.remove(&id);
                p.sessions.retain(|s| s.id != id);
                p.set_message(&p.lib_message, "session deleted", false);
                p.render_list();
            }
            result.map(|_| ())
        }
        _ => Ok(()),
    };
    if let Err(error) = result {
        let p = shared.borrow();
        p.set_message(&p.lib_message, &error.message, true);
    }
}

/// Makes a share link, shows it and copies it.
async fn share(shared: &Shared, id: &str) -> Result<(), ApiError> {
    let answer = api::write("POST", &format!("/api/sessions/{id}/shares"), None).await?;
    let share: Share = serde_json::from_str(&answer).map_err(|error| ApiError {
        status: 201,
        message: format!("the bridge's share link cannot be read ({error})"),
    })?;
    {
        let mut p = shared.borrow_mut();
        let shares = p.shares.entry(id.to_owned()).or_default();
        if !shares.iter().any(|s| s.token == share.token) {
            shares.push(share.clone());
        }
        p.render_list();
    }
    copy_link(shared, &share.token).await;
    Ok(())
}

async fn copy_link(shared: &Shared, token: &str) {
    let field = shared
        .borrow()
        .document
        .query_selector(&format!("input[data-share=\"{token}\"]"))
        .ok()
        .flatten()
        .and_then(|e| e.dyn_into::<HtmlInputElement>().ok());
    let Some(field) = field else { return };
    let copied = dom::copy_text(&field.value(), &field).await;
    let note = if copied {
        "link copied: anyone with it can watch this replay until it is revoked"
    } else {
        "select the link and copy it (Ctrl+C)"
    };
    let mut p = shared.borrow_mut();
    p.share_notes.insert(token.to_owned(), note.to_owned());
    p.render_list();
}

impl Panel {
    fn is_open(&self) -> bool {
        self.toggle.get_attribute("aria-expanded").as_deref() == Some("true")
    }

    fn set_open(&self, open: bool) {
        dom::set_shown(&self.panel, open);
        let _ = self
            .toggle
            .set_attribute("aria-expanded", &open.to_string());
        let _ = self.body.class_list().toggle_with_force("panel-open", open);
    }

    fn set_message(&self, element: &Element, text: &str, error: bool) {
        element.set_text_content(Some(text));
        let _ = element.class_list().toggle_with_force("error", error);
    }

    /// The session recording now, if any.
    fn current(&self) -> Option<&Session> {
        self.sessions.iter().find(|s| s.is_open())
    }

    fn forget_share(&mut self, token: &str) {
        for shares in self.shares.values_mut() {
            shares.retain(|s| s.token != token);
        }
        for session in &mut self.sessions {
            session.shares.retain(|s| s.token != token);
        }
        self.share_notes.remove(token);
    }

    /// The devices of the new session, from the rows of the form.
    fn device_setups(&self) -> Vec<DeviceSetup> {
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
                let setup = DeviceSetup::new(id, &pick("instrument"), &pick("hand"));
                // The mode and geometry it is tracked with now, so the replay uses them.
                Some(match settings.iter().find(|(d, _)| *d == id) {
                    Some((_, s)) => setup.with_settings(s),
                    None => setup,
                })
            })
            .collect()
    }

    fn render(&mut self) {
        self.render_record();
        self.render_list();
    }

    fn render_record(&mut self) {
        let now_us = dom::unix_now_us();
        let current = self
            .current()
            .map(|s| (s.duration_s(now_us), s.trainee_label().to_owned()));
        match &current {
            Some((elapsed_s, trainee)) => {
                let clock = format_clock(*elapsed_s);
                self.indicator
                    .set_text_content(Some(&format!("recording {clock} · {trainee}")));
                self.elapsed
                    .set_text_content(Some(&format!("recording · {clock}")));
            }
            None => self.elapsed.set_text_content(Some("")),
        }
        dom::set_shown(&self.indicator, current.is_some());
        dom::set_shown(&self.start, current.is_none());
        dom::set_shown(&self.stop, current.is_some());
        self.start
            .set_disabled(self.busy || self.api_off.is_some() || !self.loaded);
        if let Some(reason) = &self.api_off {
            self.rec_message.set_text_content(Some(reason));
            let _ = self
                .rec_message
                .class_list()
                .toggle_with_force("error", false);
        }
        if self.record_enabled {
            self.render_devices();
        }
    }

    /// One row (instrument, hand) per device streaming now; rebuilt only when that set
    /// changes, keeping the choices made.
    fn render_devices(&mut self) {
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

    fn filter(&self) -> ListFilter {
        let task = self.f_task.value();
        ListFilter {
            trainee: self.f_trainee.value(),
            task: (!task.is_empty()).then_some(task),
            from: Day::parse(&self.f_from.value()),
            to: Day::parse(&self.f_to.value()),
            sort: SortOrder::from_key(&self.f_sort.value()),
        }
    }

    fn render_list(&mut self) {
        let now_us = dom::unix_now_us();
        let offset_min = dom::utc_offset_min();
        let filter = self.filter();
        let shown = filter.apply(&self.sessions, offset_min, now_us);
        self.list.set_text_content(None);
        let count = match (self.sessions.len(), shown.len()) {
            (0, _) => String::new(),
            (all, n) if all == n => format!("{all}"),
            (all, n) => format!("{n} of {all}"),
        };
        self.count.set_text_content(Some(&count));
        if let Some(reason) = &self.api_off {
            self.set_message(&self.lib_message, reason, false);
            return;
        }
        let empty_text = if !self.loaded {
            Some("loading…")
        } else if self.sessions.is_empty() {
            Some(if self.record_enabled {
                "No sessions yet: record one above."
            } else {
                "No sessions yet."
            })
        } else if shown.is_empty() {
            Some("No session matches these filters.")
        } else {
            None
        };
        if let Some(text) = empty_text {
            if let Ok(li) = dom::create(&self.document, "li", "empty", Some(text)) {
                let _ = self.list.append_child(&li);
            }
            return;
        }
        for session in shown {
            match self.session_item(session, now_us, offset_min) {
                Ok(li) => {
                    let _ = self.list.append_child(&li);
                }
                Err(error) => web_sys::console::error_1(&error),
            }
        }
    }

    fn session_item(&self, s: &Session, now_us: i64, offset_min: i32) -> Result<Element, JsValue> {
        let d = &self.document;
        let li = dom::create(
            d,
            "li",
            if s.is_open() {
                "session current"
            } else {
                "session"
            },
            None,
        )?;
        li.set_attribute("data-id", &s.id)?;

        let top = dom::create(d, "div", "session-top", None)?;
        add(
            &top,
            dom::create(d, "span", "session-who", Some(s.trainee_label()))?,
        )?;
        let task = if s.task.trim().is_empty() {
            "no task".to_owned()
        } else {
            task_label(&s.task)
        };
        add(&top, dom::create(d, "span", "session-task", Some(&task))?)?;
        if s.expert {
            add(
                &top,
                dom::create(d, "span", "badge expert", Some("expert"))?,
            )?;
        }
        if s.recovered {
            let badge = dom::create(d, "span", "badge", Some("recovered"))?;
            badge
                .set_title("closed at its last intact frame after the bridge stopped unexpectedly");
            top.append_child(&badge)?;
        }
        let duration = format_clock(s.duration_s(now_us));
        add(
            &top,
            dom::create(d, "span", "session-duration", Some(&duration))?,
        )?;
        li.append_child(&top)?;

        let meta = format!(
            "{} · {}",
            format_start(s.started_at_us, offset_min),
            headline(s)
        );
        add(&li, dom::create(d, "div", "session-meta", Some(&meta))?)?;
        if let Some(notes) = s.notes.as_deref().map(str::trim).filter(|n| !n.is_empty()) {
            add(&li, dom::create(d, "div", "session-notes", Some(notes))?)?;
        }

        let actions = dom::create(d, "div", "session-actions", None)?;
        let replay = dom::create(d, "a", "button", Some("Replay"))?;
        replay.set_attribute("href", &session_page_url(&s.id, &self.search))?;
        actions.append_child(&replay)?;
        let button = |label: &str, action: &str, class: &str| -> Result<HtmlElement, JsValue> {
            let b = dom::create(d, "button", class, Some(label))?;
            b.set_attribute("type", "button")?;
            b.set_attribute("data-action", action)?;
            Ok(b)
        };
        add(&actions, button("Share", "share", "")?)?;
        // The skill report (metrics against the expert reference; the bridge computes them
        // when the session closes), then downloads: the bridge names the files and sends
        // them as attachments.
        if !s.is_open() {
            let report = add(&actions, dom::create(d, "a", "button", Some("Report"))?)?;
            report.set_attribute("href", &format!("/report/{}", s.id))?;
            report.set_title("skill report: metrics against the expert reference, printable");
            for (label, path, what) in [
                ("CSV", "export.csv", "one row per sample (MATLAB, pandas)"),
                ("JSON", "export.json", "settings and summary"),
                ("raw", "raw", "the recorded frames (.ltraw)"),
            ] {
                let link = add(&actions, dom::create(d, "a", "button quiet", Some(label))?)?;
                link.set_attribute("href", &format!("/api/sessions/{}/{path}", s.id))?;
                link.set_attribute("download", "")?;
                link.set_title(&format!("download {what}"));
            }
        }
        add(&actions, dom::create(d, "span", "spacer", None)?)?;
        let delete = button("Delete", "delete", "quiet warn")?;
        if s.is_open() {
            delete.set_attribute("disabled", "")?;
            delete.set_title("stop the recording first");
        }
        actions.append_child(&delete)?;
        li.append_child(&actions)?;

        let origin = web_sys::window()
            .and_then(|w| w.location().origin().ok())
            .unwrap_or_default();
        let mut shares: Vec<&Share> = s.live_shares().collect();
        for share in self.shares.get(&s.id).into_iter().flatten() {
            if share.revoked_at_us.is_none() && !shares.iter().any(|k| k.token == share.token) {
                shares.push(share);
            }
        }
        for share in shares {
            let token = share.token.clone();
            let path = share.path();
            let row = dom::create(d, "div", "share-row", None)?;
            let field: HtmlInputElement = dom::create(d, "input", "", None)?.unchecked_into();
            field.set_read_only(true);
            field.set_value(&format!("{origin}{path}"));
            field.set_attribute("data-share", &token)?;
            field.set_attribute("aria-label", "share link")?;
            row.append_child(&field)?;
            let copy = button("Copy", "copy", "")?;
            copy.set_attribute("data-token", &token)?;
            row.append_child(&copy)?;
            let revoke = button("Revoke", "revoke", "quiet warn")?;
            revoke.set_attribute("data-token", &token)?;
            row.append_child(&revoke)?;
            let note = self
                .share_notes
                .get(&token)
                .map(String::as_str)
                .unwrap_or("");
            add(&row, dom::create(d, "p", "share-note", Some(note))?)?;
            li.append_child(&row)?;
        }
        Ok(li.into())
    }
}

/// Appends `child` to `parent`.
fn add(parent: &Element, child: HtmlElement) -> Result<HtmlElement, JsValue> {
    parent.append_child(&child)?;
    Ok(child)
}
