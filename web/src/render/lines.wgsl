// Lines of the LapTrace view.
//
// WebGPU and WebGL2 only rasterise 1-pixel lines. The grid uses them (`vs_thin`); the axes,
// the path and the marker are drawn as screen-space quads (`vs_thick`, two triangles per
// segment, one instance per segment) so they stay legible on high-density screens.

struct Globals {
    clip_from_world: mat4x4<f32>,
    // Drawing-buffer size in physical pixels.
    viewport_px: vec2<f32>,
    // Half the width of thick lines, in physical pixels.
    half_width_px: f32,
    // 1.0 when the surface is sRGB-encoded (it encodes what we write, so we hand it linear
    // values); 0.0 when it stores our values as they are.
    decode_srgb: f32,
    // The grid fades out between these distances from the origin (m), so its edge and the
    // crowded lines near the horizon recede instead of ending in a hard square.
    grid_fade_m: vec2<f32>,
}

@group(0) @binding(0) var<uniform> globals: Globals;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
}

// Vertex colours are sRGB, as written in the app; the surface decides whether to decode.
fn surface_colour(srgba: vec4<f32>) -> vec4<f32> {
    let c = srgba.rgb;
    let linear = select(pow((c + 0.055) / 1.055, vec3<f32>(2.4)), c / 12.92, c <= vec3<f32>(0.04045));
    return vec4<f32>(select(c, linear, globals.decode_srgb > 0.5), srgba.a);
}

struct GridOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
    @location(1) plane_m: vec2<f32>,
}

@vertex
fn vs_thin(@location(0) position_m: vec3<f32>, @location(1) colour: vec4<f32>) -> GridOut {
    let clip = globals.clip_from_world * vec4<f32>(position_m, 1.0);
    return GridOut(clip, surface_colour(colour), position_m.xy);
}

@fragment
fn fs_grid(in: GridOut) -> @location(0) vec4<f32> {
    let fade = 1.0 - smoothstep(globals.grid_fade_m.x, globals.grid_fade_m.y, length(in.plane_m));
    return vec4<f32>(in.colour.rgb, in.colour.a * fade);
}

// `a` moved along the segment onto the near plane (clip z = 0) if it lies behind it, so a
// segment passing beside the eye does not flip across the screen.
fn clip_to_near(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    if a.z >= 0.0 {
        return a;
    }
    return mix(a, b, a.z / (a.z - b.z));
}

@vertex
fn vs_thick(
    @builtin(vertex_index) corner: u32,
    @location(0) start_m: vec3<f32>,
    @location(1) start_colour: vec4<f32>,
    @location(2) end_m: vec3<f32>,
    @location(3) end_colour: vec4<f32>,
) -> VertexOut {
    let a_full = globals.clip_from_world * vec4<f32>(start_m, 1.0);
    let b_full = globals.clip_from_world * vec4<f32>(end_m, 1.0);
    if a_full.z < 0.0 && b_full.z < 0.0 {
        // Wholly behind the eye: a point outside the clip volume, so nothing is drawn.
        return VertexOut(vec4<f32>(0.0, 0.0, -1.0, 1.0), start_colour);
    }
    let a = clip_to_near(a_full, b_full);
    let b = clip_to_near(b_full, a_full);

    // The quad's six corners: position along the segment (0 start, 1 end) and side.
    var along = array<f32, 6>(0.0, 0.0, 1.0, 0.0, 1.0, 1.0);
    var side = array<f32, 6>(-1.0, 1.0, -1.0, 1.0, 1.0, -1.0);
    let t = along[corner % 6u];

    let to_px = globals.viewport_px * 0.5;
    let delta_px = (b.xy / b.w - a.xy / a.w) * to_px;
    let length_px = length(delta_px);
    let direction = select(vec2<f32>(1.0, 0.0), delta_px / length_px, length_px > 1e-4);
    let normal = vec2<f32>(-direction.y, direction.x);
    // Square caps (half a width past each end) close the joints of a strip.
    let offset_px = globals.half_width_px * (normal * side[corner % 6u] + direction * (2.0 * t - 1.0));

    let p = mix(a, b, t);
    let clip = vec4<f32>(p.xy + offset_px / to_px * p.w, p.z, p.w);
    return VertexOut(clip, surface_colour(mix(start_colour, end_colour, t)));
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    return in.colour;
}
