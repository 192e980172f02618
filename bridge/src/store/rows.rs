//! What the library stores and shows of a session: a new session's fields as the page
//! sends them (checked once), a stored session, its view for the API (notes left out for a
//! share link), a share, and the list's filter and sort. Device set-ups of rows written
//! before the typed set-up are read tolerantly.

use laptrace_core::setup::{DeviceMode, DeviceSetup, InstrumentGeometry};
use laptrace_core::summary::SessionSummary;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::store::ids::SessionId;
use crate::store::stop::{StopReason, StopView};

/// The body of `POST /api/sessions`; every field may be left out.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct NewSession {
    /// Trainee's name or id.
    #[serde(default)]
    pub trainee: String,
    /// Task (peg transfer, pattern cut, suturing, other).
    #[serde(default)]
    pub task: String,
    /// Free notes.
    #[serde(default)]
    pub notes: String,
    /// Whether this is an expert reference.
    #[serde(default)]
    pub expert: bool,
    /// Per device set-up, checked by [`NewSession::validate`].
    #[serde(default)]
    pub devices: Vec<DeviceSetup>,
}

/// Longest trainee or task name accepted, characters.
pub const MAX_NAME_CHARS: usize = 200;

impl NewSession {
    /// `Err` with a sentence for the user when a field is out of bounds.
    pub fn validate(&self) -> Result<(), String> {
        for (field, value, multi_line) in [
            ("trainee", &self.trainee, false),
            ("task", &self.task, false),
            ("notes", &self.notes, true),
        ] {
            refuse_hidden_characters(field, value, multi_line)?;
        }
        for (field, value) in [("trainee", &self.trainee), ("task", &self.task)] {
            if value.chars().count() > MAX_NAME_CHARS {
                return Err(format!(
                    "{field} is longer than {MAX_NAME_CHARS} characters; shorten it"
                ));
            }
        }
        let mut ids: Vec<u8> = self.devices.iter().map(|d| d.device_id).collect();
        ids.sort_unstable();
        if ids.windows(2).any(|w| w[0] == w[1]) {
            return Err("devices lists a device_id twice; give each device once".into());
        }
        for device in &self.devices {
            device
                .validate()
                .map_err(|e| format!("devices: {e}; send metres within the range"))?;
        }
        Ok(())
    }
}

/// Refuses what would print invisibly or reorder the text around it: C0 and C1 control
/// characters and DEL (line feed and tab allowed in multi-line fields), and the bidirectional
/// embeddings, overrides and isolates (U+202A–U+202E, U+2066–U+2069: the "Trojan Source"
/// characters, CVE-2021-42574).
pub fn refuse_hidden_characters(field: &str, value: &str, multi_line: bool) -> Result<(), String> {
    for (i, c) in value.chars().enumerate() {
        let allowed_space = multi_line && matches!(c, '\n' | '\t');
        let control = c.is_control() && !allowed_space;
        let bidi = matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}');
        if control || bidi {
            return Err(format!(
                "{field} holds the invisible character U+{:04X} at character {}; type it again without control or text-direction characters",
                u32::from(c),
                i + 1
            ));
        }
    }
    Ok(())
}

/// One row of the library.
#[derive(Debug, Clone, PartialEq)]
pub struct Session {
    /// Its id.
    pub id: SessionId,
    /// Host time it started, µs since the Unix epoch.
    pub started_at_us: i64,
    /// Host time it ended, or `None` while it records.
    pub ended_at_us: Option<i64>,
    /// Trainee's name or id.
    pub trainee: String,
    /// Task.
    pub task: String,
    /// Free notes.
    pub notes: String,
    /// Expert reference.
    pub expert: bool,
    /// Per device set-up as it was started with (rows older than the checks read by
    /// `devices_from_json`).
    pub devices: Vec<DeviceSetup>,
    /// The recording, relative to the data dir.
    pub raw_file: String,
    /// Its length when the session closed.
    pub raw_bytes: u64,
    /// Headline numbers, computed when it closed.
    pub summary: Option<SessionSummary>,
    /// Closed by start-up recovery after a crash.
    pub recovered: bool,
    /// Why it stopped; `None` while it records, and for rows older than the reason.
    pub stop: Option<StopReason>,
    /// When it was moved to the trash; `None` while it is not.
    pub deleted_at_us: Option<i64>,
}

impl Session {
    /// The session as the API answers it; `now_us` gives an open session's duration so far.
    /// Share links (`with_notes == false`) leave the notes out.
    pub fn view(&self, now_us: u64, with_notes: bool) -> SessionView {
        let end_us = self.ended_at_us.unwrap_or(now_us as i64);
        SessionView {
            id: self.id.as_str().to_owned(),
            started_at_us: self.started_at_us,
            ended_at_us: self.ended_at_us,
            duration_s: (end_us - self.started_at_us).max(0) as f64 * 1e-6,
            trainee: self.trainee.clone(),
            task: self.task.clone(),
            expert: self.expert,
            devices: self.devices.clone(),
            raw_bytes: self.raw_bytes,
            recovered: self.recovered,
            stop: self.stop.as_ref().map(StopView::from),
            deleted_at_us: self.deleted_at_us,
            summary: self.summary,
            notes: with_notes.then(|| self.notes.clone()),
        }
    }
}

