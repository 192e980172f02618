//! The running app: the page, the bridge's WebSocket, the tracker and the renderer, wired
//! together. Bytes from the socket go through a [`StreamTracker`] into one [`PathBuffer`]
//! per device; every animation frame draws the paths and refreshes the status line.

mod dom;
mod input;
mod socket;

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::ops::Range;
use std::rc::Rc;

use glam::{Vec2, Vec3};
use laptrace_core::stream::StreamTracker;
use thiserror::Error;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{HtmlCanvasElement, HtmlElement, Window};

use self::dom::{SceneLabels, StatusView, TextView};
use self::socket::LinkEvent;
use crate::camera::OrbitCamera;
use crate::colormap::css_gradient;
use crate::config::{
    autoframe_from_query, connect_from_query, websocket_url, BackendRequest, ConfigError,
};
use crate::geometry::{
    axes_segments, marker_segments, path_strip, scene_labels, GridSpec, LineVertex,
    PATH_COLOUR_RANGE,
};
use crate::path::PathBuffer;
use crate::rate::RateMeter;
use crate::render::{FixedScene, FrameInput, RenderError, Renderer};
use crate::status::{path_legend_text, Link, StatusLine};

/// Length of the drawn X/Y/Z axes: half a major grid square, so the axis names sit clear
/// of the first cm figure.
const AXIS_LENGTH_M: f32 = 0.05;
/// Thick lines (path, axes, marker) in CSS pixels; scaled by the device pixel ratio.
const LINE_WIDTH_CSS_PX: f32 = 2.5;
/// Marker half-size as a fraction of the camera distance: the same size on screen at any
/// zoom.
const MARKER_SIZE_PER_DISTANCE: f32 = 0.015;

/// Entry point, run by the module's `init()`.
#[wasm_bindgen(start)]
pub fn start() {
    // A panic would otherwise leave a silent, frozen page: say so in the status line.
    std::panic::set_hook(Box::new(|info| {
        let message = info.to_string();
        web_sys::console::error_1(&format!("LapTrace panicked: {message}").into());
        dom::show_failure(&format!("internal error ({message})"));
    }));
    wasm_bindgen_futures::spawn_local(async {
        if let Err(error) = run().await {
            web_sys::console::error_1(
                &format!("LapTrace could not start: {error} ({error:?})").into(),
            );
            dom::show_failure(&error.to_string());
        }
    });
}

