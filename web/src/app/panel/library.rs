//! The session library: the list of sessions (filters by trainee, task and day; sort), and
//! per session its replay and report links, downloads, share links (make, copy, revoke)
//! and delete.

use std::collections::BTreeMap;
use std::rc::Rc;

use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{Document, Element, Event, HtmlElement, HtmlInputElement, HtmlSelectElement};

use super::{set_message, Panel, Shared, SHARE_LOOKUPS_AT_ONCE};
use crate::app::api::{self, ApiError};
use crate::app::dom;
use crate::route::session_page_url;
use crate::sessions::{
    format_clock, format_start, headline, task_label, Day, ListFilter, Session, Share, SortOrder,
};

/// The library's elements and what it knows beyond the sessions.
pub(super) struct Library {
    pub(super) document: Document,
    pub(super) f_trainee: HtmlInputElement,
    pub(super) f_task: HtmlSelectElement,
    pub(super) f_from: HtmlInputElement,
    pub(super) f_to: HtmlInputElement,
    pub(super) f_sort: HtmlSelectElement,
    pub(super) count: Element,
    pub(super) message: Element,
    pub(super) list: Element,
    /// The page's `location.search`, for the keys replay links carry over.
    pub(super) search: String,
    /// Live share links per session id, as `GET /api/sessions/{id}/shares` gave them.
    pub(super) shares: BTreeMap<String, Vec<Share>>,
    /// A line under a share link ("copied"), by token.
    pub(super) share_notes: BTreeMap<String, String>,
}

