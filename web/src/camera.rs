//! Orbit camera around a target point: drag to rotate, wheel to zoom, reset to a default view
//! that frames the path by itself until the user zooms.
//!
//! World frame: right-handed, Z up, metres. The camera never rolls, so "up" on screen is
//! always towards +Z, which keeps the bench-top plane readable.

use glam::camera::rh::{proj::directx, view};
use glam::{Mat4, Vec2, Vec3};

/// Vertical field of view: moderate, so depth is readable without strong distortion.
pub const VERTICAL_FOV_RAD: f32 = 45.0 * std::f32::consts::PI / 180.0;
/// Rotation per CSS pixel of drag.
const RAD_PER_DRAG_PX: f32 = 0.008;
/// Zoom factor exponent per CSS pixel of wheel travel (one notch is ~100 px: ~16 %).
const ZOOM_PER_WHEEL_PX: f32 = 0.0015;
/// Elevation stays short of straight up/down so the view's up vector stays defined.
const MAX_PITCH_RAD: f32 = 85.0 * std::f32::consts::PI / 180.0;
const MIN_DISTANCE_M: f32 = 0.02;
const MAX_DISTANCE_M: f32 = 50.0;
/// Auto-framing never zooms in closer than a sphere of this radius around the target, so an
/// instrument at rest still shows the grid around it.
const MIN_FRAME_RADIUS_M: f32 = 0.15;
/// Time constant of auto-framing: quick enough to follow, slow enough not to jitter.
const FRAME_TIME_CONSTANT_S: f32 = 0.4;

const DEFAULT_YAW_RAD: f32 = -60.0 * std::f32::consts::PI / 180.0;
const DEFAULT_PITCH_RAD: f32 = 30.0 * std::f32::consts::PI / 180.0;

/// Camera on a sphere around `target_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    pub target_m: Vec3,
    pub distance_m: f32,
    /// Azimuth of the eye around +Z, from +X.
    pub yaw_rad: f32,
    /// Elevation of the eye above the XY plane.
    pub pitch_rad: f32,
    /// Whether target and distance follow the path (off once the user zooms).
    pub auto_frame: bool,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target_m: Vec3::ZERO,
            distance_m: framing_distance_m(MIN_FRAME_RADIUS_M, 1.0),
            yaw_rad: DEFAULT_YAW_RAD,
            pitch_rad: DEFAULT_PITCH_RAD,
            auto_frame: true,
        }
    }
}

impl OrbitCamera {
    /// Back to the default view, auto-framing on (double-click).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Drag by `(dx, dy)` CSS pixels: right turns the scene with the pointer, down looks
    /// more from above.
    pub fn rotate_by_drag_px(&mut self, dx: f32, dy: f32) {
        self.yaw_rad = (self.yaw_rad - dx * RAD_PER_DRAG_PX).rem_euclid(std::f32::consts::TAU);
        self.pitch_rad =
            (self.pitch_rad + dy * RAD_PER_DRAG_PX).clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD);
    }

    /// Wheel by `delta_px` CSS pixels (positive: away from the user, zoom out). The user has
    /// chosen a view, so auto-framing stops.
    pub fn zoom_by_wheel_px(&mut self, delta_px: f32) {
        self.distance_m = (self.distance_m * (delta_px * ZOOM_PER_WHEEL_PX).exp())
            .clamp(MIN_DISTANCE_M, MAX_DISTANCE_M);
        self.auto_frame = false;
    }

    /// Moves target and distance towards framing `bounds_m` (the path's box; `None` frames
    /// the origin), smoothed over `dt_s`.
    pub fn follow(&mut self, bounds_m: Option<(Vec3, Vec3)>, aspect: f32, dt_s: f32) {
        if !self.auto_frame {
            return;
        }
        let (centre_m, radius_m) = bounds_m.map_or((Vec3::ZERO, 0.0), |(lo, hi)| {
            ((lo + hi) * 0.5, (hi - lo).length() * 0.5)
        });
        let goal_distance_m = framing_distance_m(radius_m.max(MIN_FRAME_RADIUS_M), aspect);
        let blend = 1.0 - (-dt_s.max(0.0) / FRAME_TIME_CONSTANT_S).exp();
        self.target_m = self.target_m.lerp(centre_m, blend);
        self.distance_m += (goal_distance_m - self.distance_m) * blend;
    }

    /// Eye position in the world frame.
    pub fn eye_m(&self) -> Vec3 {
        let (sin_yaw, cos_yaw) = self.yaw_rad.sin_cos();
        let (sin_pitch, cos_pitch) = self.pitch_rad.sin_cos();
        self.target_m
            + self.distance_m * Vec3::new(cos_pitch * cos_yaw, cos_pitch * sin_yaw, sin_pitch)
    }

    pub fn view_from_world(&self) -> Mat4 {
        view::look_at_mat4(self.eye_m(), self.target_m, Vec3::Z)
    }

    /// Projection with depth in 0..1 (WebGPU's convention, which wgpu also uses on WebGL).
    /// Near and far scale with the distance so depth precision follows the zoom.
    pub fn clip_from_view(&self, aspect: f32) -> Mat4 {
        let near_m = self.distance_m * 0.01;
        let far_m = self.distance_m * 20.0 + 2.0;
        directx::perspective(VERTICAL_FOV_RAD, aspect.max(1e-3), near_m, far_m)
    }

    pub fn clip_from_world(&self, aspect: f32) -> Mat4 {
        self.clip_from_view(aspect) * self.view_from_world()
    }
}