/// A session as the API answers it (docs/SESSIONS-API.md; the page's `sessions::Session`
/// reads it). Non-finite summary figures are written as `null`, which JSON has no other
/// word for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionView {
    /// Its id.
    pub id: String,
    /// Host time it started, µs since the Unix epoch.
    pub started_at_us: i64,
    /// Host time it ended, `null` while it records.
    pub ended_at_us: Option<i64>,
    /// Its length so far, seconds.
    pub duration_s: f64,
    /// Trainee's name or id.
    pub trainee: String,
    /// Task.
    pub task: String,
    /// Expert reference.
    pub expert: bool,
    /// Per device set-up.
    pub devices: Vec<DeviceSetup>,
    /// The recording's length when it closed.
    pub raw_bytes: u64,
    /// Closed by start-up recovery after a crash.
    pub recovered: bool,
    /// Why it stopped (`null` while it records, and for sessions older than the reason).
    pub stop: Option<StopView>,
    /// When it was moved to the trash; left out while it is not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deleted_at_us: Option<i64>,
    /// Headline numbers, once it closed.
    pub summary: Option<SessionSummary>,
    /// Free notes; left out for share links.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
}

/// The devices of a stored row. Rows written since the set-up is checked parse as they are;
/// older rows (any JSON the page or a script sent: `"mode": ""`, `"geometry": null`, the
/// `trocar` alias of instrument mode, unknown or mistyped fields) are read field by field,
/// keeping what has its type and dropping the rest, so that every old session still lists.
/// Ranges are not checked here: a reader that tracks with the geometry checks it and says
/// why it cannot.
pub(super) fn devices_from_json(json: &str) -> Vec<DeviceSetup> {
    let Ok(Value::Array(items)) = serde_json::from_str::<Value>(json) else {
        return Vec::new();
    };
    items
        .into_iter()
        .filter_map(
            |item| match serde_json::from_value::<DeviceSetup>(item.clone()) {
                Ok(setup) => Some(setup),
                Err(_) => old_device(&item),
            },
        )
        .collect()
}

/// One device of a row older than the checks; `None` without a usable `device_id`.
fn old_device(item: &Value) -> Option<DeviceSetup> {
    let device_id = u8::try_from(item.get("device_id")?.as_u64()?).ok()?;
    let text = |key: &str| {
        item.get(key)
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_owned()
    };
    let mode = match text("mode").trim() {
        "trocar" => Some(DeviceMode::Instrument),
        other => other.parse().ok(),
    };
    let geometry = item.get("geometry").filter(|g| g.is_object()).map(|g| {
        let field = |key: &str| g.get(key).cloned().unwrap_or(Value::Null);
        InstrumentGeometry {
            shaft_axis: serde_json::from_value(field("shaft_axis")).ok(),
            sensor_to_tip_m: g.get("sensor_to_tip_m").and_then(Value::as_f64),
            port_m: serde_json::from_value(field("port_m")).ok(),
        }
    });
    Some(DeviceSetup {
        device_id,
        instrument: text("instrument"),
        hand: text("hand"),
        mode,
        geometry: geometry.filter(|g| *g != InstrumentGeometry::default()),
    })
}

/// One share link. The library keeps only its token's SHA-256 and first characters; the
/// token itself exists only in the answer that made it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Share {
    /// Its number in the library, by which the lab revokes it.
    pub id: i64,
    /// The token's first characters ([`crate::store::ids::SHARE_PREFIX_CHARS`]).
    pub prefix: String,
    /// The whole token: only when the share was made just now.
    pub token: Option<String>,
    /// The session it opens.
    pub session_id: SessionId,
    /// Created, µs since the Unix epoch.
    pub created_at_us: i64,
}

/// The order of a listing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum SortKey {
    /// Start time (the default).
    #[default]
    StartedAt,
    /// Duration (an open session counts up to now).
    Duration,
    /// Trainee, case-insensitive.
    Trainee,
}

/// A listing's filters and order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ListFilter {
    /// Sessions whose trainee contains this, case-insensitive.
    pub trainee: Option<String>,
    /// Sessions of exactly this task, case-insensitive.
    pub task: Option<String>,
    /// Started at or after, µs since the Unix epoch.
    pub from_us: Option<i64>,
    /// Started before, µs since the Unix epoch.
    pub until_us: Option<i64>,
    /// Order.
    pub sort: SortKey,
    /// Ascending (default: descending, newest first).
    pub ascending: bool,
}
