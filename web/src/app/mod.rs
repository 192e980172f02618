//! The running app: the page, the bridge's WebSocket or a recording, the tracker and the
//! renderer, wired together.
//!
//! Live (`/`): bytes from the socket go through a [`StreamTracker`] into one
//! [`PathBuffer`] per device; every animation frame draws the paths and refreshes the status
//! line. Replay (`/?session=<id>`, `/s/<token>`): the whole recording is fetched and tracked
//! once (`replay_view`), and every frame moves the time cursor along it.

mod api;
mod comparison;
mod dom;
mod input;
mod instruments;
mod panel;
mod replay_view;
mod socket;

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::ops::Range;
use std::rc::Rc;

use glam::{DVec3, Vec2, Vec3};
use laptrace_core::stream::{InstrumentFix, StreamTracker, TrackingMode};
use thiserror::Error;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use web_sys::{HtmlCanvasElement, HtmlElement, Window};

use self::dom::{SceneLabels, StatusView, TextView};
use self::instruments::{CardContent, InstrumentsView};
use self::replay_view::ReplayView;
use self::socket::LinkEvent;
use crate::camera::OrbitCamera;
use crate::compare::CompareMode;
use crate::config::{
    autoframe_from_query, connect_from_query, websocket_url, BackendRequest, ConfigError,
};
use crate::geometry::{
    axes_segments, device_path_strip, marker_segments, scene_labels, GridSpec, LineVertex,
};
use crate::instrument::{
    css_ramp, instrument_segments, legend_stripes, tip_is_known, DeviceModes, DeviceSettings,
    MarkerSizes, ModeChoice, Readout, SettingsBook, ShaftAt, HEADING_NOTE,
};
use crate::pane::Pane;
use crate::path::{strip_ranges, PathBuffer};
use crate::rate::RateMeter;
use crate::render::{FixedScene, FrameInput, RenderError, Renderer, View, Viewport, MAX_VIEWS};
use crate::route::{live_page_url, route, Route};
use crate::status::{path_legend_text, Link, StatusLine};