/// Distance at which a sphere of `radius_m` fills the view with a small margin, whichever
/// of the vertical or horizontal field of view is narrower.
fn framing_distance_m(radius_m: f32, aspect: f32) -> f32 {
    let half_vertical = VERTICAL_FOV_RAD * 0.5;
    let half_horizontal = (half_vertical.tan() * aspect.max(1e-3)).atan();
    let half_fov = half_vertical.min(half_horizontal);
    (1.15 * radius_m / half_fov.sin()).clamp(MIN_DISTANCE_M, MAX_DISTANCE_M)
}

/// Where `point_m` lands on a canvas of `size_css_px`, in CSS pixels from the top-left, or
/// `None` if it is behind the camera, outside the depth range or outside the view (a label
/// there would float over the next view or the page). Used to pin DOM labels (axis names,
/// the cm scale) to the scene.
pub fn project_to_css_px(clip_from_world: Mat4, point_m: Vec3, size_css_px: Vec2) -> Option<Vec2> {
    let clip = clip_from_world * point_m.extend(1.0);
    if clip.w <= 0.0 {
        return None;
    }
    let ndc = clip.truncate() / clip.w;
    if !(0.0..=1.0).contains(&ndc.z) || ndc.x.abs() > 1.0 || ndc.y.abs() > 1.0 {
        return None;
    }
    Some(Vec2::new(
        (ndc.x + 1.0) * 0.5 * size_css_px.x,
        (1.0 - ndc.y) * 0.5 * size_css_px.y,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIZE: Vec2 = Vec2::new(1000.0, 700.0);

    fn close(a: Vec2, b: Vec2) -> bool {
        (a - b).length() < 1e-2
    }

    #[test]
    fn target_projects_to_the_centre() {
        let camera = OrbitCamera {
            target_m: Vec3::new(0.1, 0.2, 0.3),
            ..OrbitCamera::default()
        };
        let clip_from_world = camera.clip_from_world(SIZE.x / SIZE.y);
        let px = project_to_css_px(clip_from_world, camera.target_m, SIZE).unwrap();
        assert!(close(px, SIZE * 0.5), "{px}");
    }

    #[test]
    fn z_is_up_on_screen_and_x_to_the_right_by_default() {
        let camera = OrbitCamera::default();
        let m = camera.clip_from_world(SIZE.x / SIZE.y);
        let origin = project_to_css_px(m, Vec3::ZERO, SIZE).unwrap();
        let up = project_to_css_px(m, Vec3::Z * 0.05, SIZE).unwrap();
        let x = project_to_css_px(m, Vec3::X * 0.05, SIZE).unwrap();
        assert!(up.y < origin.y - 10.0, "+Z should point up the screen");
        assert!((up.x - origin.x).abs() < 1e-3, "no roll");
        assert!(x.x > origin.x + 10.0, "+X should point right");
    }

    #[test]
    fn points_behind_the_eye_do_not_project() {
        let camera = OrbitCamera::default();
        let behind = camera.eye_m() + (camera.eye_m() - camera.target_m);
        let m = camera.clip_from_world(1.0);
        assert_eq!(project_to_css_px(m, behind, SIZE), None);
    }

    #[test]
    fn points_beside_the_view_do_not_project() {
        // A side-by-side view's labels must not float over its neighbour.
        let camera = OrbitCamera::default();
        let forward = (camera.target_m - camera.eye_m()).normalize();
        let right = forward.cross(Vec3::Z).normalize();
        // As far to the right as the target is ahead: 45° off the axis.
        let side = camera.target_m + right * camera.distance_m;
        let narrow = camera.clip_from_world(0.5);
        assert_eq!(project_to_css_px(narrow, side, SIZE), None);
        assert!(project_to_css_px(narrow, camera.target_m, SIZE).is_some());
        let wide = camera.clip_from_world(4.0);
        let px = project_to_css_px(wide, side, SIZE).unwrap();
        assert!(px.x > SIZE.x * 0.5 && px.x < SIZE.x, "{px}");
    }

    #[test]
    fn depth_is_zero_to_one_from_near_to_far() {
        let camera = OrbitCamera::default();
        let m = camera.clip_from_world(1.0);
        let clip = m * camera.target_m.extend(1.0);
        let depth = clip.z / clip.w;
        assert!(depth > 0.0 && depth < 1.0, "{depth}");
    }

    #[test]
    fn drag_rotates_and_clamps_elevation() {
        let mut camera = OrbitCamera::default();
        let before = camera.eye_m();
        camera.rotate_by_drag_px(50.0, 0.0);
        assert!(
            (camera.eye_m().z - before.z).abs() < 1e-6,
            "horizontal drag keeps height"
        );
        assert!((camera.eye_m().distance(camera.target_m) - camera.distance_m).abs() < 1e-5);
        camera.rotate_by_drag_px(0.0, 10_000.0);
        assert_eq!(camera.pitch_rad, MAX_PITCH_RAD);
        camera.rotate_by_drag_px(0.0, -20_000.0);
        assert_eq!(camera.pitch_rad, -MAX_PITCH_RAD);
        assert!(camera.clip_from_world(1.0).is_finite());
        assert!(camera.auto_frame, "rotating keeps auto-framing");
    }

    #[test]
    fn wheel_zooms_within_limits_and_stops_auto_framing() {
        let mut camera = OrbitCamera::default();
        let d0 = camera.distance_m;
        camera.zoom_by_wheel_px(100.0);
        assert!(camera.distance_m > d0);
        assert!(!camera.auto_frame);
        camera.zoom_by_wheel_px(-1.0e6);
        assert_eq!(camera.distance_m, MIN_DISTANCE_M);
        camera.zoom_by_wheel_px(1.0e6);
        assert_eq!(camera.distance_m, MAX_DISTANCE_M);
        camera.reset();
        assert_eq!(camera, OrbitCamera::default());
    }

    #[test]
    fn follow_converges_on_the_path_and_fits_it() {
        let mut camera = OrbitCamera::default();
        let bounds = (Vec3::new(0.5, 0.5, 0.0), Vec3::new(1.5, 1.5, 1.0));
        for _ in 0..200 {
            camera.follow(Some(bounds), 1.5, 1.0 / 60.0);
        }
        assert!(camera.target_m.distance(Vec3::new(1.0, 1.0, 0.5)) < 1e-3);
        let m = camera.clip_from_world(1.5);
        let size = Vec2::new(1500.0, 1000.0);
        for corner in [
            bounds.0,
            bounds.1,
            Vec3::new(0.5, 1.5, 1.0),
            Vec3::new(1.5, 0.5, 0.0),
        ] {
            let px = project_to_css_px(m, corner, size).unwrap();
            assert!(
                px.cmpge(Vec2::ZERO).all() && px.cmple(size).all(),
                "{corner} at {px}"
            );
        }
    }

    #[test]
    fn follow_does_nothing_after_a_zoom() {
        let mut camera = OrbitCamera::default();
        camera.zoom_by_wheel_px(10.0);
        let before = camera;
        camera.follow(Some((Vec3::ONE, Vec3::ONE * 2.0)), 1.0, 1.0);
        assert_eq!(camera, before);
    }
}
