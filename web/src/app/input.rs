//! Pointer and wheel input on the canvas, turned into orbit-camera moves: drag to rotate,
//! wheel to zoom, double-click to reset.

use std::cell::{Cell, RefCell};
use std::rc::Rc;

use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{AddEventListenerOptions, HtmlCanvasElement, MouseEvent, PointerEvent, WheelEvent};

use crate::camera::OrbitCamera;

/// Pixels per wheel "line" and "page", for browsers that report those units.
const WHEEL_LINE_PX: f64 = 16.0;
const WHEEL_PAGE_PX: f64 = 400.0;

/// Listens on `canvas` for as long as the page lives, moving `camera`.
pub fn attach(canvas: &HtmlCanvasElement, camera: Rc<RefCell<OrbitCamera>>) -> Result<(), JsValue> {
    // Pointer id and last position of the drag in progress.
    let drag: Rc<Cell<Option<(i32, f64, f64)>>> = Rc::new(Cell::new(None));

    let on_down = {
        let drag = Rc::clone(&drag);
        let canvas = canvas.clone();
        move |event: PointerEvent| {
            if event.button() != 0 {
                return;
            }
            // Capture keeps the drag alive when the pointer leaves the canvas.
            let _ = canvas.set_pointer_capture(event.pointer_id());
            drag.set(Some((
                event.pointer_id(),
                event.client_x().into(),
                event.client_y().into(),
            )));
        }
    };
    let on_move = {
        let drag = Rc::clone(&drag);
        let camera = Rc::clone(&camera);
        move |event: PointerEvent| {
            let Some((id, x, y)) = drag.get() else { return };
            if id != event.pointer_id() {
                return;
            }
            let (new_x, new_y) = (f64::from(event.client_x()), f64::from(event.client_y()));
            camera
                .borrow_mut()
                .rotate_by_drag_px((new_x - x) as f32, (new_y - y) as f32);
            drag.set(Some((id, new_x, new_y)));
        }
    };
    let on_up = {
        let drag = Rc::clone(&drag);
        move |event: PointerEvent| {
            if drag
                .get()
                .is_some_and(|(id, _, _)| id == event.pointer_id())
            {
                drag.set(None);
            }
        }
    };
    let on_wheel = {
        let camera = Rc::clone(&camera);
        move |event: WheelEvent| {
            // The page itself does not scroll; the wheel belongs to the view.
            event.prevent_default();
            let unit_px = match event.delta_mode() {
                WheelEvent::DOM_DELTA_LINE => WHEEL_LINE_PX,
                WheelEvent::DOM_DELTA_PAGE => WHEEL_PAGE_PX,
                _ => 1.0,
            };
            camera
                .borrow_mut()
                .zoom_by_wheel_px((event.delta_y() * unit_px) as f32);
        }
    };
    let on_double_click = move |_event: MouseEvent| camera.borrow_mut().reset();

    listen(canvas, "pointerdown", on_down, None)?;
    listen(canvas, "pointermove", on_move, None)?;
    listen(canvas, "pointerup", on_up.clone(), None)?;
    listen(canvas, "pointercancel", on_up, None)?;
    // Non-passive, or the browser ignores `prevent_default` and scrolls.
    let not_passive = AddEventListenerOptions::new();
    not_passive.set_passive(false);
    listen(canvas, "wheel", on_wheel, Some(&not_passive))?;
    listen(canvas, "dblclick", on_double_click, None)?;
    Ok(())
}

/// Adds a listener that stays for the life of the page (hence `forget`).
fn listen<E: JsCast + 'static>(
    canvas: &HtmlCanvasElement,
    event_name: &str,
    handler: impl FnMut(E) + 'static,
    options: Option<&AddEventListenerOptions>,
) -> Result<(), JsValue> {
    let closure = Closure::<dyn FnMut(JsValue)>::new({
        let mut handler = handler;
        move |event: JsValue| handler(event.unchecked_into::<E>())
    });
    let callback = closure.as_ref().unchecked_ref();
    match options {
        Some(options) => canvas.add_event_listener_with_callback_and_add_event_listener_options(
            event_name, callback, options,
        )?,
        None => canvas.add_event_listener_with_callback(event_name, callback)?,
    }
    closure.forget();
    Ok(())
}