/// Length of the drawn X/Y/Z axes: half a major grid square, so the axis names sit clear
/// of the first cm figure.
const AXIS_LENGTH_M: f32 = 0.05;
/// Thick lines (path, axes, marker) in CSS pixels; scaled by the device pixel ratio.
const LINE_WIDTH_CSS_PX: f32 = 2.5;
/// Marker half-size as a fraction of the camera distance: the same size on screen at any
/// zoom.
const MARKER_SIZE_PER_DISTANCE: f32 = 0.015;
/// Radius of a port's ring, as a fraction of the camera distance.
const PORT_SIZE_PER_DISTANCE: f32 = 0.02;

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
    // The lab token leaves the address bar before anything else reads the URL, and is
    // exchanged for the session cookie before the first request that may need it.
    if let Some(token) = api::take_token_from_url() {
        api::sign_in(&token).await;
    }
    let location = window.location();
    let search = location.search()?;
    let request = BackendRequest::from_query(&search)?;
    let page_route = route(&location.pathname()?, &search);

    let grid = GridSpec::default();
    dom::element_by_id(&document, "scale")?.set_text_content(Some(&grid.caption()));
    // Two stripes: device 0's ramp over device 1's, each dark (old) to bright (new).
    dom::element_by_id(&document, "legend-bar")?
        .unchecked_into::<HtmlElement>()
        .style()
        .set_property("background", &legend_stripes(&[css_ramp(0), css_ramp(1)]))?;
    dom::element_by_id(&document, "heading-note")?.set_text_content(Some(HEADING_NOTE));
    let mut status_view = StatusView::new(dom::element_by_id(&document, "status")?);
    let mut mode = match &page_route {
        Route::Live => Mode::Live(Box::new(Live::new(instruments::remembered_book()))),
        // The recording starts downloading (and is tracked) while the GPU starts.
        Route::Replay(source) => Mode::Replay(Box::new(ReplayView::new(
            &document,
            canvas.clone().into(),
            Some(replay_view::start_loading(source.clone())),
            source.read_only(),
            crate::config::query_value(&search, "compare")
                .and_then(CompareMode::from_key)
                .unwrap_or(CompareMode::Off),
        )?)),
        Route::BadLink => Mode::Replay(Box::new(ReplayView::new(
            &document,
            canvas.clone().into(),
            None,
            true,
            CompareMode::Off,
        )?)),
    };
    mode.show_status(&mut status_view);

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
    mode.set_backend(renderer.backend());
    mode.show_status(&mut status_view);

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
        mode,
        status_view,
        legend: TextView::new(dom::element_by_id(&document, "legend-text")?),
        labels,
        instruments: InstrumentsView::new(&document, matches!(page_route, Route::Live))?,
        frames_rendered: 0,
        last_frame_ms: None,
        path_vertices: Vec::new(),
        panes: Default::default(),
    }));
    document.set_title(dom::TITLE_RUNNING);

    match page_route {
        Route::Live => {
            panel::attach(&document, &search, true, {
                let app = Rc::clone(&app);
                move || {
                    app.try_borrow()
                        .map(|a| a.live_devices())
                        .unwrap_or_default()
                }
            })?;
            if connect_from_query(&search) {
                let url = websocket_url(&location.protocol()?, &location.host()?);
                socket::connect(url, {
                    let app = Rc::clone(&app);
                    move |event| app.borrow_mut().on_link(event)
                });
            } else if let Mode::Live(live) = &mut app.borrow_mut().mode {
                live.status.link = Link::Off;
            }
        }
        Route::Replay(source) => {
            dom::element_by_id(&document, "controls-hint")?.set_text_content(Some(
                "space play/pause · ←/→ 0.1 s · shift+←/→ one frame · c expert comparison · \
                 drag to rotate · wheel to zoom · double-click to reset",
            ));
            if source.read_only() {
                dom::set_shown(&dom::element_by_id(&document, "readonly-tag")?, true);
                // A share link is all its holder gets: the title leads nowhere else.
                dom::element_by_id(&document, "home")?.remove_attribute("href")?;
            } else {
                let live_link = dom::element_by_id(&document, "live-link")?;
                live_link.set_attribute("href", &live_page_url(&search))?;
                dom::set_shown(&live_link, true);
                panel::attach(&document, &search, false, Vec::new)?;
            }
            replay_view::attach_controls(&app, &document)?;
        }
        Route::BadLink => {
            dom::element_by_id(&document, "home")?.remove_attribute("href")?;
        }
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
    mode: Mode,
    status_view: StatusView,
    legend: TextView,
    labels: SceneLabels,
    instruments: InstrumentsView,
    frames_rendered: u64,
    last_frame_ms: Option<f64>,
    // Reused every frame (a replay keeps its uploaded vertices here).
    path_vertices: Vec<LineVertex>,
    /// What each view draws; the live view and most replays use the first alone.
    panes: [Pane; MAX_VIEWS],
}

/// What the page shows: the live stream or a recording.
enum Mode {
    Live(Box<Live>),
    Replay(Box<ReplayView>),
}

impl Mode {
    fn show_status(&self, view: &mut StatusView) {
        match self {
            Self::Live(live) => view.show(&live.status),
            Self::Replay(replay) => view.show(&replay.status),
        }
    }

    fn set_backend(&mut self, backend: crate::config::GraphicsBackend) {
        match self {
            Self::Live(live) => live.status.backend = Some(backend),
            Self::Replay(replay) => replay.status.backend = Some(backend),
        }
    }
}

