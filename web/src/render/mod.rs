//! Draws the scene with wgpu: WebGPU where the browser has an adapter, WebGL2 otherwise.
//!
//! Three pipelines share one shader (`lines.wgsl`): 1-pixel lines for the grid, and
//! screen-space thick lines for the path (a strip: segment i joins vertices i and i+1) and
//! for the axes and markers (a list: vertex pairs). The grid and axes never change and are
//! uploaded once; the paths are uploaded when they change (a replay then only moves the
//! ranges it draws), the markers every frame.
//!
//! A frame has one or two [`View`]s: rectangles of the canvas, each with its own camera
//! matrix, path ranges and markers (the replay's side-by-side comparison draws the trainee on
//! the left and the expert on the right). Each view has its own uniform buffer, since the
//! thick lines are sized in that view's pixels.

use std::ops::Range;
use std::sync::Arc;

use glam::Mat4;
use thiserror::Error;
use web_sys::HtmlCanvasElement;

use crate::config::{BackendRequest, GraphicsBackend};
use crate::geometry::{write_vertex_bytes, LineVertex, BACKGROUND_SRGB, LINE_VERTEX_SIZE_BYTES};
pub use crate::viewport::{Viewport, MAX_VIEWS};

/// Size of the `Globals` uniform in `lines.wgsl`: a mat4x4, a vec2, two f32 and a vec2,
/// rounded up to the struct's 16-byte alignment.
const GLOBALS_SIZE_BYTES: u64 = 96;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth24Plus;
/// Multisampling smooths the 1-pixel grid lines; used where the formats allow it.
const PREFERRED_SAMPLE_COUNT: u32 = 4;

/// Why the GPU side could not start; each message says what the user can do.
#[derive(Debug, Error)]
pub enum RenderError {
    // wgpu's own messages list every backend it tried; they go to the console (the Debug
    // form), the page gets the short version.
    #[error("this browser cannot draw on the canvas with {wanted}; {advice}")]
    Surface {
        wanted: &'static str,
        advice: &'static str,
        source: wgpu::CreateSurfaceError,
    },
    #[error("no {wanted} graphics adapter in this browser; {advice}")]
    NoAdapter {
        wanted: &'static str,
        advice: &'static str,
        source: wgpu::RequestAdapterError,
    },
    #[error("the graphics adapter refused a device: {0}")]
    Device(#[from] wgpu::RequestDeviceError),
    #[error("the graphics adapter cannot present to this canvas")]
    SurfaceUnsupported,
    #[error("unexpected graphics backend {0:?} in a browser")]
    UnexpectedBackend(wgpu::Backend),
}

/// What never changes while the page is open.
#[derive(Debug)]
pub struct FixedScene<'a> {
    /// Line-list vertices of the ground grid.
    pub grid: &'a [LineVertex],
    /// Distances from the origin over which the grid fades out (m).
    pub grid_fade_m: [f32; 2],
    /// Segment pairs of the axes.
    pub axes: &'a [LineVertex],
}

/// One view of a frame: where on the canvas, through which camera, and what besides the
/// grid and axes (which every view draws).
#[derive(Debug)]
pub struct View<'a> {
    pub viewport: Viewport,
    pub clip_from_world: Mat4,
    /// Which parts of the uploaded path strips ([`Renderer::set_paths`]) to draw.
    pub path_ranges: &'a [Range<u32>],
    /// Segment pairs marking the current positions.
    pub markers: &'a [LineVertex],
}

/// What one frame draws.
#[derive(Debug)]
pub struct FrameInput<'a> {
    /// Thick-line width in physical pixels.
    pub line_width_px: f32,
    /// At most [`MAX_VIEWS`]; more are not drawn.
    pub views: &'a [View<'a>],
}

