//! The trash: sessions deleted from the library, each with when it goes for good and a
//! Restore button, until the bridge deletes them (`--trash-days`, docs/SESSIONS-API.md).

use std::rc::Rc;

use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{Element, Event};

use super::{set_message, Panel, Shared};
use crate::app::api;
use crate::app::dom;
use crate::sessions::{format_start, task_label, Trash};

/// The trash's elements and what the bridge last said is in it.
pub(super) struct TrashList {
    /// The `<details>` around it, hidden while the trash is empty.
    pub(super) section: Element,
    pub(super) count: Element,
    pub(super) list: Element,
    pub(super) trash: Trash,
}

/// The Restore buttons' listener, for the life of the page.
pub(super) fn wire(shared: &Shared) -> Result<(), JsValue> {
    let p = shared.borrow();
    dom::listen(&p.trash.list, "click", {
        let shared = Rc::clone(shared);
        move |event: Event| {
            let Some(target) = event.target().and_then(|t| t.dyn_into::<Element>().ok()) else {
                return;
            };
            let Some(id) = target
                .closest("button[data-action=restore]")
                .ok()
                .flatten()
                .and_then(|b| b.closest("li[data-id]").ok().flatten())
                .and_then(|li| li.get_attribute("data-id"))
            else {
                return;
            };
            let shared = Rc::clone(&shared);
            wasm_bindgen_futures::spawn_local(async move { restore(shared, id).await });
        }
    })
}

async fn restore(shared: Shared, id: String) {
    let result = api::write("POST", &format!("/api/trash/{id}/restore"), None).await;
    {
        let p = shared.borrow();
        match &result {
            Ok(_) => set_message(&p.library.message, "session restored", false),
            Err(error) => set_message(&p.library.message, &error.message, true),
        }
    }
    super::refresh(&shared).await;
}

/// Re-reads the trash (an older bridge without one: it stays hidden).
pub(super) async fn load(shared: &Shared) {
    let trash = api::get_json::<Trash>("/api/trash")
        .await
        .unwrap_or_default();
    let mut p = shared.borrow_mut();
    p.trash.trash = trash;
    if let Err(e) = p.render_trash() {
        web_sys::console::error_1(&e);
    }
}

impl Panel {
    fn render_trash(&self) -> Result<(), JsValue> {
        let d = &self.document;
        let t = &self.trash;
        t.list.set_inner_html("");
        let n = t.trash.sessions.len();
        dom::set_shown(&t.section, n > 0);
        t.count.set_text_content(Some(&n.to_string()));
        let offset_min = dom::utc_offset_min();
        for item in &t.trash.sessions {
            let s = &item.session;
            let li = dom::create(d, "li", "session", None)?;
            li.set_attribute("data-id", &s.id)?;
            let when = |us: i64| format_start(us, offset_min);
            let text = format!(
                "{} · {} · {} · deleted {}, for good {}",
                s.trainee_label(),
                task_label(&s.task),
                when(s.started_at_us),
                s.deleted_at_us.map_or_else(String::new, when),
                when(item.purge_at_us)
            );
            let meta = dom::create(d, "span", "session-meta", Some(&text))?;
            li.append_child(&meta)?;
            let button = dom::create(d, "button", "quiet", Some("Restore"))?;
            button.set_attribute("type", "button")?;
            button.set_attribute("data-action", "restore")?;
            li.append_child(&button)?;
            t.list.append_child(&li)?;
        }
        Ok(())
    }

    /// What the delete question says about the trash.
    pub(super) fn trash_words(&self) -> String {
        match self.trash.trash.keep_days {
            days if days > 0.0 => {
                format!("It goes to the trash below, where it can be restored for {days:.0} days.")
            }
            _ => "Its recording and share links are removed for good.".to_owned(),
        }
    }
}
