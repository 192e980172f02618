//! The session library as the page sees it: the API's JSON (`docs/SESSIONS-API.md`), the
//! list's filters and sort orders, and how sessions are written on screen.
//!
//! The page fetches the whole list once and filters and sorts it here, so typing in a filter
//! answers at once and needs no round trip; a lab's library is hundreds of sessions, not
//! millions.

use std::collections::BTreeMap;

use serde::{Deserialize, Deserializer, Serialize};

pub use laptrace_core::setup::DeviceSetup;

use crate::instrument::{DeviceSettings, ModeChoice, SettingsBook};

/// The tasks offered by the record form, as sent to the bridge and shown (the bridge keeps
/// the text as it is, so exports read as plain words).
pub const TASKS: [&str; 4] = ["peg transfer", "pattern cut", "suturing", "other"];

/// Instruments offered per device.
pub const INSTRUMENTS: [&str; 5] = ["grasper", "dissector", "needle driver", "scissors", "other"];
/// Hands offered per device.
pub const HANDS: [&str; 2] = ["right", "left"];

/// How a task is written: as it came, with `snake_case` keys (from scripts) as words.
pub fn task_label(task: &str) -> String {
    task.trim().replace('_', " ")
}

/// A session as the API returns it. Lenient: fields this page does not need may be absent.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
pub struct Session {
    pub id: String,
    #[serde(default)]
    pub started_at_us: i64,
    #[serde(default)]
    pub ended_at_us: Option<i64>,
    #[serde(default)]
    pub duration_s: Option<f64>,
    #[serde(default)]
    pub trainee: String,
    #[serde(default)]
    pub task: String,
    /// Not sent for shared sessions.
    #[serde(default)]
    pub notes: Option<String>,
    #[serde(default, deserialize_with = "lenient_bool")]
    pub expert: bool,
    #[serde(default, deserialize_with = "lenient_bool")]
    pub recovered: bool,
    /// Why it stopped; absent while it records and from bridges older than the reason.
    #[serde(default)]
    pub stop: Option<Stop>,
    /// When it was moved to the trash (only sessions in the trash have it).
    #[serde(default)]
    pub deleted_at_us: Option<i64>,
    #[serde(default)]
    pub summary: Option<Summary>,
    /// Share links, where the bridge lists them.
    #[serde(default)]
    pub shares: Vec<Share>,
    /// The devices' setups as the session was started with them.
    #[serde(default)]
    pub devices: Vec<DeviceSetup>,
}

/// `GET /api/trash`: the deleted sessions, restorable for `keep_days`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
pub struct Trash {
    #[serde(default)]
    pub keep_days: f64,
    #[serde(default)]
    pub sessions: Vec<Trashed>,
}

/// A session in the trash and when the bridge deletes it for good.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
pub struct Trashed {
    #[serde(flatten)]
    pub session: Session,
    #[serde(default)]
    pub purge_at_us: i64,
}

/// Why a session stopped, as the bridge says it (docs/SESSIONS-API.md).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
pub struct Stop {
    /// `requested`, `shutdown`, `longest_session`, `disk_low`, `write_failed`, `recovered`,
    /// `adopted` (a newer bridge may add more).
    #[serde(default)]
    pub kind: String,
    /// The reason in a sentence.
    #[serde(default)]
    pub message: String,
}

impl Stop {
    /// The library list's badge for a stop the lab did not ask for; `None` for one it did.
    pub fn badge(&self) -> Option<&'static str> {
        match self.kind.as_str() {
            "requested" => None,
            "shutdown" => Some("stopped at shutdown"),
            "longest_session" => Some("stopped: time limit"),
            "disk_low" => Some("stopped: disk full"),
            "write_failed" => Some("stopped: write failed"),
            "recovered" | "adopted" => Some("recovered"),
            _ => Some("stopped"),
        }
    }
}

/// The settings a device of a session was recorded with, where it says: its mode, and the
/// geometry's values over [`DeviceSettings::default_for`] where it leaves some out. `None`
/// for a set-up without a mode, or one whose numbers do not pass the form's checks (a row
/// older than the bridge's).
pub fn recorded_settings(setup: &DeviceSetup) -> Option<DeviceSettings> {
    let defaults = DeviceSettings::default_for(setup.device_id);
    let g = setup.geometry.unwrap_or_default();
    DeviceSettings {
        mode: setup.mode?,
        shaft_axis: g.shaft_axis.unwrap_or(defaults.shaft_axis),
        sensor_to_tip_mm: g
            .sensor_to_tip_m
            .map_or(defaults.sensor_to_tip_mm, |m| m * 1e3),
        port_mm: g.port_m.map_or(defaults.port_mm, |p| p.map(|m| m * 1e3)),
    }
    .checked()
    .ok()
}

