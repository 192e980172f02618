//! The page around the canvas: status line, legend, scale caption and scene labels.
//! Writes touch the DOM only when what they show has changed.

use glam::{Mat4, Vec2, Vec3};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{Document, Element, HtmlElement};

use crate::camera::project_to_css_px;
use crate::geometry::SceneLabel;
use crate::status::{failure_text, StatusLine};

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

/// The status element, updated from a [`StatusLine`].
#[derive(Debug)]
pub struct StatusView {
    element: Element,
    shown: Option<StatusLine>,
}

impl StatusView {
    pub fn new(element: Element) -> Self {
        Self {
            element,
            shown: None,
        }
    }

    pub fn show(&mut self, status: &StatusLine) {
        if self.shown.as_ref() == Some(status) {
            return;
        }
        self.element.set_text_content(Some(&status.text()));
        for (name, value) in status.attributes() {
            let _ = self.element.set_attribute(name, &value);
        }
        self.shown = Some(status.clone());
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