/// A view's uniform buffer.
#[derive(Debug)]
struct Globals {
    buffer: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// The GPU device, the canvas surface and everything drawn on it.
#[derive(Debug)]
pub struct Renderer {
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    backend: GraphicsBackend,
    max_size_px: u32,
    sample_count: u32,
    grid_fade_m: [f32; 2],
    targets: RenderTargets,
    /// One per view.
    globals: Vec<Globals>,
    thin_lines: wgpu::RenderPipeline,
    thick_strip: wgpu::RenderPipeline,
    thick_list: wgpu::RenderPipeline,
    grid: VertexBuffer,
    axes: VertexBuffer,
    paths: VertexBuffer,
    /// Every view's markers, back to back.
    markers: VertexBuffer,
    /// Reused for every upload.
    scratch_bytes: Vec<u8>,
    /// Reused for the markers of every frame.
    scratch_markers: Vec<LineVertex>,
}

impl Renderer {
    /// Opens a GPU device on `canvas`, sized `size_px` (physical pixels); `on_device_lost`
    /// reports the device going away later.
    pub async fn new(
        canvas: HtmlCanvasElement,
        request: BackendRequest,
        size_px: (u32, u32),
        fixed: &FixedScene<'_>,
        on_device_lost: fn(&str),
    ) -> Result<Self, RenderError> {
        let (instance, wanted, advice) = match request {
            BackendRequest::Auto => (
                wgpu::util::new_instance_with_webgpu_detection(instance_descriptor(
                    wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL,
                ))
                .await,
                "WebGPU or WebGL2",
                "enable hardware acceleration in the browser's settings",
            ),
            BackendRequest::Force(GraphicsBackend::WebGpu) => (
                wgpu::Instance::new(instance_descriptor(wgpu::Backends::BROWSER_WEBGPU)),
                "WebGPU",
                "use a browser with WebGPU or open the page without ?backend=webgpu",
            ),
            BackendRequest::Force(GraphicsBackend::WebGl2) => (
                wgpu::Instance::new(instance_descriptor(wgpu::Backends::GL)),
                "WebGL2",
                "enable hardware acceleration or WebGL in the browser's settings",
            ),
        };
        let surface = instance
            .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
            .map_err(|source| RenderError::Surface {
                wanted,
                advice,
                source,
            })?;
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                // WebGL cannot create an adapter without the surface it will draw to.
                compatible_surface: Some(&surface),
                ..Default::default()
            })
            .await
            .map_err(|source| RenderError::NoAdapter {
                wanted,
                advice,
                source,
            })?;
        let backend = match adapter.get_info().backend {
            wgpu::Backend::BrowserWebGpu => GraphicsBackend::WebGpu,
            wgpu::Backend::Gl => GraphicsBackend::WebGl2,
            other => return Err(RenderError::UnexpectedBackend(other)),
        };
        // WebGL2's limits are the floor; take the adapter's texture size so large, dense
        // screens get a full-resolution canvas.
        let required_limits =
            wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits());
        let max_size_px = required_limits.max_texture_dimension_2d;
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("laptrace"),
                required_limits,
                ..Default::default()
            })
            .await?;
        // A lost device (GPU reset, driver crash) never comes back by itself; say so rather
        // than show a frozen picture. `Destroyed` is our own teardown, not a failure.
        device.set_device_lost_callback(move |reason, message| {
            if matches!(reason, wgpu::DeviceLostReason::Unknown) {
                on_device_lost(&format!("the graphics device was lost ({message})"));
            }
        });
        device.on_uncaptured_error(Arc::new(|error| {
            web_sys::console::error_1(&format!("LapTrace GPU error: {error}").into());
        }));

        let (width, height) = clamp_size(size_px, max_size_px);
        let mut config = surface
            .get_default_config(&adapter, width, height)
            .ok_or(RenderError::SurfaceUnsupported)?;
        config.present_mode = wgpu::PresentMode::Fifo;
        surface.configure(&device, &config);

        let format_allows = |format| {
            adapter
                .get_texture_format_features(format)
                .flags
                .sample_count_supported(PREFERRED_SAMPLE_COUNT)
        };
        let sample_count = if format_allows(config.format) && format_allows(DEPTH_FORMAT) {
            PREFERRED_SAMPLE_COUNT
        } else {
            1
        };

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("lines.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("lines.wgsl").into()),
        });
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(GLOBALS_SIZE_BYTES),
                },
                count: None,
            }],
        });
        let globals = (0..MAX_VIEWS)
            .map(|_| {
                let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("globals"),
                    size: GLOBALS_SIZE_BYTES,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("globals"),
                    layout: &globals_layout,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buffer.as_entire_binding(),
                    }],
                });
                Globals { buffer, bind_group }
            })
            .collect();
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lines"),
            bind_group_layouts: &[Some(&globals_layout)],
            immediate_size: 0,
        });
        let pipelines = PipelineFactory {
            device: &device,
            layout: &layout,
            shader: &shader,
            format: config.format,
            sample_count,
        };

        let mut renderer = Self {
            thin_lines: pipelines.thin_lines(),
            thick_strip: pipelines.thick(ThickKind::Strip),
            thick_list: pipelines.thick(ThickKind::List),
            targets: RenderTargets::new(&device, &config, sample_count),
            grid: VertexBuffer::new(&device, "grid"),
            axes: VertexBuffer::new(&device, "axes"),
            paths: VertexBuffer::new(&device, "paths"),
            markers: VertexBuffer::new(&device, "markers"),
            scratch_bytes: Vec::new(),
            scratch_markers: Vec::new(),
            surface,
            device,
            queue,
            config,
            backend,
            max_size_px,
            sample_count,
            grid_fade_m: fixed.grid_fade_m,
            globals,
        };
        renderer.upload(Slot::Grid, fixed.grid);
        renderer.upload(Slot::Axes, fixed.axes);
        Ok(renderer)
    }

    pub fn backend(&self) -> GraphicsBackend {
        self.backend
    }

    /// Largest drawing-buffer side the device allows (physical pixels).
    pub fn max_size_px(&self) -> u32 {
        self.max_size_px
    }

    /// Follows a canvas resize; `size_px` is the new drawing-buffer size.
    pub fn resize(&mut self, size_px: (u32, u32)) {
        let (width, height) = clamp_size(size_px, self.max_size_px);
        if (width, height) == (self.config.width, self.config.height) {
            return;
        }
        self.config.width = width;
        self.config.height = height;
        self.reconfigure();
    }

    /// Replaces the path strips, back to back in `vertices`; each frame's views say which
    /// ranges of them to draw (a replay moves the split between the part before its cursor
    /// and the part after it every frame, without re-uploading).
    pub fn set_paths(&mut self, vertices: &[LineVertex]) {
        self.upload(Slot::Paths, vertices);
    }

    /// Draws one frame. Returns false when the surface had no texture to give (the frame is
    /// skipped and the next one tries again).
    pub fn render(&mut self, frame: &FrameInput<'_>) -> bool {
        // A suboptimal texture is still drawn; the surface is reconfigured once it has been
        // presented, since configuring while holding one of its textures is not allowed.
        let (surface_texture, suboptimal) = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(texture) => (texture, false),
            wgpu::CurrentSurfaceTexture::Suboptimal(texture) => (texture, true),
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.reconfigure();
                return false;
            }
            wgpu::CurrentSurfaceTexture::Timeout
            | wgpu::CurrentSurfaceTexture::Occluded
            | wgpu::CurrentSurfaceTexture::Validation => return false,
        };
        let views = &frame.views[..frame.views.len().min(MAX_VIEWS)];
        // Every view's markers in one upload; `marker_ranges[k]` is view k's part.
        let mut markers = std::mem::take(&mut self.scratch_markers);
        markers.clear();
        let marker_ranges: Vec<Range<u32>> = views
            .iter()
            .map(|view| {
                let start = markers.len() as u32;
                markers.extend_from_slice(view.markers);
                start..markers.len() as u32
            })
            .collect();
        self.upload(Slot::Markers, &markers);
        self.scratch_markers = markers;
        for (k, view) in views.iter().enumerate() {
            self.write_globals(k, view, frame.line_width_px);
        }
        let uploaded_paths = self.paths.vertex_count;

        let surface_view = surface_texture
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        let (colour_view, resolve_target) = match &self.targets.multisampled {
            Some(msaa) => (msaa, Some(&surface_view)),
            None => (&surface_view, None),
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: colour_view,
                    depth_slice: None,
                    resolve_target,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(self.clear_colour()),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.targets.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            for ((view, globals), markers) in views.iter().zip(&self.globals).zip(&marker_ranges) {
                let v = view.viewport;
                pass.set_viewport(
                    v.x_px as f32,
                    v.y_px as f32,
                    v.width_px as f32,
                    v.height_px as f32,
                    0.0,
                    1.0,
                );
                pass.set_scissor_rect(v.x_px, v.y_px, v.width_px, v.height_px);
                pass.set_bind_group(0, &globals.bind_group, &[]);

                pass.set_pipeline(&self.thin_lines);
                pass.set_vertex_buffer(0, self.grid.buffer.slice(..));
                pass.draw(0..self.grid.vertex_count, 0..1);

                pass.set_pipeline(&self.thick_list);
                let axes = 0..self.axes.vertex_count;
                for (lines, range) in [(&self.axes, axes), (&self.markers, markers.clone())] {
                    if range.len() >= 2 {
                        let (start, end) = byte_range(&range);
                        pass.set_vertex_buffer(0, lines.buffer.slice(start..end));
                        pass.draw(0..6, 0..range.len() as u32 / 2);
                    }
                }

                pass.set_pipeline(&self.thick_strip);
                for range in view.path_ranges {
                    let range = range.start.min(uploaded_paths)..range.end.min(uploaded_paths);
                    if range.len() < 2 {
                        continue;
                    }
                    // Instance i reads vertex i from slot 0 and vertex i + 1 from slot 1.
                    // Offsets rather than a first-instance, which WebGL2 lacks.
                    let (start, end) = byte_range(&range);
                    pass.set_vertex_buffer(0, self.paths.buffer.slice(start..end));
                    pass.set_vertex_buffer(
                        1,
                        self.paths.buffer.slice(start + LINE_VERTEX_SIZE_BYTES..end),
                    );
                    pass.draw(0..6, 0..range.len() as u32 - 1);
                }
            }
            // WebGL keeps the scissor rectangle as state, and the next frame's clear (of
            // colour and depth) would only reach the last view's part: leave it whole.
            pass.set_scissor_rect(0, 0, self.config.width, self.config.height);
        }
        self.queue.submit([encoder.finish()]);
        self.queue.present(surface_texture);
        if suboptimal {
            self.reconfigure();
        }
        true
    }

    fn reconfigure(&mut self) {
        self.surface.configure(&self.device, &self.config);
        self.targets = RenderTargets::new(&self.device, &self.config, self.sample_count);
    }

    /// The background in the surface's encoding, so both backends show the same colour.
    fn clear_colour(&self) -> wgpu::Color {
        let channel = |c: f32| {
            let c = f64::from(c);
            if self.config.format.is_srgb() {
                if c <= 0.04045 {
                    c / 12.92
                } else {
                    ((c + 0.055) / 1.055).powf(2.4)
                }
            } else {
                c
            }
        };
        let [r, g, b] = BACKGROUND_SRGB;
        wgpu::Color {
            r: channel(r),
            g: channel(g),
            b: channel(b),
            a: 1.0,
        }
    }

    /// View `index`'s uniforms: its camera, and its size for the thick lines' pixel widths.
    fn write_globals(&mut self, index: usize, view: &View<'_>, line_width_px: f32) {
        let bytes = &mut self.scratch_bytes;
        bytes.clear();
        let decode_srgb = if self.config.format.is_srgb() {
            1.0
        } else {
            0.0
        };
        let values = view.clip_from_world.to_cols_array().into_iter().chain([
            view.viewport.width_px as f32,
            view.viewport.height_px as f32,
            line_width_px * 0.5,
            decode_srgb,
            self.grid_fade_m[0],
            self.grid_fade_m[1],
            0.0,
            0.0,
        ]);
        for value in values {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
        self.queue
            .write_buffer(&self.globals[index].buffer, 0, bytes);
    }

    fn upload(&mut self, slot: Slot, vertices: &[LineVertex]) {
        write_vertex_bytes(vertices, &mut self.scratch_bytes);
        let target = match slot {
            Slot::Grid => &mut self.grid,
            Slot::Axes => &mut self.axes,
            Slot::Paths => &mut self.paths,
            Slot::Markers => &mut self.markers,
        };
        target.write(
            &self.device,
            &self.queue,
            &self.scratch_bytes,
            vertices.len(),
        );
    }
}

