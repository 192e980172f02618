//! The WebSocket to the bridge, reopened by itself whenever it closes.
//!
//! The bridge sends raw wire bytes in binary messages and keeps no per-client state, so a
//! new connection simply resumes the stream: the decoder resynchronises on the next frame
//! delimiter and the frames missed meanwhile show up as a sequence gap.

use std::cell::RefCell;
use std::rc::Rc;

use js_sys::{ArrayBuffer, Uint8Array};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{BinaryType, CloseEvent, MessageEvent, WebSocket};

use crate::backoff::Backoff;

/// What the link reports to the app.
#[derive(Debug)]
pub enum LinkEvent<'a> {
    Opened,
    Bytes(&'a [u8]),
    /// Closed or failed to open; the next attempt is scheduled.
    Closed,
}

type Handler = Rc<dyn Fn(LinkEvent<'_>)>;

/// Connection state shared by the socket's callbacks.
struct Link {
    url: String,
    backoff: Backoff,
    on_event: Handler,
    /// The live socket and its callbacks; replaced on each attempt, never dropped from
    /// inside one of its own callbacks.
    current: Option<(WebSocket, Callbacks)>,
}

struct Callbacks {
    _open: Closure<dyn FnMut()>,
    _message: Closure<dyn FnMut(MessageEvent)>,
    _close: Closure<dyn FnMut(CloseEvent)>,
}

/// Connects to `url` and keeps reconnecting for the life of the page. The socket's callbacks
/// own the link state, so the caller keeps nothing.
pub fn connect(url: String, on_event: impl Fn(LinkEvent<'_>) + 'static) {
    let link = Rc::new(RefCell::new(Link {
        url,
        backoff: Backoff::default(),
        on_event: Rc::new(on_event),
        current: None,
    }));
    open(&link);
}

fn open(link: &Rc<RefCell<Link>>) {
    let url = link.borrow().url.clone();
    let socket = match WebSocket::new(&url) {
        Ok(socket) => socket,
        Err(error) => {
            web_sys::console::error_2(&format!("LapTrace: cannot open {url}:").into(), &error);
            closed(link);
            return;
        }
    };
    socket.set_binary_type(BinaryType::Arraybuffer);

    // The callbacks hold the link strongly: the link lives as long as the page, and this
    // cycle is what keeps it alive without a global.
    let on_open = {
        let link = Rc::clone(link);
        Closure::<dyn FnMut()>::new(move || {
            let on_event = {
                let mut state = link.borrow_mut();
                state.backoff.reset();
                state.on_event.clone()
            };
            on_event(LinkEvent::Opened);
        })
    };
    let on_message = {
        let on_event = link.borrow().on_event.clone();
        Closure::<dyn FnMut(MessageEvent)>::new(move |event: MessageEvent| {
            // The bridge only sends binary messages; anything else is not ours to decode.
            if let Ok(buffer) = event.data().dyn_into::<ArrayBuffer>() {
                on_event(LinkEvent::Bytes(&Uint8Array::new(&buffer).to_vec()));
            }
        })
    };
    let on_close = {
        let link = Rc::clone(link);
        Closure::<dyn FnMut(CloseEvent)>::new(move |_event: CloseEvent| closed(&link))
    };
    socket.set_onopen(Some(on_open.as_ref().unchecked_ref()));
    socket.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
    // An error is always followed by a close, which is where the retry is scheduled.
    socket.set_onclose(Some(on_close.as_ref().unchecked_ref()));

    let previous = link.borrow_mut().current.replace((
        socket,
        Callbacks {
            _open: on_open,
            _message: on_message,
            _close: on_close,
        },
    ));
    // Runs from the retry timer, not from the old socket's callbacks, so dropping them here
    // is safe; detach them first so a late event cannot reach freed closures.
    if let Some((old, _callbacks)) = previous {
        old.set_onopen(None);
        old.set_onmessage(None);
        old.set_onclose(None);
    }
}

/// Reports the close and schedules the next attempt.
fn closed(link: &Rc<RefCell<Link>>) {
    let (retry_in_ms, on_event) = {
        let mut state = link.borrow_mut();
        (state.backoff.next_delay_ms(), state.on_event.clone())
    };
    on_event(LinkEvent::Closed);

    let link = Rc::clone(link);
    let retry = Closure::once_into_js(move || open(&link));
    let scheduled = web_sys::window().and_then(|window| {
        window
            .set_timeout_with_callback_and_timeout_and_arguments_0(
                retry.unchecked_ref(),
                i32::try_from(retry_in_ms).unwrap_or(i32::MAX),
            )
            .ok()
    });
    if scheduled.is_none() {
        web_sys::console::error_1(&"LapTrace: cannot schedule a reconnect".into());
    }
}
