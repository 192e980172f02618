//! The instruments' readouts and settings on the page: one card per device with its
//! colour, its depth, whether it is out of its port and its calibration, and (live) a small form for its mode and
//! geometry. What the cards say is decided in `crate::instrument`; this is the DOM.
//!
//! Every field is a native form control inside a `<details>`, so the settings stay out of
//! the way until opened and are reachable by keyboard (Tab, Enter applies, Escape is the
//! browser's).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;

use laptrace_core::instrument::ShaftAxis;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{Document, Element, HtmlElement, HtmlInputElement, HtmlSelectElement, Storage};

use super::dom;
use crate::instrument::{css_ramp, DeviceSettings, ModeChoice, Readout, SettingsBook};

/// What a card shows this frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CardContent {
    pub settings: DeviceSettings,
    pub readout: Readout,
}

/// The cards, by device id.
pub struct InstrumentsView {
    document: Document,
    list: Element,
    note: Element,
    editable: bool,
    cards: BTreeMap<u8, Card>,
    /// Settings submitted by the forms since the app last took them.
    submitted: Rc<RefCell<Vec<(u8, DeviceSettings)>>>,
}

struct Card {
    root: HtmlElement,
    depth: Element,
    /// `out of the port` while withdrawn, empty otherwise.
    port: Element,
    calibration: Element,
    summary: Element,
    form: Option<Form>,
    shown: Option<CardContent>,
}

#[derive(Clone)]
struct Form {
    mode: HtmlSelectElement,
    axis: HtmlSelectElement,
    length: HtmlInputElement,
    port: HtmlInputElement,
    message: Element,
}

impl InstrumentsView {
    /// The cards go into `#instruments`; `editable` adds the settings forms (the live
    /// view: a replay shows what it was tracked with).
    pub fn new(document: &Document, editable: bool) -> Result<Self, JsValue> {
        Ok(Self {
            document: document.clone(),
            list: dom::element_by_id(document, "instrument-list")?,
            note: dom::element_by_id(document, "instruments")?,
            editable,
            cards: BTreeMap::new(),
            submitted: Rc::new(RefCell::new(Vec::new())),
        })
    }

    /// Settings the user applied since the last call.
    pub fn take_submitted(&self) -> Vec<(u8, DeviceSettings)> {
        std::mem::take(&mut *self.submitted.borrow_mut())
    }

    /// Brings the cards in line with `devices` (one per device, in id order); only what
    /// changed is written.
    pub fn show(&mut self, devices: &[(u8, CardContent)]) {
        let wanted: Vec<u8> = devices.iter().map(|(id, _)| *id).collect();
        let stale: Vec<u8> = self
            .cards
            .keys()
            .copied()
            .filter(|id| !wanted.contains(id))
            .collect();
        for id in stale {
            if let Some(card) = self.cards.remove(&id) {
                card.root.remove();
            }
        }
        dom::set_shown(&self.note, !devices.is_empty());
        for (id, content) in devices {
            if !self.cards.contains_key(id) {
                match self.card(*id) {
                    Ok(card) => {
                        // In id order: before the first card with a larger id.
                        let next = self
                            .cards
                            .range(id + 1..)
                            .next()
                            .map(|(_, c)| c.root.clone());
                        let _ = self
                            .list
                            .insert_before(&card.root, next.as_ref().map(|n| n.as_ref()));
                        self.cards.insert(*id, card);
                    }
                    Err(_) => continue,
                }
            }
            if let Some(card) = self.cards.get_mut(id) {
                card.update(content);
            }
        }
    }

    fn card(&self, device_id: u8) -> Result<Card, JsValue> {
        let d = &self.document;
        let root = dom::create(d, "div", "instrument", None)?;
        root.set_attribute("data-device", &device_id.to_string())?;
        let head = dom::create(d, "div", "instrument-head", None)?;
        let swatch = dom::create(d, "span", "swatch", None)?;
        swatch
            .style()
            .set_property("background", &css_ramp(device_id))?;
        swatch.set_attribute("aria-hidden", "true")?;
        head.append_child(&swatch)?;
        let name = dom::create(
            d,
            "span",
            "instrument-name",
            Some(&format!("device {device_id}")),
        )?;
        head.append_child(&name)?;
        let depth = dom::create(d, "span", "depth", None)?;
        head.append_child(&depth)?;
        let port = dom::create(d, "span", "port", None)?;
        port.set_attribute("hidden", "")?;
        head.append_child(&port)?;
        root.append_child(&head)?;
        let calibration = dom::create(d, "p", "calibration", None)?;
        root.append_child(&calibration)?;

        let (summary, form) = if self.editable {
            let details = dom::create(d, "details", "instrument-settings", None)?;
            let summary = dom::create(d, "summary", "", None)?;
            details.append_child(&summary)?;
            let form = self.form(device_id, &details)?;
            root.append_child(&details)?;
            (summary.into(), Some(form))
        } else {
            let summary = dom::create(d, "p", "instrument-summary", None)?;
            root.append_child(&summary)?;
            (summary.into(), None)
        };
        Ok(Card {
            root,
            depth: depth.into(),
            port: port.into(),
            calibration: calibration.into(),
            summary,
            form,
            shown: None,
        })
    }