/// Byte offsets of a range of line vertices in their buffer.
fn byte_range(vertices: &Range<u32>) -> (u64, u64) {
    (
        u64::from(vertices.start) * LINE_VERTEX_SIZE_BYTES,
        u64::from(vertices.end) * LINE_VERTEX_SIZE_BYTES,
    )
}

fn instance_descriptor(backends: wgpu::Backends) -> wgpu::InstanceDescriptor {
    wgpu::InstanceDescriptor {
        backends,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    }
}

/// A surface must be non-empty and within the device's texture limit.
fn clamp_size((width, height): (u32, u32), max_px: u32) -> (u32, u32) {
    (width.clamp(1, max_px), height.clamp(1, max_px))
}

#[derive(Clone, Copy, Debug)]
enum Slot {
    Grid,
    Axes,
    Paths,
    Markers,
}

/// A vertex buffer that grows (to the next power of two) when its contents outgrow it.
#[derive(Debug)]
struct VertexBuffer {
    label: &'static str,
    buffer: wgpu::Buffer,
    vertex_count: u32,
}

impl VertexBuffer {
    fn new(device: &wgpu::Device, label: &'static str) -> Self {
        Self {
            label,
            buffer: Self::allocate(device, label, 64 * LINE_VERTEX_SIZE_BYTES),
            vertex_count: 0,
        }
    }