/// The live view's state.
struct Live {
    /// A fresh tracker per connection: after a reconnect the stream may be a new one (a
    /// restarted bridge or device starts its sequence numbers and clock again), the bytes of
    /// a frame cut by the close must not be glued to the next stream, and frames missed
    /// while disconnected were not lost (the bridge records them).
    tracker: StreamTracker,
    /// Which settings each device is tracked with (and when to set its mode).
    modes: DeviceModes,
    /// Settings set on this page and remembered in this browser.
    book: SettingsBook,
    /// Frames dropped on earlier connections, so the status shows the page's total.
    dropped_before: u64,
    /// The drawn path of each device, scene frame: the tip in instrument mode.
    paths: BTreeMap<u8, PathBuffer>,
    /// The newest instrument-mode pose of each device.
    fixes: BTreeMap<u8, LatestFix>,
    paths_changed: bool,
    paths_bounds_m: Option<(Vec3, Vec3)>,
    path_span_s: f64,
    rate: RateMeter,
    /// `tracker.stats().samples` already counted by `rate`.
    samples_counted: u64,
    status: StatusLine,
}

/// An instrument's newest pose, scene frame.
#[derive(Clone, Copy, Debug)]
struct LatestFix {
    fix: InstrumentFix,
    tip_m: Vec3,
    /// The IMU: the shaft's outer end.
    sensor_m: Vec3,
}

impl Live {
    fn new(book: SettingsBook) -> Self {
        Self {
            tracker: StreamTracker::new(),
            modes: DeviceModes::new(),
            book,
            dropped_before: 0,
            paths: BTreeMap::new(),
            fixes: BTreeMap::new(),
            paths_changed: false,
            paths_bounds_m: None,
            path_span_s: 0.0,
            rate: RateMeter::default(),
            samples_counted: 0,
            status: StatusLine::new(),
        }
    }
}

impl App {
    /// Devices streaming in the live view now, with their settings (for a new session's
    /// setup).
    fn live_devices(&self) -> Vec<(u8, DeviceSettings)> {
        match &self.mode {
            Mode::Live(live) => live.modes.devices().collect(),
            Mode::Replay(_) => Vec::new(),
        }
    }

    fn on_link(&mut self, event: LinkEvent<'_>) {
        let Mode::Live(live) = &mut self.mode else {
            return;
        };
        match event {
            LinkEvent::Opened => {
                live.start_stream();
                live.status.link = Link::Connected;
            }
            LinkEvent::Closed => live.status.link = Link::Reconnecting,
            LinkEvent::Bytes(bytes) => {
                let now_ms = self.window.performance().map_or(0.0, |p| p.now());
                live.ingest(bytes, now_ms);
            }
        }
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
        let view_count = match &self.mode {
            Mode::Live(_) => 1,
            Mode::Replay(view) => view.view_count(),
        };
        let viewports = Viewport::side_by_side((width_px, height_px), view_count);
        // Every view looks through the one camera, so they turn and zoom together.
        let aspect = viewports[0].aspect();
        let distance_m = self.camera.borrow().distance_m;
        let sizes = MarkerSizes {
            marker_m: distance_m * MARKER_SIZE_PER_DISTANCE,
            port_m: distance_m * PORT_SIZE_PER_DISTANCE,
        };

        for pane in &mut self.panes {
            pane.markers.clear();
        }
        let (bounds_m, legend) = match &mut self.mode {
            Mode::Live(live) => {
                for (device_id, settings) in self.instruments.take_submitted() {
                    live.apply(device_id, settings);
                }
                if live.paths_changed {
                    live.rebuild_paths(
                        &mut self.renderer,
                        &mut self.path_vertices,
                        &mut self.panes[0].ranges,
                    );
                }
                live.draw_instruments(sizes, &mut self.panes[0].markers);
                self.instruments.show(&live.cards());
                live.status.samples_per_s = live.rate.per_second(now_ms);
                (live.paths_bounds_m, path_legend_text(live.path_span_s))
            }
            Mode::Replay(view) => {
                if view.take_inbox(&mut self.path_vertices) {
                    self.renderer.set_paths(&self.path_vertices);
                    // A long step lands the auto-framing on the whole path at once.
                    self.camera
                        .borrow_mut()
                        .follow(view.bounds_m(), aspect, 60.0);
                }
                view.frame(f64::from(dt_s), &self.path_vertices, sizes, &mut self.panes);
                self.instruments.show(&view.cards());
                view.sync_controls();
                (view.bounds_m(), view.legend_text())
            }
        };

        let clip_from_world = {
            let mut camera = self.camera.borrow_mut();
            camera.follow(bounds_m, aspect, dt_s);
            camera.clip_from_world(aspect)
        };

        let views: Vec<View<'_>> = viewports
            .iter()
            .zip(&self.panes)
            .map(|(&viewport, pane)| View {
                viewport,
                clip_from_world,
                path_ranges: &pane.ranges,
                markers: &pane.markers,
            })
            .collect();
        let pixel_ratio = self.window.device_pixel_ratio() as f32;
        let drawn = self.renderer.render(&FrameInput {
            line_width_px: LINE_WIDTH_CSS_PX * pixel_ratio,
            views: &views,
        });
        if drawn {
            self.frames_rendered += 1;
            let _ = self
                .canvas
                .set_attribute("data-frames-rendered", &self.frames_rendered.to_string());
            if let Mode::Replay(view) = &mut self.mode {
                view.drawn();
            }
        }

        // The labels name the first view's axes and grid.
        let size_css_px = Vec2::new(
            self.canvas.client_width() as f32 / view_count as f32,
            self.canvas.client_height() as f32,
        );
        self.labels.place(clip_from_world, size_css_px);
        self.mode.show_status(&mut self.status_view);
        self.legend.show(legend);
    }
}

