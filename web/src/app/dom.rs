//! The page around the canvas: status line, legend, scale caption and scene labels, and
//! small helpers for building and listening to the rest of the page.
//! Writes touch the DOM only when what they show has changed.

use glam::{Mat4, Vec2, Vec3};
use js_sys::{Promise, Reflect};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;
use web_sys::{
    Clipboard, Document, Element, EventTarget, HtmlDocument, HtmlElement, HtmlInputElement,
};

use crate::camera::project_to_css_px;
use crate::geometry::SceneLabel;
use crate::status::{failure_text, StatusContent};

/// Title once the app runs; the page's own title says it is still starting, so a test can
/// wait for this one.
pub const TITLE_RUNNING: &str = "LapTrace";
const TITLE_STOPPED: &str = "LapTrace (stopped)";

pub fn document() -> Option<Document> {
    web_sys::window()?.document()
}

/// The element with `id`, or an error naming it (the page and the app disagree).
pub fn element_by_id(document: &Document, id: &str) -> Result<Element, JsValue> {
    document
        .get_element_by_id(id)
        .ok_or_else(|| JsValue::from_str(&format!("the page has no element with id=\"{id}\"")))
}

/// Text for a JavaScript exception or rejection: its message when it has one.
pub fn js_error_text(error: &JsValue) -> String {
    error
        .dyn_ref::<js_sys::Error>()
        .map(|e| String::from(e.message()))
        .or_else(|| error.as_string())
        .unwrap_or_else(|| format!("{error:?}"))
}

/// Puts the reason the app stopped into the status line. Used from the panic hook, so it
/// must not fail itself: every step is optional.
pub fn show_failure(reason: &str) {
    let Some(document) = document() else { return };
    document.set_title(TITLE_STOPPED);
    if let Some(status) = document.get_element_by_id("status") {
        status.set_text_content(Some(&failure_text(reason)));
        let _ = status.set_attribute("data-connected", "false");
        let _ = status.set_attribute("data-error", reason);
    }
}

/// The element with `id` as the element type `T` it must be.
pub fn typed_by_id<T: JsCast>(document: &Document, id: &str) -> Result<T, JsValue> {
    element_by_id(document, id)?
        .dyn_into::<T>()
        .map_err(|_| JsValue::from_str(&format!("the element id=\"{id}\" has the wrong type")))
}

/// A new element with a class and, optionally, text (always as text, never as HTML: names
/// typed by users end up here).
pub fn create(
    document: &Document,
    tag: &str,
    class: &str,
    text: Option<&str>,
) -> Result<HtmlElement, JsValue> {
    let element: HtmlElement = document.create_element(tag)?.unchecked_into();
    if !class.is_empty() {
        element.set_class_name(class);
    }
    if let Some(text) = text {
        element.set_text_content(Some(text));
    }
    Ok(element)
}

/// Fills the button group `id` (a `.segmented` row) with one button per `(label,
/// (attribute, value))`, none pressed yet; the buttons in order.
pub fn segmented(
    document: &Document,
    id: &str,
    items: Vec<(String, (&'static str, String))>,
) -> Result<Vec<HtmlElement>, JsValue> {
    let group = element_by_id(document, id)?;
    items
        .into_iter()
        .map(|(label, (attribute, value))| {
            let button = create(document, "button", "", Some(&label))?;
            button.set_attribute("type", "button")?;
            button.set_attribute(attribute, &value)?;
            button.set_attribute("aria-pressed", "false")?;
            group.append_child(&button)?;
            Ok(button)
        })
        .collect()
}

/// Adds a listener for the life of the page (hence `forget`).
pub fn listen<E: JsCast + 'static>(
    target: &EventTarget,
    event_name: &str,
    handler: impl FnMut(E) + 'static,
) -> Result<(), JsValue> {
    let closure = Closure::<dyn FnMut(JsValue)>::new({
        let mut handler = handler;
        move |event: JsValue| handler(event.unchecked_into::<E>())
    });
    target.add_event_listener_with_callback(event_name, closure.as_ref().unchecked_ref())?;
    closure.forget();
    Ok(())
}

/// Calls `tick` every `period_ms` for the life of the page.
pub fn every(period_ms: i32, tick: impl FnMut() + 'static) -> Result<(), JsValue> {
    let window = web_sys::window().ok_or_else(|| JsValue::from_str("no window"))?;
    let closure = Closure::<dyn FnMut()>::new(tick);
    window.set_interval_with_callback_and_timeout_and_arguments_0(
        closure.as_ref().unchecked_ref(),
        period_ms,
    )?;
    closure.forget();
    Ok(())
}

/// Lets the browser run (paint, handle input) before the caller goes on with long work.
pub async fn next_task() {
    let promise = Promise::new(&mut |resolve, _reject| {
        if let Some(window) = web_sys::window() {
            let _ = window.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, 0);
        }
    });
    let _ = JsFuture::from(promise).await;
}