    fn allocate(device: &wgpu::Device, label: &'static str, size: u64) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn write(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        bytes: &[u8],
        vertex_count: usize,
    ) {
        let needed = bytes.len() as u64;
        if needed > self.buffer.size() {
            self.buffer = Self::allocate(device, self.label, needed.next_power_of_two());
        }
        if !bytes.is_empty() {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
        self.vertex_count = vertex_count as u32;
    }
}

/// Depth buffer, and the multisampled colour buffer when multisampling is on.
#[derive(Debug)]
struct RenderTargets {
    depth: wgpu::TextureView,
    multisampled: Option<wgpu::TextureView>,
}

impl RenderTargets {
    fn new(device: &wgpu::Device, config: &wgpu::SurfaceConfiguration, sample_count: u32) -> Self {
        let texture = |label, format| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width: config.width,
                        height: config.height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        };
        Self {
            depth: texture("depth", DEPTH_FORMAT),
            multisampled: (sample_count > 1)
                .then(|| texture("colour (multisampled)", config.format)),
        }
    }
}

/// One segment per instance: thick lines expand each segment into a quad in the shader.
fn per_segment(
    array_stride: u64,
    attributes: &[wgpu::VertexAttribute],
) -> Option<wgpu::VertexBufferLayout<'_>> {
    Some(wgpu::VertexBufferLayout {
        array_stride,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes,
    })
}