/// Why the app could not start.
#[derive(Debug, Error)]
enum StartError {
    #[error("{0}")]
    Page(String),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Render(#[from] RenderError),
}

impl From<JsValue> for StartError {
    fn from(error: JsValue) -> Self {
        Self::Page(dom::js_error_text(&error))
    }
}

async fn run() -> Result<(), StartError> {
    let window = web_sys::window()
        .ok_or_else(|| StartError::Page("not running in a browser window".into()))?;
    let document =
        dom::document().ok_or_else(|| StartError::Page("the window has no document".into()))?;
    let canvas: HtmlCanvasElement = dom::element_by_id(&document, "view")?
        .dyn_into()
        .map_err(|_| StartError::Page("the element id=\"view\" is not a <canvas>".into()))?;
    let location = window.location();
    let search = location.search()?;
    let request = BackendRequest::from_query(&search)?;

    let grid = GridSpec::default();
    dom::element_by_id(&document, "scale")?.set_text_content(Some(&grid.caption()));
    dom::element_by_id(&document, "legend-bar")?
        .unchecked_into::<HtmlElement>()
        .style()
        .set_property("background", &css_gradient(PATH_COLOUR_RANGE))?;
    let mut status_view = StatusView::new(dom::element_by_id(&document, "status")?);
    let mut status = StatusLine::new();
    status_view.show(&status);

    let size_px = drawing_size_px(&window, &canvas, u32::MAX);
    canvas.set_width(size_px.0);
    canvas.set_height(size_px.1);
    let renderer = Renderer::new(
        canvas.clone(),
        request,
        size_px,
        &FixedScene {
            grid: &grid.line_list(),
            // Faded towards the corners only: the cm figures along X stay on visible lines.
            grid_fade_m: [grid.half_extent_m * 0.8, grid.half_extent_m * 1.35],
            axes: &axes_segments(AXIS_LENGTH_M),
        },
        dom::show_failure,
    )
    .await?;
    status.backend = Some(renderer.backend());
    status_view.show(&status);

    let labels = SceneLabels::new(
        &document,
        &dom::element_by_id(&document, "labels")?,
        &scene_labels(&grid, AXIS_LENGTH_M),
    )?;
    let camera = Rc::new(RefCell::new(OrbitCamera {
        auto_frame: autoframe_from_query(&search),
        ..OrbitCamera::default()
    }));
    input::attach(&canvas, Rc::clone(&camera))?;

    let app = Rc::new(RefCell::new(App {
        window: window.clone(),
        canvas,
        renderer,
        camera,
        tracker: StreamTracker::new(),
        dropped_before: 0,
        paths: BTreeMap::new(),
        paths_changed: false,
        paths_bounds_m: None,
        path_span_s: 0.0,
        rate: RateMeter::default(),
        samples_counted: 0,
        status,
        status_view,
        legend: TextView::new(dom::element_by_id(&document, "legend-text")?),
        labels,
        frames_rendered: 0,
        last_frame_ms: None,
        path_vertices: Vec::new(),
        path_ranges: Vec::new(),
        marker_vertices: Vec::new(),
    }));
    document.set_title(dom::TITLE_RUNNING);

    if connect_from_query(&search) {
        let url = websocket_url(&location.protocol()?, &location.host()?);
        socket::connect(url, {
            let app = Rc::clone(&app);
            move |event| app.borrow_mut().on_link(event)
        });
    } else {
        app.borrow_mut().status.link = Link::Off;
    }
    animate(app, &window)?;
    Ok(())
}

/// Calls [`App::frame`] on every animation frame, for the life of the page.
fn animate(app: Rc<RefCell<App>>, window: &Window) -> Result<(), JsValue> {
    type Tick = Closure<dyn FnMut(f64)>;
    let tick: Rc<RefCell<Option<Tick>>> = Rc::new(RefCell::new(None));
    let next_tick = Rc::clone(&tick);
    let window_for_tick = window.clone();
    *tick.borrow_mut() = Some(Closure::new(move |now_ms: f64| {
        app.borrow_mut().frame(now_ms);
        if let Some(next) = next_tick.borrow().as_ref() {
            let _ = window_for_tick.request_animation_frame(next.as_ref().unchecked_ref());
        }
    }));
    if let Some(first) = tick.borrow().as_ref() {
        window.request_animation_frame(first.as_ref().unchecked_ref())?;
    }
    Ok(())
}

/// The canvas's drawing-buffer size for its CSS size and the device pixel ratio, so lines
/// are sharp on dense screens, within `max_px` per side.
fn drawing_size_px(window: &Window, canvas: &HtmlCanvasElement, max_px: u32) -> (u32, u32) {
    let ratio = window.device_pixel_ratio();
    let side = |css_px: i32| ((f64::from(css_px) * ratio).round() as u32).clamp(1, max_px);
    (side(canvas.client_width()), side(canvas.client_height()))
}

struct App {
    window: Window,
    canvas: HtmlCanvasElement,
    renderer: Renderer,
    camera: Rc<RefCell<OrbitCamera>>,
    /// A fresh tracker per connection: after a reconnect the stream may be a new one (a
    /// restarted bridge or device starts its sequence numbers and clock again), the bytes of
    /// a frame cut by the close must not be glued to the next stream, and frames missed
    /// while disconnected were not lost (the bridge records them).
    tracker: StreamTracker,
    /// Frames dropped on earlier connections, so the status shows the page's total.
    dropped_before: u64,
    paths: BTreeMap<u8, PathBuffer>,
    paths_changed: bool,
    paths_bounds_m: Option<(Vec3, Vec3)>,
    path_span_s: f64,
    rate: RateMeter,
    /// `tracker.stats().samples` already counted by `rate`.
    samples_counted: u64,
    status: StatusLine,
    status_view: StatusView,
    legend: TextView,
    labels: SceneLabels,
    frames_rendered: u64,
    last_frame_ms: Option<f64>,
    // Reused every frame.
    path_vertices: Vec<LineVertex>,
    path_ranges: Vec<Range<u32>>,
    marker_vertices: Vec<LineVertex>,
}

impl App {
    fn on_link(&mut self, event: LinkEvent<'_>) {
        match event {
            LinkEvent::Opened => {
                self.start_stream();
                self.status.link = Link::Connected;
            }
            LinkEvent::Closed => self.status.link = Link::Reconnecting,
            LinkEvent::Bytes(bytes) => self.ingest(bytes),
        }
    }

