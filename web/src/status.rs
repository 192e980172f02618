//! The status line: one sentence for people, the same facts as `data-*` attributes for tests
//! and scripts, so neither has to parse the other.

use crate::config::GraphicsBackend;
use crate::sessions::format_seconds;

/// What a status element shows: the sentence and the `data-*` attributes.
pub trait StatusContent {
    fn text(&self) -> String;
    fn attribute_list(&self) -> Vec<(&'static str, String)>;
}

/// State of the WebSocket link to the bridge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// First attempt in progress.
    Connecting,
    Connected,
    /// The link closed (or never opened); a retry is scheduled.
    Reconnecting,
    /// The page was asked not to connect (`?connect=0`).
    Off,
}

/// Everything the status line shows.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StatusLine {
    pub link: Link,
    /// Samples received over the last second.
    pub samples_per_s: u64,
    /// Frames lost since the page opened (sequence gaps, CRC errors), all devices.
    pub frames_dropped: u64,
    /// `None` until the GPU device is up.
    pub backend: Option<GraphicsBackend>,
}

impl StatusLine {
    pub fn new() -> Self {
        Self {
            link: Link::Connecting,
            samples_per_s: 0,
            frames_dropped: 0,
            backend: None,
        }
    }

    /// E.g. `connected · 1000 samples/s · 0 frames dropped · WebGPU`.
    pub fn text(&self) -> String {
        let link = match self.link {
            Link::Connecting => "connecting",
            Link::Connected => "connected",
            Link::Reconnecting => "disconnected, reconnecting",
            Link::Off => "not connecting (connect=0)",
        };
        let frames = if self.frames_dropped == 1 {
            "frame"
        } else {
            "frames"
        };
        let backend = self
            .backend
            .map_or("starting graphics", GraphicsBackend::label);
        format!(
            "{link} · {} samples/s · {} {frames} dropped · {backend}",
            self.samples_per_s, self.frames_dropped
        )
    }

    /// `(attribute, value)` pairs for the status element.
    pub fn attributes(&self) -> [(&'static str, String); 4] {
        [
            ("data-connected", (self.link == Link::Connected).to_string()),
            ("data-sps", self.samples_per_s.to_string()),
            ("data-dropped", self.frames_dropped.to_string()),
            (
                "data-backend",
                self.backend.map_or("", GraphicsBackend::key).to_owned(),
            ),
        ]
    }
}

impl StatusContent for StatusLine {
    fn text(&self) -> String {
        StatusLine::text(self)
    }

    fn attribute_list(&self) -> Vec<(&'static str, String)> {
        self.attributes().into()
    }
}

impl Default for StatusLine {
    fn default() -> Self {
        Self::new()
    }
}

/// Where a replay is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ReplayState {
    /// Fetching the session and its recording.
    Loading,
    /// Running the tracker over the recording; percent done.
    Tracking(u8),
    Ready,
    /// The API said 404: a revoked share link, a deleted session, a mistyped link.
    NotFound,
    /// Anything else; the sentence says what went wrong.
    Failed(String),
}

impl ReplayState {
    /// Stable name for `data-state`.
    pub fn key(&self) -> &'static str {
        match self {
            Self::Loading => "loading",
            Self::Tracking(_) => "tracking",
            Self::Ready => "ready",
            Self::NotFound => "not-found",
            Self::Failed(_) => "failed",
        }
    }
}

/// What a 404 replay link says, on the status line and in the page.
pub const NOT_FOUND_TEXT: &str = "this link was revoked or never existed";

/// The status line of a replay.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayStatus {
    pub state: ReplayState,
    /// Empty until the session's details arrive.
    pub trainee: String,
    /// The task as shown (a label, not a key).
    pub task: String,
    pub t_s: f64,
    pub duration_s: f64,
    pub playing: bool,
    pub speed: f64,
    pub backend: Option<GraphicsBackend>,
}

impl ReplayStatus {
    pub fn new() -> Self {
        Self {
            state: ReplayState::Loading,
            trainee: String::new(),
            task: String::new(),
            t_s: 0.0,
            duration_s: 0.0,
            playing: false,
            speed: 1.0,
            backend: None,
        }
    }

    fn who(&self) -> String {
        if self.trainee.is_empty() && self.task.is_empty() {
            "replay".to_owned()
        } else {
            format!("replay · {} · {}", self.trainee, self.task)
        }
    }
}

impl Default for ReplayStatus {
    fn default() -> Self {
        Self::new()
    }
}

impl StatusContent for ReplayStatus {
    /// E.g. `replay · Ana · peg transfer · t = 12.3 s / 95.0 s`.
    fn text(&self) -> String {
        match &self.state {
            ReplayState::Loading => format!("{} · loading the recording…", self.who()),
            ReplayState::Tracking(percent) => format!("{} · tracking {percent} %", self.who()),
            ReplayState::Ready => format!(
                "{} · t = {} / {}",
                self.who(),
                format_seconds(self.t_s),
                format_seconds(self.duration_s)
            ),
            ReplayState::NotFound => NOT_FOUND_TEXT.to_owned(),
            ReplayState::Failed(reason) => format!("{} · could not load: {reason}", self.who()),
        }
    }

