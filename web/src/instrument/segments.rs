//! The line segments that draw an instrument in the scene: its port's ring, its shaft
//! (faded outside the body, in the device's colour inside) and its tip's marker. The live
//! view and the replay draw every instrument through [`instrument_segments`], so both show
//! the same thing.

use glam::Vec3;

use super::colours::device_swatch;
use crate::geometry::{marker_segments, LineVertex};

/// Colour of the shaft's part outside the port (the handle side): the device's colour
/// faded towards grey, so the part inside the body, which the trainee cannot see, stands
/// out.
fn outside_colour(device_id: u8) -> [f32; 4] {
    let [r, g, b] = device_swatch(device_id);
    let grey = 0.62;
    [
        r * 0.45 + grey * 0.55,
        g * 0.45 + grey * 0.55,
        b * 0.45 + grey * 0.55,
        1.0,
    ]
}

const PORT_SRGBA: [f32; 4] = [0.93, 0.94, 0.96, 1.0];
/// Segments of the port's ring.
const PORT_RING_SEGMENTS: usize = 20;

/// Segment pairs of the port marker: a ring of `radius_m` in the horizontal plane and a
/// short vertical tick through the port.
pub fn port_segments(port_m: Vec3, radius_m: f32, out: &mut Vec<LineVertex>) {
    let at = |k: usize| {
        let a = k as f32 / PORT_RING_SEGMENTS as f32 * std::f32::consts::TAU;
        port_m + Vec3::new(a.cos(), a.sin(), 0.0) * radius_m
    };
    for k in 0..PORT_RING_SEGMENTS {
        out.push(LineVertex::new(at(k), PORT_SRGBA));
        out.push(LineVertex::new(at(k + 1), PORT_SRGBA));
    }
    out.push(LineVertex::new(
        port_m - Vec3::Z * radius_m * 0.6,
        PORT_SRGBA,
    ));
    out.push(LineVertex::new(
        port_m + Vec3::Z * radius_m * 0.6,
        PORT_SRGBA,
    ));
}

/// Segment pairs of the shaft, from the handle end (`outer_m`, the IMU) through the port
/// to the tip: faded outside the body, the device's colour inside.
pub fn shaft_segments(
    device_id: u8,
    outer_m: Vec3,
    port_m: Vec3,
    tip_m: Vec3,
    out: &mut Vec<LineVertex>,
) {
    let outside = outside_colour(device_id);
    let [r, g, b] = device_swatch(device_id);
    let inside = [r, g, b, 1.0];
    out.extend([
        LineVertex::new(outer_m, outside),
        LineVertex::new(port_m, outside),
        LineVertex::new(port_m, inside),
        LineVertex::new(tip_m, inside),
    ]);
}

/// An instrument's shaft at one moment, scene frame (m): what [`instrument_segments`]
/// draws besides the port.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShaftAt {
    /// The IMU on the handle: the shaft's outer end.
    pub outer_m: Vec3,
    pub tip_m: Vec3,
    /// Whether the tip is worth marking (`crate::instrument::tip_is_known`): before the
    /// pivot calibration is over only the shaft's direction means something.
    pub tip_known: bool,
}

/// Sizes of what [`instrument_segments`] draws, metres (scaled with the camera distance,
/// so they keep their size on screen).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerSizes {
    /// Half-size of the tip's marker.
    pub marker_m: f32,
    /// Radius of the port's ring.
    pub port_m: f32,
}

/// Segment pairs of one instrument in instrument mode: its port's ring at `port_m`, and
/// once it tracks (`shaft` given) its shaft through the port and, when the tip is known,
/// the tip's marker.
pub fn instrument_segments(
    device_id: u8,
    port_m: Vec3,
    shaft: Option<ShaftAt>,
    sizes: MarkerSizes,
    out: &mut Vec<LineVertex>,
) {
    port_segments(port_m, sizes.port_m, out);
    let Some(shaft) = shaft else {
        return;
    };
    shaft_segments(device_id, shaft.outer_m, port_m, shaft.tip_m, out);
    if shaft.tip_known {
        marker_segments(shaft.tip_m, sizes.marker_m, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shaft_runs_through_the_port_to_the_tip() {
        let port = Vec3::new(0.05, 0.0, 0.0);
        let tip = port + Vec3::new(0.0, 0.0, -0.15);
        let outer = port + Vec3::Z * 0.25;
        let mut out = Vec::new();
        shaft_segments(1, outer, port, tip, &mut out);
        assert_eq!(out.len(), 4);
        assert_eq!((out[0].position_m, out[1].position_m), (outer, port));
        assert_eq!((out[2].position_m, out[3].position_m), (port, tip));
        let [r, g, b] = device_swatch(1);
        assert_eq!(out[3].colour_srgba, [r, g, b, 1.0]);
        assert_ne!(out[0].colour_srgba, out[3].colour_srgba);
    }

    #[test]
    fn port_marker_is_a_flat_ring_round_the_port() {
        let port = Vec3::new(-0.05, 0.0, 0.0);
        let mut out = Vec::new();
        port_segments(port, 0.01, &mut out);
        assert_eq!(out.len(), PORT_RING_SEGMENTS * 2 + 2);
        for v in &out[..PORT_RING_SEGMENTS * 2] {
            assert!(((v.position_m - port).length() - 0.01).abs() < 1e-6);
            assert!(v.position_m.z.abs() < 1e-7);
        }
    }

    #[test]
    fn an_instrument_is_its_port_then_its_shaft_then_its_tip_marker() {
        let port = Vec3::new(0.05, 0.0, 0.0);
        let sizes = MarkerSizes {
            marker_m: 0.004,
            port_m: 0.01,
        };
        let shaft = ShaftAt {
            outer_m: port + Vec3::new(0.0, 0.1, 0.2),
            tip_m: port + Vec3::new(0.0, -0.05, -0.1),
            tip_known: false,
        };
        let drawn = |shaft| {
            let mut out = Vec::new();
            instrument_segments(1, port, shaft, sizes, &mut out);
            out
        };
        let mut port_only = Vec::new();
        port_segments(port, sizes.port_m, &mut port_only);
        assert_eq!(drawn(None), port_only);
        let mut with_shaft = port_only.clone();
        shaft_segments(1, shaft.outer_m, port, shaft.tip_m, &mut with_shaft);
        assert_eq!(drawn(Some(shaft)), with_shaft);
        let mut with_tip = with_shaft.clone();
        marker_segments(shaft.tip_m, sizes.marker_m, &mut with_tip);
        let known = ShaftAt {
            tip_known: true,
            ..shaft
        };
        assert_eq!(drawn(Some(known)), with_tip);
        assert!(with_tip.len() > with_shaft.len());
    }
}