#[derive(Clone, Copy, Debug)]
enum ThickKind {
    /// Consecutive vertices form segments (a path).
    Strip,
    /// Vertex pairs form segments (axes, markers).
    List,
}

/// What every pipeline shares.
struct PipelineFactory<'a> {
    device: &'a wgpu::Device,
    layout: &'a wgpu::PipelineLayout,
    shader: &'a wgpu::ShaderModule,
    format: wgpu::TextureFormat,
    sample_count: u32,
}

impl PipelineFactory<'_> {
    fn thin_lines(&self) -> wgpu::RenderPipeline {
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4];
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: LINE_VERTEX_SIZE_BYTES,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })];
        // The grid is translucent and drawn first; it does not write depth, so crossing
        // lines blend evenly and never hide the path.
        self.build(
            "thin lines",
            ("vs_thin", "fs_grid"),
            &buffers,
            wgpu::PrimitiveTopology::LineList,
            false,
        )
    }

    fn thick(&self, kind: ThickKind) -> wgpu::RenderPipeline {
        let start = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4];
        let end = wgpu::vertex_attr_array![2 => Float32x3, 3 => Float32x4];
        let pair = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x4, 2 => Float32x3, 3 => Float32x4
        ];
        match kind {
            ThickKind::Strip => self.build(
                "thick strip",
                ("vs_thick", "fs_main"),
                &[
                    per_segment(LINE_VERTEX_SIZE_BYTES, &start[..]),
                    per_segment(LINE_VERTEX_SIZE_BYTES, &end[..]),
                ],
                wgpu::PrimitiveTopology::TriangleList,
                true,
            ),
            ThickKind::List => self.build(
                "thick list",
                ("vs_thick", "fs_main"),
                &[per_segment(2 * LINE_VERTEX_SIZE_BYTES, &pair[..])],
                wgpu::PrimitiveTopology::TriangleList,
                true,
            ),
        }
    }

    fn build(
        &self,
        label: &str,
        (vertex_entry, fragment_entry): (&str, &str),
        buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
        topology: wgpu::PrimitiveTopology,
        depth_write: bool,
    ) -> wgpu::RenderPipeline {
        self.device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(self.layout),
                vertex: wgpu::VertexState {
                    module: self.shader,
                    entry_point: Some(vertex_entry),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    // Quads face either way depending on the segment's direction.
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(depth_write),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: self.sample_count,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: self.shader,
                    entry_point: Some(fragment_entry),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: self.format,
                        blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
    }
}