/// Milliseconds since the page started loading (`performance.now()`).
pub fn now_ms() -> f64 {
    web_sys::window()
        .and_then(|w| w.performance())
        .map_or(0.0, |p| p.now())
}

/// Wall-clock time, µs since the Unix epoch.
pub fn unix_now_us() -> i64 {
    (js_sys::Date::now() * 1000.0) as i64
}

/// The browser's time zone now, minutes east of UTC.
pub fn utc_offset_min() -> i32 {
    -(js_sys::Date::new_0().get_timezone_offset() as i32)
}

/// Copies `text`: with the Clipboard API where the page may use it (https or localhost),
/// otherwise by selecting it in `field` and the older copy command, which works on a plain
/// http lab address too. Whether it worked.
pub async fn copy_text(text: &str, field: &HtmlInputElement) -> bool {
    let Some(window) = web_sys::window() else {
        return false;
    };
    let navigator = window.navigator();
    let clipboard = Reflect::get(&navigator, &JsValue::from_str("clipboard")).unwrap_or_default();
    if !clipboard.is_undefined() && !clipboard.is_null() {
        let clipboard: Clipboard = clipboard.unchecked_into();
        if JsFuture::from(clipboard.write_text(text)).await.is_ok() {
            return true;
        }
    }
    field.focus().ok();
    field.select();
    window
        .document()
        .and_then(|d| d.dyn_into::<HtmlDocument>().ok())
        .and_then(|d| d.exec_command("copy").ok())
        .unwrap_or(false)
}

/// Shows or hides an element (the `hidden` attribute).
pub fn set_shown(element: &Element, shown: bool) {
    if shown {
        let _ = element.remove_attribute("hidden");
    } else {
        let _ = element.set_attribute("hidden", "");
    }
}

/// The status element, updated from a live or replay status line.
#[derive(Debug)]
pub struct StatusView {
    element: Element,
    shown_text: Option<String>,
    shown_attributes: Vec<(&'static str, String)>,
}

impl StatusView {
    pub fn new(element: Element) -> Self {
        Self {
            element,
            shown_text: None,
            shown_attributes: Vec::new(),
        }
    }

    pub fn show(&mut self, status: &impl StatusContent) {
        let text = status.text();
        if self.shown_text.as_deref() != Some(text.as_str()) {
            self.element.set_text_content(Some(&text));
            self.shown_text = Some(text);
        }
        let attributes = status.attribute_list();
        if attributes != self.shown_attributes {
            for (name, value) in &attributes {
                let _ = self.element.set_attribute(name, value);
            }
            self.shown_attributes = attributes;
        }
    }
}

/// A text element whose content is set only when it changes.
#[derive(Debug)]
pub struct TextView {
    element: Element,
    shown: String,
}

impl TextView {
    pub fn new(element: Element) -> Self {
        Self {
            element,
            shown: String::new(),
        }
    }

    pub fn show(&mut self, text: String) {
        if self.shown != text {
            self.element.set_text_content(Some(&text));
            self.shown = text;
        }
    }
}

/// DOM labels pinned to points of the scene, moved every frame.
#[derive(Debug)]
pub struct SceneLabels {
    labels: Vec<(Vec3, HtmlElement)>,
}

impl SceneLabels {
    /// Creates one element per label inside `container`.
    pub fn new(
        document: &Document,
        container: &Element,
        labels: &[SceneLabel],
    ) -> Result<Self, JsValue> {
        let labels = labels
            .iter()
            .map(|label| {
                let element: HtmlElement = document.create_element("span")?.unchecked_into();
                element.set_class_name(label.class);
                element.set_text_content(Some(&label.text));
                container.append_child(&element)?;
                Ok((label.position_m, element))
            })
            .collect::<Result<_, JsValue>>()?;
        Ok(Self { labels })
    }

    /// Places every label where its point appears on a canvas of `size_css_px`.
    pub fn place(&self, clip_from_world: Mat4, size_css_px: Vec2) {
        for (position_m, element) in &self.labels {
            let style = element.style();
            match project_to_css_px(clip_from_world, *position_m, size_css_px) {
                Some(px) => {
                    let _ = style.set_property(
                        "transform",
                        &format!(
                            "translate({:.1}px, {:.1}px) translate(-50%, -50%)",
                            px.x, px.y
                        ),
                    );
                    let _ = style.remove_property("visibility");
                }
                None => {
                    let _ = style.set_property("visibility", "hidden");
                }
            }
        }
    }
}