/// The set-up of device `device_id` on `instrument` in `hand`, tracked with `settings`: what
/// a new session records, so that its replay uses them.
pub fn device_setup(
    device_id: u8,
    instrument: &str,
    hand: &str,
    settings: Option<&DeviceSettings>,
) -> DeviceSetup {
    DeviceSetup {
        device_id,
        instrument: instrument.to_owned(),
        hand: hand.to_owned(),
        mode: settings.map(|s| s.mode),
        geometry: settings.map(DeviceSettings::geometry),
    }
}

impl Session {
    /// The settings to replay this session with: each device's as recorded where the
    /// session says, else what `remembered` holds for it (this browser's), else free mode
    /// (a session that does not say was not set up in instrument mode, and free mode is
    /// also far cheaper to replay: instrument mode costs ~25 µs a sample, free mode ~1 µs;
    /// `tests/browser/replay.mjs` measures both).
    pub fn settings_book(&self, remembered: BTreeMap<String, DeviceSettings>) -> SettingsBook {
        let mut book = SettingsBook {
            by_key: remembered,
            ..SettingsBook::with_default_mode(ModeChoice::Free)
        };
        for device in &self.devices {
            if let Some(settings) = recorded_settings(device) {
                book.by_device.insert(device.device_id, settings);
            }
        }
        book
    }
}

/// The headline numbers `core::summary` computes when a session closes.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(default)]
pub struct Summary {
    pub samples: u64,
    pub devices: u64,
    pub frames_dropped: u64,
    pub gaps: u64,
    /// NaN where the bridge sent `null` (a non-finite figure).
    #[serde(deserialize_with = "lenient_f64")]
    pub duration_s: f64,
    #[serde(deserialize_with = "lenient_f64")]
    pub path_length_m: f64,
}

/// A share link. `POST …/shares` answers with its token, once; the lab's list
/// (`GET …/shares`) has only its number and the token's first characters.
#[derive(Clone, Debug, Default, Deserialize, PartialEq, Eq)]
pub struct Share {
    /// Its number (0 from a bridge older than numbered links).
    #[serde(default)]
    pub id: i64,
    /// The token's first characters.
    #[serde(default)]
    pub prefix: String,
    /// The whole token: only in the answer that made the link.
    #[serde(default)]
    pub token: String,
    #[serde(default)]
    pub url: String,
    #[serde(default)]
    pub revoked_at_us: Option<i64>,
}

impl Share {
    /// The page's path for it (`/s/<token>`), if this answer had the token.
    pub fn path(&self) -> Option<String> {
        if self.url.starts_with('/') {
            Some(self.url.clone())
        } else if !self.token.is_empty() {
            Some(format!("/s/{}", self.token))
        } else {
            None
        }
    }

    /// What names it to the bridge and on the page: its number, else its token.
    pub fn key(&self) -> String {
        if self.id > 0 {
            self.id.to_string()
        } else {
            self.token.clone()
        }
    }

    /// What the list shows of a link whose token it does not have: `/s/ABCDEF…`.
    pub fn hint(&self) -> String {
        let start: String = if self.prefix.is_empty() {
            self.token.chars().take(6).collect()
        } else {
            self.prefix.clone()
        };
        format!("/s/{start}…")
    }
}

/// A number, or NaN for `null` (JSON has no word for a non-finite number).
fn lenient_f64<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

/// `true`/`false`, or SQLite's 0/1.
fn lenient_bool<'de, D: Deserializer<'de>>(deserializer: D) -> Result<bool, D::Error> {
    Ok(match serde_json::Value::deserialize(deserializer)? {
        serde_json::Value::Bool(b) => b,
        serde_json::Value::Number(n) => n.as_f64().is_some_and(|x| x != 0.0),
        _ => false,
    })
}

impl Session {
    pub fn is_open(&self) -> bool {
        self.ended_at_us.is_none()
    }