    fn form(&self, device_id: u8, details: &Element) -> Result<Form, JsValue> {
        let d = &self.document;
        let form_element = dom::create(d, "form", "instrument-form", None)?;
        form_element.set_attribute("autocomplete", "off")?;
        let field = |label: &str, control: &HtmlElement| -> Result<(), JsValue> {
            let wrap = dom::create(d, "label", "", Some(label))?;
            wrap.append_child(control)?;
            form_element.append_child(&wrap)?;
            Ok(())
        };
        let select = |name: &str, options: &[(&str, &str)]| -> Result<HtmlSelectElement, JsValue> {
            let select: HtmlSelectElement = dom::create(d, "select", "", None)?.unchecked_into();
            select.set_name(name);
            for (value, label) in options {
                let option = dom::create(d, "option", "", Some(label))?;
                option.set_attribute("value", value)?;
                select.append_child(&option)?;
            }
            Ok(select)
        };
        let mode = select(
            "mode",
            &[("instrument", "instrument (port)"), ("free", "free")],
        )?;
        field("mode", &mode)?;
        let axes: Vec<(&str, &str)> = ShaftAxis::ALL
            .iter()
            .map(|a| (a.name(), a.name()))
            .collect();
        let axis = select("axis", &axes)?;
        axis.set_title("the sensor axis that points along the shaft towards the tip");
        field("shaft axis", &axis)?;
        let input = |name: &str, size: u32, title: &str| -> Result<HtmlInputElement, JsValue> {
            let input: HtmlInputElement = dom::create(d, "input", "", None)?.unchecked_into();
            input.set_name(name);
            input.set_type("text");
            input.set_size(size);
            input.set_title(title);
            input.set_attribute("spellcheck", "false")?;
            Ok(input)
        };
        let length = input("length", 5, "IMU to tip along the shaft, millimetres")?;
        length.set_attribute("inputmode", "decimal")?;
        field("sensor to tip, mm", &length)?;
        let port = input(
            "port",
            11,
            "where this instrument's port is drawn: x, y, z in millimetres",
        )?;
        field("port x, y, z mm", &port)?;
        let apply = dom::create(d, "button", "", Some("Apply"))?;
        apply.set_attribute("type", "submit")?;
        form_element.append_child(&apply)?;
        let message = dom::create(d, "p", "message", None)?;
        message.set_attribute("role", "status")?;
        form_element.append_child(&message)?;
        details.append_child(&form_element)?;

        let form = Form {
            mode,
            axis,
            length,
            port,
            message: message.into(),
        };
        let submitted = Rc::clone(&self.submitted);
        let fields = form.clone();
        dom::listen(&form_element, "submit", move |event: web_sys::Event| {
            event.prevent_default();
            match DeviceSettings::parse(
                &fields.mode.value(),
                &fields.axis.value(),
                &fields.length.value(),
                &fields.port.value(),
            ) {
                Ok(settings) => {
                    fields
                        .message
                        .set_text_content(Some("applied: tracking restarts"));
                    let _ = fields
                        .message
                        .class_list()
                        .toggle_with_force("error", false);
                    submitted.borrow_mut().push((device_id, settings));
                }
                Err(error) => {
                    fields.message.set_text_content(Some(&error.to_string()));
                    let _ = fields.message.class_list().toggle_with_force("error", true);
                }
            }
        })?;
        Ok(form)
    }
}

impl Card {
    fn update(&mut self, content: &CardContent) {
        let before = self.shown.as_ref();
        if before.map(|c| &c.readout) != Some(&content.readout) {
            for (name, value) in content.readout.attributes() {
                let _ = self.root.set_attribute(name, &value);
            }
            self.depth
                .set_text_content(Some(&content.readout.depth_text()));
            let port = content.readout.port.text();
            self.port.set_text_content(Some(port));
            // Hidden while empty, so the head's gap does not move the depth.
            dom::set_shown(&self.port, !port.is_empty());
            self.calibration
                .set_text_content(Some(&content.readout.calibration.text()));
        }
        if before.map(|c| &c.settings) != Some(&content.settings) {
            let s = &content.settings;
            let summary = match s.mode {
                ModeChoice::Instrument => format!(
                    "shaft {} · {} mm to tip · port {}",
                    s.shaft_axis,
                    s.length_text(),
                    s.port_text()
                ),
                ModeChoice::Free => format!("free · drawn from {}", s.port_text()),
            };
            self.summary.set_text_content(Some(&summary));
            if let Some(form) = &self.form {
                form.mode.set_value(s.mode.key());
                form.axis.set_value(s.shaft_axis.name());
                form.length.set_value(&s.length_text());
                form.port.set_value(&s.port_text());
            }
        }
        self.shown = Some(content.clone());
    }
}

/// The browser's `localStorage`, where it may be used (a private window may refuse it).
fn storage() -> Option<Storage> {
    web_sys::window()?.local_storage().ok().flatten()
}

/// Every device's settings remembered in this browser, by storage key.
pub fn remembered() -> BTreeMap<String, DeviceSettings> {
    let mut found = BTreeMap::new();
    let Some(storage) = storage() else {
        return found;
    };
    let n = storage.length().unwrap_or(0);
    for i in 0..n {
        let Some(key) = storage.key(i).ok().flatten() else {
            continue;
        };
        if !key.starts_with("laptrace.device.") {
            continue;
        }
        if let Some(settings) = storage
            .get_item(&key)
            .ok()
            .flatten()
            .and_then(|json| DeviceSettings::from_json(&json))
        {
            found.insert(key, settings);
        }
    }
    found
}

/// A book of what this browser remembers (the live view's).
pub fn remembered_book() -> SettingsBook {
    SettingsBook {
        by_key: remembered(),
        ..SettingsBook::default()
    }
}

/// Remembers `settings` under `key`; whether it could.
pub fn remember(key: &str, settings: &DeviceSettings) -> bool {
    storage().is_some_and(|s| s.set_item(key, &settings.to_json()).is_ok())
}
