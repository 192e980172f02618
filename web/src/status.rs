//! The status line: one sentence for people, the same facts as `data-*` attributes for tests
//! and scripts, so neither has to parse the other.

use crate::config::GraphicsBackend;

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

impl Default for StatusLine {
    fn default() -> Self {
        Self::new()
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
    fn legend_says_how_much_time_the_colours_span() {
        assert_eq!(path_legend_text(0.0), "path: old → new");
        assert_eq!(path_legend_text(41.6), "path: last 42 s, old → new");
        assert_eq!(path_legend_text(210.0), "path: last 3.5 min, old → new");
    }

    #[test]
    fn failure_names_the_reason() {
        assert_eq!(
            failure_text("no WebGPU adapter"),
            "LapTrace stopped: no WebGPU adapter. Reload the page to try again."
        );
    }
}