    /// Length in seconds: the bridge's figure, else from the times; an open session counts
    /// up to `now_us`.
    pub fn duration_s(&self, now_us: i64) -> f64 {
        if let Some(d) = self.duration_s.filter(|d| d.is_finite()) {
            return d;
        }
        let end = self.ended_at_us.unwrap_or(now_us);
        ((end - self.started_at_us) as f64 * 1e-6).max(0.0)
    }

    /// `Ana`, or a placeholder when no name was given.
    pub fn trainee_label(&self) -> &str {
        if self.trainee.trim().is_empty() {
            "no name"
        } else {
            self.trainee.trim()
        }
    }

    /// Share links not revoked.
    pub fn live_shares(&self) -> impl Iterator<Item = &Share> {
        self.shares.iter().filter(|s| s.revoked_at_us.is_none())
    }
}

/// The body of `POST /api/sessions`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct NewSession {
    pub trainee: String,
    pub task: String,
    pub notes: String,
    pub expert: bool,
    pub devices: Vec<DeviceSetup>,
}

/// A sentence for a failed API call: the bridge's own `{error}` when it sent one.
pub fn error_message(status: u16, body: &str) -> String {
    #[derive(Deserialize)]
    struct ErrorBody {
        error: String,
    }
    if let Ok(ErrorBody { error }) = serde_json::from_str::<ErrorBody>(body) {
        if !error.trim().is_empty() {
            return error;
        }
    }
    match status {
        0 => "the bridge did not answer; is `laptrace serve` running?".to_owned(),
        401 | 403 => "this needs the lab token: sign in at /login, or open the page once with \
                      the ?token=… link the bridge printed when it first started"
            .to_owned(),
        404 => "not found (deleted?)".to_owned(),
        503 => "recording is off: start the bridge with --data-dir to record".to_owned(),
        _ => format!("the bridge answered {status}"),
    }
}

/// The list's orders, as the sort menu offers them: `(key, label)`.
pub const SORTS: [(SortOrder, &str, &str); 6] = [
    (SortOrder::Newest, "newest", "newest first"),
    (SortOrder::Oldest, "oldest", "oldest first"),
    (SortOrder::Longest, "longest", "longest first"),
    (SortOrder::Shortest, "shortest", "shortest first"),
    (SortOrder::TraineeAz, "trainee", "trainee A–Z"),
    (SortOrder::TraineeZa, "trainee-desc", "trainee Z–A"),
];

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SortOrder {
    #[default]
    Newest,
    Oldest,
    Longest,
    Shortest,
    TraineeAz,
    TraineeZa,
}

impl SortOrder {
    pub fn from_key(key: &str) -> Self {
        SORTS
            .iter()
            .find(|(_, k, _)| *k == key)
            .map_or(Self::default(), |(order, _, _)| *order)
    }
}

/// A calendar day (proleptic Gregorian).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Day {
    pub year: i32,
    pub month: u32,
    pub day: u32,
}

impl Day {
    /// `YYYY-MM-DD`, as `<input type="date">` gives it; `None` for anything else (an empty
    /// field means "no limit").
    pub fn parse(text: &str) -> Option<Self> {
        let mut parts = text.trim().splitn(3, '-');
        let year = parts.next()?.parse().ok()?;
        let month = parts.next()?.parse().ok()?;
        let day = parts.next()?.parse().ok()?;
        ((1..=12).contains(&month) && (1..=31).contains(&day)).then_some(Self { year, month, day })
    }

    /// The local day of `unix_us` at `utc_offset_min` minutes east of UTC.
    pub fn of_unix_us(unix_us: i64, utc_offset_min: i32) -> Self {
        let local_s = unix_us.div_euclid(1_000_000) + i64::from(utc_offset_min) * 60;
        civil_from_days(local_s.div_euclid(86_400))
    }
}

/// Days since 1970-01-01 → calendar day (Howard Hinnant's algorithm).
fn civil_from_days(days: i64) -> Day {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = (yoe + era * 400 + i64::from(month <= 2)) as i32;
    Day { year, month, day }
}

/// The list's filters, as typed in the panel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ListFilter {
    /// Part of the trainee's name, any case; empty: everyone.
    pub trainee: String,
    /// A task key; `None`: every task.
    pub task: Option<String>,
    /// First and last day shown (local time), inclusive.
    pub from: Option<Day>,
    pub to: Option<Day>,
    pub sort: SortOrder,
}

