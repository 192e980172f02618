//! The sessions panel: opening and closing it, and the sessions list both halves show,
//! re-read from the bridge's sessions API every few seconds. The halves are their own
//! modules: `record` (the record form: start, stop, the devices' rows) and `library` (the
//! list: filters, sort, replay, report, downloads, share links, delete).

mod library;
mod record;
mod trash;

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::prelude::*;
use web_sys::{Document, Element, Event, HtmlElement, HtmlSelectElement};

use self::library::Library;
use self::record::RecordForm;
use self::trash::TrashList;
use super::api;
use super::dom;
use crate::instrument::DeviceSettings;
use crate::sessions::{Session, SORTS, TASKS};

/// Share links are looked up for at most this many sessions of the list at a time (one
/// request each), the ones shown first.
const SHARE_LOOKUPS_AT_ONCE: usize = 50;
/// Where the page remembers whether the panel was open.
const OPEN_KEY: &str = "laptrace.panel";
/// The panel opens by itself on screens at least this wide (CSS px) until the user says.
const OPEN_BY_DEFAULT_MIN_WIDTH_PX: f64 = 1280.0;
/// The list is re-read this often while the panel is open or a session records (s).
const REFRESH_EVERY_S: u32 = 5;

/// The panel's elements and state: what both halves share, and each half's own.
pub struct Panel {
    document: Document,
    body: HtmlElement,
    panel: Element,
    toggle: HtmlElement,
    sessions: Vec<Session>,
    /// Why there is no library (no `--data-dir`, an older bridge); `None` when there is.
    api_off: Option<String>,
    loaded: bool,
    /// A request of the record form is under way.
    busy: bool,
    ticks: u32,
    record: RecordForm,
    library: Library,
    trash: TrashList,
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
        sessions: Vec::new(),
        api_off: None,
        loaded: false,
        busy: false,
        ticks: 0,
        record: RecordForm {
            document: document.clone(),
            enabled: record_enabled,
            indicator: get("rec-indicator")?,
            trainee: dom::typed_by_id(document, "rec-trainee")?,
            task: dom::typed_by_id(document, "rec-task")?,
            notes: dom::typed_by_id(document, "rec-notes")?,
            expert: dom::typed_by_id(document, "rec-expert")?,
            devices_box: get("rec-devices")?,
            start: dom::typed_by_id(document, "rec-start")?,
            stop: dom::typed_by_id(document, "rec-stop")?,
            elapsed: get("rec-elapsed")?,
            message: get("rec-message")?,
            shown_devices: None,
            devices: Box::new(devices),
        },
        library: Library {
            document: document.clone(),
            f_trainee: dom::typed_by_id(document, "f-trainee")?,
            f_task: dom::typed_by_id(document, "f-task")?,
            f_from: dom::typed_by_id(document, "f-from")?,
            f_to: dom::typed_by_id(document, "f-to")?,
            f_sort: dom::typed_by_id(document, "f-sort")?,
            count: get("lib-count")?,
            message: get("lib-message")?,
            list: get("lib-list")?,
            search: search.to_owned(),
            shares: Default::default(),
            share_notes: Default::default(),
        },
        trash: TrashList {
            section: get("trash")?,
            count: get("trash-count")?,
            list: get("trash-list")?,
            trash: Default::default(),
        },
    };
    for task in TASKS {
        add_option(document, &panel.record.task, task, task)?;
        add_option(document, &panel.library.f_task, task, task)?;
    }
    for (_, key, label) in SORTS {
        add_option(document, &panel.library.f_sort, key, label)?;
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
    record::wire(shared)?;
    library::wire(shared)?;
    trash::wire(shared)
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
                let was_recording = p.current().map(|s| s.id.clone());
                p.sessions = sessions;
                set_message(&p.library.message, "", false);
                // A recording that stopped on its own (time limit, full disk) says why.
                let stopped = was_recording
                    .and_then(|id| p.sessions.iter().find(|s| s.id == id && !s.is_open()))
                    .and_then(|s| s.stop.as_ref())
                    .filter(|stop| stop.badge().is_some() && stop.kind != "shutdown");
                if let Some(stop) = stopped {
                    let text = format!("The recording {}.", stop.message);
                    set_message(&p.record.message, &text, true);
                }
            }
            Err(error) if error.status == 503 => p.api_off = Some(error.message),
            Err(error) if error.status == 404 || error.status == 405 => {
                p.api_off = Some("this bridge has no session library: update laptrace".to_owned());
            }
            Err(error) => set_message(&p.library.message, &error.message, true),
        }
        p.render();
    }
    library::load_shares(shared).await;
    trash::load(shared).await;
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

    /// The session recording now, if any.
    fn current(&self) -> Option<&Session> {
        self.sessions.iter().find(|s| s.is_open())
    }

    fn render(&mut self) {
        self.render_record();
        self.render_list();
    }
}

/// Shows `text` in the message line `element`, as an error or not.
fn set_message(element: &Element, text: &str, error: bool) {
    element.set_text_content(Some(text));
    let _ = element.class_list().toggle_with_force("error", error);
}