impl Live {
    /// Starts tracking a new stream. Its poses are in a new world frame (heading and origin
    /// restart), so the old paths are cleared rather than joined to the new ones.
    fn start_stream(&mut self) {
        self.dropped_before += self.tracker.stats().frames_dropped;
        self.tracker = StreamTracker::new();
        self.modes = DeviceModes::new();
        self.samples_counted = 0;
        self.paths.clear();
        self.fixes.clear();
        self.paths_changed = true;
    }

    /// Sets `device_id`'s mode now (its track restarts: it looks for a rest again) and
    /// remembers the settings in this browser under the device's identity.
    fn apply(&mut self, device_id: u8, settings: DeviceSettings) {
        let (mode, key) = self.modes.change(device_id, settings, &mut self.book);
        self.set_mode(device_id, mode);
        if let Some(key) = key {
            instruments::remember(&key, &settings);
        }
    }

    fn set_mode(&mut self, device_id: u8, mode: TrackingMode) {
        if self.tracker.set_mode(device_id, mode).is_err() {
            // Settings this device's sample rate cannot take: free rather than nothing.
            let _ = self.tracker.set_mode(device_id, TrackingMode::Free);
        }
        self.paths.remove(&device_id);
        self.fixes.remove(&device_id);
        self.paths_changed = true;
    }

    /// Ports, shafts and tip markers (instrument mode) or the IMU's marker (free mode).
    fn draw_instruments(&self, sizes: MarkerSizes, out: &mut Vec<LineVertex>) {
        for (device_id, settings) in self.modes.devices() {
            match settings.mode {
                ModeChoice::Instrument => {
                    let shaft =
                        self.fixes
                            .get(&device_id)
                            .filter(|f| f.fix.tracking)
                            .map(|latest| ShaftAt {
                                outer_m: latest.sensor_m,
                                tip_m: latest.tip_m,
                                tip_known: tip_is_known(&latest.fix),
                            });
                    instrument_segments(device_id, settings.port_m(), shaft, sizes, out);
                }
                ModeChoice::Free => {
                    if let Some(latest) = self.paths.get(&device_id).and_then(PathBuffer::latest) {
                        marker_segments(latest.position_m.as_vec3(), sizes.marker_m, out);
                    }
                }
            }
        }
    }