impl ListFilter {
    pub fn matches(&self, session: &Session, utc_offset_min: i32) -> bool {
        let needle = self.trainee.trim().to_lowercase();
        if !needle.is_empty() && !session.trainee.to_lowercase().contains(&needle) {
            return false;
        }
        if let Some(task) = &self.task {
            if task_label(task).to_lowercase() != task_label(&session.task).to_lowercase() {
                return false;
            }
        }
        let day = Day::of_unix_us(session.started_at_us, utc_offset_min);
        self.from.is_none_or(|from| day >= from) && self.to.is_none_or(|to| day <= to)
    }

    /// The sessions to show, in order.
    pub fn apply<'a>(
        &self,
        sessions: &'a [Session],
        utc_offset_min: i32,
        now_us: i64,
    ) -> Vec<&'a Session> {
        let mut shown: Vec<&Session> = sessions
            .iter()
            .filter(|s| self.matches(s, utc_offset_min))
            .collect();
        let by_start = |a: &&Session, b: &&Session| a.started_at_us.cmp(&b.started_at_us);
        let by_duration =
            |a: &&Session, b: &&Session| a.duration_s(now_us).total_cmp(&b.duration_s(now_us));
        let by_trainee = |a: &&Session, b: &&Session| {
            a.trainee
                .to_lowercase()
                .cmp(&b.trainee.to_lowercase())
                .then_with(|| b.started_at_us.cmp(&a.started_at_us))
        };
        match self.sort {
            SortOrder::Newest => shown.sort_by(|a, b| by_start(b, a)),
            SortOrder::Oldest => shown.sort_by(by_start),
            SortOrder::Longest => shown.sort_by(|a, b| by_duration(b, a)),
            SortOrder::Shortest => shown.sort_by(by_duration),
            SortOrder::TraineeAz => shown.sort_by(by_trainee),
            SortOrder::TraineeZa => shown.sort_by(|a, b| {
                b.trainee
                    .to_lowercase()
                    .cmp(&a.trainee.to_lowercase())
                    .then_with(|| b.started_at_us.cmp(&a.started_at_us))
            }),
        }
        shown
    }
}

/// `0:42`, `12:05`, `1:02:03`: a duration on a clock.
pub fn format_clock(seconds: f64) -> String {
    let total = if seconds.is_finite() {
        seconds.max(0.0).floor() as u64
    } else {
        0
    };
    let (h, m, s) = (total / 3600, total / 60 % 60, total % 60);
    if h > 0 {
        format!("{h}:{m:02}:{s:02}")
    } else {
        format!("{m}:{s:02}")
    }
}

/// `12.3 s`, as the replay's status line writes times.
pub fn format_seconds(seconds: f64) -> String {
    let seconds = if seconds.is_finite() { seconds } else { 0.0 };
    format!("{seconds:.1} s")
}

/// `2025-03-01 14:05`, local time at `utc_offset_min` minutes east of UTC.
pub fn format_start(unix_us: i64, utc_offset_min: i32) -> String {
    let day = Day::of_unix_us(unix_us, utc_offset_min);
    let local_s = unix_us.div_euclid(1_000_000) + i64::from(utc_offset_min) * 60;
    let minute_of_day = local_s.rem_euclid(86_400) / 60;
    format!(
        "{:04}-{:02}-{:02} {:02}:{:02}",
        day.year,
        day.month,
        day.day,
        minute_of_day / 60,
        minute_of_day % 60
    )
}