/// The filters' and the list's listeners, for the life of the page.
pub(super) fn wire(shared: &Shared) -> Result<(), JsValue> {
    let p = shared.borrow();
    for (element, event_name) in [
        (p.library.f_trainee.unchecked_ref::<Element>(), "input"),
        (p.library.f_task.unchecked_ref(), "change"),
        (p.library.f_from.unchecked_ref(), "change"),
        (p.library.f_to.unchecked_ref(), "change"),
        (p.library.f_sort.unchecked_ref(), "change"),
    ] {
        dom::listen(element, event_name, {
            let shared = Rc::clone(shared);
            move |_event: Event| shared.borrow_mut().render_list()
        })?;
    }
    dom::listen(&p.library.list, "click", {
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

/// Looks up the share links of listed sessions not looked up yet.
pub(super) async fn load_shares(shared: &Shared) {
    let ids: Vec<String> = {
        let p = shared.borrow();
        let filter = p.library.filter();
        filter
            .apply(&p.sessions, dom::utc_offset_min(), dom::unix_now_us())
            .into_iter()
            .filter(|s| !p.library.shares.contains_key(&s.id))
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
            .library
            .shares
            .insert(id, shares.unwrap_or_default());
    }
    shared.borrow_mut().render_list();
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
        // `token` is the share's key: its number, or (from an older bridge) its token.
        "revoke" => match token.filter(|t| {
            crate::route::is_share_token(t)
                || (!t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()))
        }) {
            Some(key) => {
                let result = api::write("DELETE", &format!("/api/shares/{key}"), None).await;
                // Gone either way: a 404 means it was already revoked.
                if result.is_ok() || result.as_ref().is_err_and(ApiError::not_found) {
                    let mut p = shared.borrow_mut();
                    p.forget_share(&key);
                    set_message(&p.library.message, "share link revoked", false);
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
                    "Delete the session of {} ({}, {})?\n\n{}",
                    s.trainee_label(),
                    task_label(&s.task),
                    format_start(s.started_at_us, dom::utc_offset_min()),
                    p.trash_words()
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
                p.library.shares.remove(&id);
                p.sessions.retain(|s| s.id != id);
                set_message(&p.library.message, "session deleted", false);
                p.render_list();
            }
            if result.is_ok() {
                super::trash::load(&shared).await;
            }
            result.map(|_| ())
        }
        _ => Ok(()),
    };
    if let Err(error) = result {
        let p = shared.borrow();
        set_message(&p.library.message, &error.message, true);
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
        let shares = p.library.shares.entry(id.to_owned()).or_default();
        // The answer has the token, which the list never will: it replaces a listed copy.
        shares.retain(|s| s.key() != share.key());
        shares.push(share.clone());
        p.render_list();
    }
    copy_link(shared, &share.key()).await;
    Ok(())
}

/// Copies the share link with key `token` to the clipboard and says whether it could.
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
    p.library
        .share_notes
        .insert(token.to_owned(), note.to_owned());
    p.render_list();
}

impl Panel {
    /// Drops the revoked share link with key `token` everywhere it is shown.
    fn forget_share(&mut self, token: &str) {
        for shares in self.library.shares.values_mut() {
            shares.retain(|s| s.key() != token);
        }
        for session in &mut self.sessions {
            session.shares.retain(|s| s.key() != token);
        }
        self.library.share_notes.remove(token);
    }

    /// The list as the filters select it, or why it is empty.
    pub(super) fn render_list(&mut self) {
        let now_us = dom::unix_now_us();
        let offset_min = dom::utc_offset_min();
        let library = &self.library;
        let filter = library.filter();
        let shown = filter.apply(&self.sessions, offset_min, now_us);
        library.list.set_text_content(None);
        let count = match (self.sessions.len(), shown.len()) {
            (0, _) => String::new(),
            (all, n) if all == n => format!("{all}"),
            (all, n) => format!("{n} of {all}"),
        };
        library.count.set_text_content(Some(&count));
        if let Some(reason) = &self.api_off {
            set_message(&library.message, reason, false);
            return;
        }
        let empty_text = if !self.loaded {
            Some("loading…")
        } else if self.sessions.is_empty() {
            Some(if self.record.enabled {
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
                let _ = library.list.append_child(&li);
            }
            return;
        }
        for session in shown {
            match library.session_item(session, now_us, offset_min) {
                Ok(li) => {
                    let _ = library.list.append_child(&li);
                }
                Err(error) => web_sys::console::error_1(&error),
            }
        }
    }
}

impl Library {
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
        let stopped = match &s.stop {
            Some(stop) => stop.badge().map(|text| (text, stop.message.as_str())),
            None if s.recovered => Some((
                "recovered",
                "closed at its last intact frame after the bridge stopped unexpectedly",
            )),
            None => None,
        };
        if let Some((text, why)) = stopped {
            let badge = dom::create(d, "span", "badge", Some(text))?;
            badge.set_title(why);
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
        // The links made on this page carry their token; listed ones only a prefix.
        let mut shares: Vec<&Share> = Vec::new();
        for share in self
            .shares
            .get(&s.id)
            .into_iter()
            .flatten()
            .chain(s.live_shares())
        {
            if share.revoked_at_us.is_none() && !shares.iter().any(|k| k.key() == share.key()) {
                shares.push(share);
            }
        }
        for share in shares {
            let key = share.key();
            let row = dom::create(d, "div", "share-row", None)?;
            let shown_once = match share.path() {
                Some(path) => {
                    let field: HtmlInputElement =
                        dom::create(d, "input", "", None)?.unchecked_into();
                    field.set_read_only(true);
                    field.set_value(&format!("{origin}{path}"));
                    field.set_attribute("data-share", &key)?;
                    field.set_attribute("aria-label", "share link")?;
                    row.append_child(&field)?;
                    let copy = button("Copy", "copy", "")?;
                    copy.set_attribute("data-token", &key)?;
                    row.append_child(&copy)?;
                    false
                }
                None => {
                    let hint = dom::create(d, "code", "share-hint", Some(&share.hint()))?;
                    hint.set_title("the whole link was shown once, when it was made");
                    row.append_child(&hint)?;
                    true
                }
            };
            let revoke = button("Revoke", "revoke", "quiet warn")?;
            revoke.set_attribute("data-token", &key)?;
            row.append_child(&revoke)?;
            let note = match self.share_notes.get(&key) {
                Some(note) => note.as_str(),
                None if shown_once => "shown once when made; make a new link to copy one",
                None => "",
            };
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