    fn attribute_list(&self) -> Vec<(&'static str, String)> {
        vec![
            ("data-mode", "replay".to_owned()),
            ("data-state", self.state.key().to_owned()),
            ("data-connected", "false".to_owned()),
            ("data-t", format!("{:.3}", self.t_s)),
            ("data-duration", format!("{:.3}", self.duration_s)),
            ("data-playing", self.playing.to_string()),
            ("data-speed", self.speed.to_string()),
            (
                "data-backend",
                self.backend.map_or("", GraphicsBackend::key).to_owned(),
            ),
        ]
    }
}

/// What the status line says when the app cannot run at all (no GPU adapter, a panic), so the
/// page never just stays blank.
pub fn failure_text(reason: &str) -> String {
    format!("LapTrace stopped: {reason}. Reload the page to try again.")
}

/// Caption of the path's colour legend, e.g. `path: last 42 s, old → new`.
pub fn path_legend_text(span_s: f64) -> String {
    if span_s < 0.5 {
        "path: old → new".to_owned()
    } else if span_s < 120.0 {
        format!("path: last {span_s:.0} s, old → new")
    } else {
        format!("path: last {:.1} min, old → new", span_s / 60.0)
    }
}

/// Caption of the colour legend in a replay, e.g. `path: start → end (1.6 min), dim after
/// the cursor`.
pub fn replay_legend_text(duration_s: f64) -> String {
    let length = if duration_s < 120.0 {
        format!("{duration_s:.0} s")
    } else {
        format!("{:.1} min", duration_s / 60.0)
    };
    format!("path: start → end ({length}), dim after the cursor")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connected_line_reads_like_the_spec() {
        let status = StatusLine {
            link: Link::Connected,
            samples_per_s: 1000,
            frames_dropped: 0,
            backend: Some(GraphicsBackend::WebGpu),
        };
        assert_eq!(
            status.text(),
            "connected · 1000 samples/s · 0 frames dropped · WebGPU"
        );
        assert_eq!(
            status.attributes(),
            [
                ("data-connected", "true".to_owned()),
                ("data-sps", "1000".to_owned()),
                ("data-dropped", "0".to_owned()),
                ("data-backend", "webgpu".to_owned()),
            ]
        );
    }

    #[test]
    fn reconnecting_line_says_so_and_is_not_connected() {
        let status = StatusLine {
            link: Link::Reconnecting,
            samples_per_s: 0,
            frames_dropped: 1,
            backend: Some(GraphicsBackend::WebGl2),
        };
        assert_eq!(
            status.text(),
            "disconnected, reconnecting · 0 samples/s · 1 frame dropped · WebGL2"
        );
        assert_eq!(status.attributes()[0].1, "false");
        assert_eq!(status.attributes()[3].1, "webgl2");
    }

    #[test]
    fn off_when_asked_not_to_connect() {
        let status = StatusLine {
            link: Link::Off,
            ..StatusLine::new()
        };
        assert!(status.text().starts_with("not connecting (connect=0) · "));
        assert_eq!(status.attributes()[0].1, "false");
    }

    #[test]
    fn before_graphics_start() {
        let status = StatusLine::new();
        assert_eq!(
            status.text(),
            "connecting · 0 samples/s · 0 frames dropped · starting graphics"
        );
        assert_eq!(status.attributes()[3].1, "");
    }

    #[test]
    fn replay_line_reads_like_the_spec() {
        let mut status = ReplayStatus {
            trainee: "Ana".into(),
            task: "peg transfer".into(),
            t_s: 12.34,
            duration_s: 95.0,
            backend: Some(GraphicsBackend::WebGl2),
            ..ReplayStatus::new()
        };
        assert_eq!(
            status.text(),
            "replay · Ana · peg transfer · loading the recording…"
        );
        status.state = ReplayState::Tracking(42);
        assert_eq!(status.text(), "replay · Ana · peg transfer · tracking 42 %");
        status.state = ReplayState::Ready;
        assert_eq!(
            status.text(),
            "replay · Ana · peg transfer · t = 12.3 s / 95.0 s"
        );
        let attributes = status.attribute_list();
        assert!(attributes.contains(&("data-state", "ready".into())));
        assert!(attributes.contains(&("data-t", "12.340".into())));
        assert!(attributes.contains(&("data-backend", "webgl2".into())));
        status.state = ReplayState::NotFound;
        assert_eq!(status.text(), "this link was revoked or never existed");
        status.state = ReplayState::Failed("the bridge answered 500".into());
        assert!(status
            .text()
            .ends_with("could not load: the bridge answered 500"));
        assert_eq!(
            ReplayStatus::new().text(),
            "replay · loading the recording…"
        );
    }

    #[test]
    fn legend_says_how_much_time_the_colours_span() {
        assert_eq!(path_legend_text(0.0), "path: old → new");
        assert_eq!(path_legend_text(41.6), "path: last 42 s, old → new");
        assert_eq!(path_legend_text(210.0), "path: last 3.5 min, old → new");
    }

    #[test]
    fn replay_legend_gives_the_length() {
        assert_eq!(
            replay_legend_text(95.0),
            "path: start → end (95 s), dim after the cursor"
        );
        assert_eq!(
            replay_legend_text(600.0),
            "path: start → end (10.0 min), dim after the cursor"
        );
    }

    #[test]
    fn failure_names_the_reason() {
        assert_eq!(
            failure_text("no WebGPU adapter"),
            "LapTrace stopped: no WebGPU adapter. Reload the page to try again."
        );
    }
}