/// The list's headline numbers for a session: `path 2.41 m · 0 frames dropped` (and the
/// number of devices when it is not one), or what is known while it records.
pub fn headline(session: &Session) -> String {
    let Some(summary) = session.summary else {
        return if session.is_open() {
            "recording…".to_owned()
        } else {
            "no summary".to_owned()
        };
    };
    let plural = |n: u64, one: &str, many: &str| {
        if n == 1 {
            format!("{n} {one}")
        } else {
            format!("{n} {many}")
        }
    };
    let path = if summary.path_length_m.is_finite() {
        format!("path {:.2} m", summary.path_length_m)
    } else {
        "path —".to_owned()
    };
    let mut parts = vec![path];
    // One instrument is the usual case; say how many only when it is not.
    if summary.devices != 1 {
        parts.push(plural(summary.devices, "device", "devices"));
    }
    parts.push(plural(
        summary.frames_dropped,
        "frame dropped",
        "frames dropped",
    ));
    if summary.gaps > 0 {
        parts.push(plural(summary.gaps, "gap", "gaps"));
    }
    parts.join(" · ")
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: i64 = 1_741_000_000_000_000; // 2025-03-03 11:06:40 UTC

    fn session(id: &str, trainee: &str, task: &str, start_us: i64, duration_s: f64) -> Session {
        Session {
            id: id.into(),
            started_at_us: start_us,
            ended_at_us: Some(start_us + (duration_s * 1e6) as i64),
            duration_s: Some(duration_s),
            trainee: trainee.into(),
            task: task.into(),
            ..Session::default()
        }
    }

    #[test]
    fn parses_the_contracts_session_json() {
        let json = r#"{"id":"0123456789abcdef0123456789abcdef","started_at_us":1741000000000000,
            "ended_at_us":1741000095000000,"duration_s":95.0,"trainee":"Ana","task":"peg_transfer",
            "notes":"first try","expert":false,"devices":[{"device_id":0}],"recovered":1,
            "summary":{"samples":95000,"devices":1,"frames_dropped":2,"gaps":1,"duration_s":95.0,
            "path_length_m":2.414},"raw_file":"x.ltraw"}"#;
        let s: Session = serde_json::from_str(json).unwrap();
        assert_eq!(s.trainee, "Ana");
        assert!(s.recovered);
        assert!(!s.expert);
        assert_eq!(s.notes.as_deref(), Some("first try"));
        assert_eq!(s.summary.unwrap().frames_dropped, 2);
        assert_eq!(s.duration_s(0), 95.0);
        assert_eq!(headline(&s), "path 2.41 m · 2 frames dropped · 1 gap");
        // A shared session has no notes; an open one has no end or summary.
        let open: Session = serde_json::from_str(
            r#"{"id":"a","started_at_us":1000000,"ended_at_us":null,"summary":null,"expert":true}"#,
        )
        .unwrap();
        assert!(open.is_open());
        assert!(open.expert);
        assert_eq!(open.notes, None);
        assert_eq!(open.duration_s(43_500_000), 42.5);
        assert_eq!(headline(&open), "recording…");
        assert_eq!(open.stop, None, "no reason while it records");
        // Why it stopped: a badge for what the lab did not ask for, its sentence as the title.
        let stopped: Session = serde_json::from_str(
            r#"{"id":"c","ended_at_us":5,"stop":{"kind":"disk_low","free_bytes":1,
                "min_free_bytes":2,"message":"stopped because the disk is nearly full"}}"#,
        )
        .unwrap();
        let stop = stopped.stop.unwrap();
        assert_eq!(stop.badge(), Some("stopped: disk full"));
        assert_eq!(stop.message, "stopped because the disk is nearly full");
        let badge = |kind: &str| {
            Stop {
                kind: kind.into(),
                message: String::new(),
            }
            .badge()
        };
        assert_eq!(badge("requested"), None);
        assert_eq!(badge("longest_session"), Some("stopped: time limit"));
        assert_eq!(badge("adopted"), Some("recovered"));
        assert_eq!(badge("from_a_newer_bridge"), Some("stopped"));
        let trash: Trash = serde_json::from_str(
            r#"{"keep_days":30,"sessions":[{"id":"d","trainee":"Ana","deleted_at_us":7,
                "purge_at_us":2592000000007,"stop":{"kind":"requested","message":"m"}}]}"#,
        )
        .unwrap();
        assert_eq!(trash.keep_days, 30.0);
        assert_eq!(trash.sessions[0].session.trainee, "Ana");
        assert_eq!(trash.sessions[0].session.deleted_at_us, Some(7));
        assert_eq!(trash.sessions[0].purge_at_us, 2_592_000_000_007);
        let odd: Session = serde_json::from_str(
            r#"{"id":"b","summary":{"samples":0,"devices":0,"frames_dropped":0,"gaps":0,
                "duration_s":null,"path_length_m":null}}"#,
        )
        .unwrap();
        assert_eq!(headline(&odd), "path — · 0 devices · 0 frames dropped");
        assert_eq!(open.trainee_label(), "no name");
    }

    #[test]
    fn the_new_session_body_is_the_contracts() {
        let body = NewSession {
            trainee: "Ana".into(),
            task: "suturing".into(),
            notes: String::new(),
            expert: true,
            devices: vec![
                device_setup(0, "grasper", "right", None),
                device_setup(1, "scissors", "left", Some(&DeviceSettings::default_for(1))),
            ],
        };
        let json: serde_json::Value = serde_json::to_value(&body).unwrap();
        assert_eq!(
            json,
            serde_json::json!({
                "trainee": "Ana", "task": "suturing", "notes": "", "expert": true,
                "devices": [
                    {"device_id": 0, "instrument": "grasper", "hand": "right"},
                    {"device_id": 1, "instrument": "scissors", "hand": "left", "mode": "instrument",
                     "geometry": {"shaft_axis": "x", "sensor_to_tip_m": 0.4, "port_m": [0.05, 0.0, 0.0]}},
                ]
            })
        );
    }

    #[test]
    fn errors_say_what_to_do() {
        assert_eq!(
            error_message(
                409,
                r#"{"error":"a session is already recording: stop it first"}"#
            ),
            "a session is already recording: stop it first"
        );
        assert!(error_message(503, "").contains("--data-dir"));
        assert!(error_message(401, "nope").contains("?token="));
        assert!(error_message(0, "").contains("laptrace serve"));
        assert_eq!(error_message(500, "{}"), "the bridge answered 500");
    }

    #[test]
    fn task_labels() {
        assert_eq!(task_label("peg_transfer"), "peg transfer");
        assert_eq!(task_label("pattern cut"), "pattern cut");
        assert_eq!(task_label(" knot_tying "), "knot tying");
    }

    #[test]
    fn shares_have_a_page_path_and_can_be_revoked() {
        let share: Share = serde_json::from_str(
            r#"{"id":3,"prefix":"abcdef","token":"abcdefg","url":"/s/abcdefg"}"#,
        )
        .unwrap();
        assert_eq!(share.path().as_deref(), Some("/s/abcdefg"));
        assert_eq!(share.key(), "3");
        let listed: Share = serde_json::from_str(r#"{"id":4,"prefix":"xyzuvw"}"#).unwrap();
        assert_eq!(listed.path(), None);
        assert_eq!(listed.hint(), "/s/xyzuvw…");
        let bare = Share {
            token: "xyz".into(),
            ..Share::default()
        };
        assert_eq!(bare.path().as_deref(), Some("/s/xyz"));
        assert_eq!(bare.key(), "xyz");
        let s = Session {
            shares: vec![
                share,
                Share {
                    revoked_at_us: Some(1),
                    ..bare
                },
            ],
            ..Session::default()
        };
        assert_eq!(s.live_shares().count(), 1);
    }

    #[test]
    fn days_and_times() {
        assert_eq!(
            Day::of_unix_us(0, 0),
            Day {
                year: 1970,
                month: 1,
                day: 1
            }
        );
        assert_eq!(
            Day::of_unix_us(T0, 0),
            Day {
                year: 2025,
                month: 3,
                day: 3
            }
        );
        assert_eq!(format_start(T0, 0), "2025-03-03 11:06");
        assert_eq!(format_start(T0, 60), "2025-03-03 12:06");
        assert_eq!(format_start(T0, -12 * 60), "2025-03-02 23:06");
        assert_eq!(format_start(951_782_400_000_000, 0), "2000-02-29 00:00");
        assert_eq!(Day::parse("2025-03-03"), Some(Day::of_unix_us(T0, 0)));
        assert_eq!(Day::parse(""), None);
        assert_eq!(Day::parse("2025-13-01"), None);
        assert_eq!(Day::parse("soon"), None);
    }

    #[test]
    fn durations_on_a_clock_and_in_seconds() {
        assert_eq!(format_clock(0.0), "0:00");
        assert_eq!(format_clock(42.9), "0:42");
        assert_eq!(format_clock(725.0), "12:05");
        assert_eq!(format_clock(3723.0), "1:02:03");
        assert_eq!(format_clock(f64::NAN), "0:00");
        assert_eq!(format_seconds(12.34), "12.3 s");
        assert_eq!(format_seconds(95.0), "95.0 s");
    }

    fn library() -> Vec<Session> {
        let day = 86_400_000_000;
        vec![
            session("a", "Ana", "peg_transfer", T0, 95.0),
            session("b", "bruno", "suturing", T0 + day, 300.0),
            session("c", "Anabel", "peg_transfer", T0 + 2 * day, 60.0),
            session("d", "Carla", "pattern_cut", T0 - day, 30.0),
        ]
    }

    fn ids(shown: &[&Session]) -> String {
        shown.iter().map(|s| s.id.as_str()).collect()
    }

    #[test]
    fn newest_first_by_default() {
        let lib = library();
        assert_eq!(ids(&ListFilter::default().apply(&lib, 0, 0)), "cbad");
    }

    #[test]
    fn filters_by_trainee_task_and_day() {
        let lib = library();
        let filter = ListFilter {
            trainee: " ANA ".into(),
            ..ListFilter::default()
        };
        assert_eq!(ids(&filter.apply(&lib, 0, 0)), "ca");
        let filter = ListFilter {
            task: Some("Peg Transfer".into()),
            sort: SortOrder::Oldest,
            ..ListFilter::default()
        };
        assert_eq!(ids(&filter.apply(&lib, 0, 0)), "ac");
        let filter = ListFilter {
            from: Day::parse("2025-03-03"),
            to: Day::parse("2025-03-04"),
            ..ListFilter::default()
        };
        assert_eq!(ids(&filter.apply(&lib, 0, 0)), "ba");
        // The same instant is another day further west.
        let filter = ListFilter {
            to: Day::parse("2025-03-02"),
            ..ListFilter::default()
        };
        assert_eq!(ids(&filter.apply(&lib, 0, 0)), "d");
        assert_eq!(ids(&filter.apply(&lib, -12 * 60, 0)), "ad");
    }

    #[test]
    fn sorts_by_duration_and_trainee() {
        let lib = library();
        let sorted = |sort| {
            ids(&ListFilter {
                sort,
                ..ListFilter::default()
            }
            .apply(&lib, 0, 0))
        };
        assert_eq!(sorted(SortOrder::Longest), "bacd");
        assert_eq!(sorted(SortOrder::Shortest), "dcab");
        assert_eq!(sorted(SortOrder::TraineeAz), "acbd");
        assert_eq!(sorted(SortOrder::TraineeZa), "dbca");
        assert_eq!(SortOrder::from_key("longest"), SortOrder::Longest);
        assert_eq!(SortOrder::from_key("bogus"), SortOrder::Newest);
    }

    #[test]
    fn a_session_recorded_in_instrument_mode_replays_in_it() {
        let settings = DeviceSettings::parse("instrument", "-y", "380", "-40, 10, 0").unwrap();
        let setup = device_setup(1, "grasper", "left", Some(&settings));
        assert_eq!(
            setup.validate(),
            Ok(()),
            "what the form passes, the bridge passes"
        );
        let json = serde_json::to_value(&setup).unwrap();
        assert_eq!(json["mode"], "instrument");
        assert_eq!(json["geometry"]["shaft_axis"], "-y");
        assert!((json["geometry"]["sensor_to_tip_m"].as_f64().unwrap() - 0.38).abs() < 1e-12);
        // As the bridge sends it back.
        let session: Session = serde_json::from_value(serde_json::json!({
            "id": "a",
            "devices": [
                json,
                {"device_id": 0, "mode": "free", "geometry": {"sensor_to_tip_m": 0.4}},
                {"device_id": 2, "instrument": "", "hand": ""},
                {"device_id": 3, "mode": "instrument", "geometry": {"sensor_to_tip_m": 9.0}},
            ],
        }))
        .unwrap();
        let back = recorded_settings(&session.devices[0]).unwrap();
        assert_eq!(back.shaft_axis, settings.shaft_axis);
        assert!((back.sensor_to_tip_mm - 380.0).abs() < 1e-9);
        assert!((back.port_mm[0] + 40.0).abs() < 1e-9 && (back.port_mm[1] - 10.0).abs() < 1e-9);
        let free = recorded_settings(&session.devices[1]).unwrap();
        assert_eq!(free.mode, ModeChoice::Free);
        assert_eq!(free.port_mm, DeviceSettings::default_for(0).port_mm);
        assert_eq!(recorded_settings(&session.devices[2]), None, "no mode");
        assert_eq!(recorded_settings(&session.devices[3]), None, "out of range");
        let remembered = DeviceSettings::parse("free", "z", "300", "0").unwrap();
        let book = session.settings_book(BTreeMap::from([("k".to_owned(), remembered)]));
        assert_eq!(book.by_device.keys().copied().collect::<Vec<_>>(), [0, 1]);
        assert_eq!(book.by_key["k"], remembered);
        // Older sessions list no devices.
        let old: Session = serde_json::from_str(r#"{"id":"b"}"#).unwrap();
        let book = old.settings_book(BTreeMap::new());
        assert!(book.by_device.is_empty());
        assert_eq!(book.resolve(0, None).mode, ModeChoice::Free);
    }
}