    /// Each device's card: settings, depth, calibration.
    fn cards(&self) -> Vec<(u8, CardContent)> {
        self.modes
            .devices()
            .map(|(device_id, settings)| {
                let fix = self.fixes.get(&device_id).map(|f| f.fix);
                let readout = Readout::of(
                    device_id,
                    settings.mode,
                    fix.as_ref(),
                    // While it converges, the filter's uncertainty now (the poses lag).
                    self.tracker
                        .estimates(device_id)
                        .map(|e| e.sensor_to_pivot_sigma_m),
                );
                (device_id, CardContent { settings, readout })
            })
            .collect()
    }

    fn ingest(&mut self, bytes: &[u8], now_ms: f64) {
        // Modes first, so a device's first sample is tracked in its own.
        for (device_id, mode) in self.modes.before_push(bytes, &self.book) {
            self.set_mode(device_id, mode);
        }
        let Self {
            tracker,
            modes,
            paths,
            fixes,
            ..
        } = self;
        let mut any_pose = false;
        tracker.push_bytes(bytes, |pose| {
            let id = pose.device_id;
            let settings = modes
                .settings(id)
                .unwrap_or_else(|| DeviceSettings::default_for(id));
            match pose.instrument {
                Some(fix) => {
                    let tip_m = settings.to_scene(fix.tip_m);
                    if tip_is_known(&fix) {
                        paths.entry(id).or_default().push(pose.t_s, tip_m);
                    } else if let Some(path) = paths.get_mut(&id) {
                        // Out of the port: the path breaks rather than join the exit to
                        // the reinsertion.
                        path.interrupt();
                    }
                    fixes.insert(
                        id,
                        LatestFix {
                            fix,
                            tip_m: tip_m.as_vec3(),
                            sensor_m: settings.to_scene(pose.position_m).as_vec3(),
                        },
                    );
                }
                None => paths
                    .entry(id)
                    .or_default()
                    .push(pose.t_s, settings.to_scene(pose.position_m)),
            }
            any_pose = true;
        });
        self.paths_changed |= any_pose;

        let stats = self.tracker.stats();
        self.rate
            .record(now_ms, stats.samples.saturating_sub(self.samples_counted));
        self.samples_counted = stats.samples;
        self.status.frames_dropped = self.dropped_before + stats.frames_dropped;
    }

    /// Re-lays all paths into one vertex list, coloured on one time scale, and re-frames.
    fn rebuild_paths(
        &mut self,
        renderer: &mut Renderer,
        vertices: &mut Vec<LineVertex>,
        ranges: &mut Vec<Range<u32>>,
    ) {
        let t_range_s = self
            .paths
            .values()
            .filter_map(|path| Some((path.points().next()?.t_s, path.latest()?.t_s)))
            .reduce(|(a0, a1), (b0, b1)| (a0.min(b0), a1.max(b1)))
            .unwrap_or((0.0, 0.0));
        vertices.clear();
        ranges.clear();
        for (&device_id, path) in &self.paths {
            let start = vertices.len();
            device_path_strip(device_id, path.points(), t_range_s, vertices);
            // A strip per stretch in the port: none across a withdrawal.
            ranges.extend(
                strip_ranges(vertices.len() - start, path.strip_starts())
                    .into_iter()
                    .map(|r| (start + r.start) as u32..(start + r.end) as u32),
            );
        }
        renderer.set_paths(vertices);

        // The paths and the ports, so both instruments stay in view.
        let ports = self
            .modes
            .devices()
            .filter(|(_, s)| s.mode == ModeChoice::Instrument)
            .map(|(_, s)| {
                let port = s.to_scene(DVec3::ZERO);
                (port, port)
            });
        self.paths_bounds_m = self
            .paths
            .values()
            .filter_map(PathBuffer::bounds_m)
            .chain(ports)
            .map(|(lo, hi)| (lo.as_vec3(), hi.as_vec3()))
            .reduce(|(a_lo, a_hi), (b_lo, b_hi)| (a_lo.min(b_lo), a_hi.max(b_hi)));
        self.path_span_s = t_range_s.1 - t_range_s.0;
        self.paths_changed = false;
    }
}