    /// Starts tracking a new stream. Its poses are in a new world frame (heading and origin
    /// restart), so the old paths are cleared rather than joined to the new ones.
    fn start_stream(&mut self) {
        self.dropped_before += self.tracker.stats().frames_dropped;
        self.tracker = StreamTracker::new();
        self.samples_counted = 0;
        self.paths.clear();
        self.paths_changed = true;
    }

    fn ingest(&mut self, bytes: &[u8]) {
        let paths = &mut self.paths;
        let mut any_pose = false;
        self.tracker.push_bytes(bytes, |pose| {
            paths
                .entry(pose.device_id)
                .or_default()
                .push(pose.t_s, pose.position_m);
            any_pose = true;
        });
        self.paths_changed |= any_pose;

        let stats = self.tracker.stats();
        let now_ms = self.window.performance().map_or(0.0, |p| p.now());
        self.rate
            .record(now_ms, stats.samples.saturating_sub(self.samples_counted));
        self.samples_counted = stats.samples;
        self.status.frames_dropped = self.dropped_before + stats.frames_dropped;
    }

    fn frame(&mut self, now_ms: f64) {
        let dt_s = self
            .last_frame_ms
            .map_or(0.0, |last_ms| ((now_ms - last_ms) / 1000.0) as f32);
        self.last_frame_ms = Some(now_ms);

        let (width_px, height_px) =
            drawing_size_px(&self.window, &self.canvas, self.renderer.max_size_px());
        if (width_px, height_px) != (self.canvas.width(), self.canvas.height()) {
            self.canvas.set_width(width_px);
            self.canvas.set_height(height_px);
            self.renderer.resize((width_px, height_px));
        }
        if self.paths_changed {
            self.rebuild_paths();
        }

        let aspect = width_px as f32 / height_px as f32;
        let (clip_from_world, marker_size_m) = {
            let mut camera = self.camera.borrow_mut();
            camera.follow(self.paths_bounds_m, aspect, dt_s);
            (
                camera.clip_from_world(aspect),
                camera.distance_m * MARKER_SIZE_PER_DISTANCE,
            )
        };
        self.marker_vertices.clear();
        for latest in self.paths.values().filter_map(PathBuffer::latest) {
            marker_segments(
                latest.position_m.as_vec3(),
                marker_size_m,
                &mut self.marker_vertices,
            );
        }

        let pixel_ratio = self.window.device_pixel_ratio() as f32;
        let drawn = self.renderer.render(&FrameInput {
            clip_from_world,
            line_width_px: LINE_WIDTH_CSS_PX * pixel_ratio,
            markers: &self.marker_vertices,
        });
        if drawn {
            self.frames_rendered += 1;
            let _ = self
                .canvas
                .set_attribute("data-frames-rendered", &self.frames_rendered.to_string());
        }

        let size_css_px = Vec2::new(
            self.canvas.client_width() as f32,
            self.canvas.client_height() as f32,
        );
        self.labels.place(clip_from_world, size_css_px);
        self.status.samples_per_s = self.rate.per_second(now_ms);
        self.status_view.show(&self.status);
        self.legend.show(path_legend_text(self.path_span_s));
    }

    /// Re-lays all paths into one vertex list, coloured on one time scale, and re-frames.
    fn rebuild_paths(&mut self) {
        let t_range_s = self
            .paths
            .values()
            .filter_map(|path| Some((path.points().next()?.t_s, path.latest()?.t_s)))
            .reduce(|(a0, a1), (b0, b1)| (a0.min(b0), a1.max(b1)))
            .unwrap_or((0.0, 0.0));
        self.path_vertices.clear();
        self.path_ranges.clear();
        for path in self.paths.values() {
            let start = self.path_vertices.len() as u32;
            path_strip(path.points(), t_range_s, &mut self.path_vertices);
            self.path_ranges
                .push(start..self.path_vertices.len() as u32);
        }
        self.renderer
            .set_paths(&self.path_vertices, &self.path_ranges);

        self.paths_bounds_m = self
            .paths
            .values()
            .filter_map(PathBuffer::bounds_m)
            .map(|(lo, hi)| (lo.as_vec3(), hi.as_vec3()))
            .reduce(|(a_lo, a_hi), (b_lo, b_hi)| (a_lo.min(b_lo), a_hi.max(b_hi)));
        self.path_span_s = t_range_s.1 - t_range_s.0;
        self.paths_changed = false;
    }
}
