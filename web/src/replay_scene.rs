//! The replay's scene, decided without a GPU: every path (each device's, then each
//! expert's) laid out once as two strips, one coloured by time and one dimmed
//! ([`lay_out`]), and what a frame draws of them at the time cursor ([`draw_to_cursor`]):
//! the coloured strip up to the cursor, the dimmed one after it, the cursor's marker and
//! the two short segments that join the strips to the exact cursor position. Uploading
//! both strips once and choosing ranges per frame keeps a 10-minute replay's frame cheap.
//! Where a path breaks (an instrument out of its port, [`Track::strip_starts`]) both copies
//! are drawn as several ranges, none across the gap.

use crate::compare::expert_colour;
use crate::geometry::{device_path_strip, dimmed, marker_segments, ramp_path_strip, LineVertex};
use crate::pane::Pane;
use crate::path::{strip_ranges, PathPoint};
use crate::replay::Track;

/// Whose path a strip is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathSource {
    /// A device of the recording, in its own hue.
    Device(u8),
    /// An expert of the comparison (its index among the aligned experts), in ivory.
    Expert(usize),
}

/// Where one path's strips lie in the uploaded vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub source: PathSource,
    /// First vertex of the coloured copy.
    pub coloured: u32,
    /// First vertex of the dimmed copy.
    pub dimmed: u32,
    /// Vertices in each copy: one per kept point of the path.
    pub len: u32,
}

/// Lays out `paths` (source, track, the time range its colours span) into `vertices`, each
/// as its strip coloured by time followed by the same strip dimmed, and says where in
/// `layouts`. Both are cleared first.
pub fn lay_out<'a>(
    paths: impl IntoIterator<Item = (PathSource, &'a Track, (f64, f64))>,
    vertices: &mut Vec<LineVertex>,
    layouts: &mut Vec<Layout>,
) {
    vertices.clear();
    layouts.clear();
    for (source, track, t_range_s) in paths {
        let coloured = vertices.len() as u32;
        strip(source, track.points().iter().copied(), t_range_s, vertices);
        let len = vertices.len() as u32 - coloured;
        let dimmed_start = vertices.len() as u32;
        vertices.extend_from_within(coloured as usize..);
        dim_from(vertices, dimmed_start as usize);
        layouts.push(Layout {
            source,
            coloured,
            dimmed: dimmed_start,
            len,
        });
    }
}

/// Appends the strip of `source`'s `points`, coloured by time over `t_range_s`: each device
/// in its hue, the experts in ivory.
fn strip(
    source: PathSource,
    points: impl Iterator<Item = PathPoint>,
    t_range_s: (f64, f64),
    out: &mut Vec<LineVertex>,
) {
    match source {
        PathSource::Device(id) => device_path_strip(id, points, t_range_s, out),
        PathSource::Expert(_) => ramp_path_strip(expert_colour, points, t_range_s, out),
    }
}

/// Draws `layout`'s path (tracked as `track`) in `pane` as it is at `t_s`: coloured up to
/// the cursor, dimmed after it, the cursor's marker, and the two short segments that join
/// the strips to the exact cursor position (between kept points). Each strip of a broken
/// path is its own pair of ranges; in a gap there is no cursor.
pub fn draw_to_cursor(
    layout: &Layout,
    track: &Track,
    (t_s, t_range_s): (f64, (f64, f64)),
    vertices: &[LineVertex],
    marker_size_m: f32,
    pane: &mut Pane,
) {
    let k = (track.count_until(t_s) as u32).min(layout.len);
    for strip in strip_ranges(layout.len as usize, track.strip_starts().iter().copied()) {
        let (start, end) = (strip.start as u32, strip.end as u32);
        pane.ranges
            .push(layout.coloured + start.min(k)..layout.coloured + end.min(k));
        pane.ranges
            .push(layout.dimmed + start.max(k)..layout.dimmed + end.max(k));
    }
    let Some(position) = track.position_at(t_s) else {
        return;
    };
    let cursor = position.as_vec3();
    let markers = &mut pane.markers;
    if k > 0 {
        let mut head = Vec::with_capacity(1);
        let point = PathPoint {
            t_s,
            position_m: position,
        };
        strip(layout.source, std::iter::once(point), t_range_s, &mut head);
        let before = vertices[(layout.coloured + k - 1) as usize];
        markers.extend([before, head[0]]);
    }
    // Not to the start of the next strip: the cursor is then at the end of the last one.
    if k < layout.len && !track.starts_strip(k as usize) {
        let after = vertices[(layout.dimmed + k) as usize];
        markers.extend([LineVertex::new(cursor, after.colour_srgba), after]);
    }
    marker_segments(cursor, marker_size_m, markers);
}

/// Makes the tail of `vertices` from `start` the dimmed copy.
fn dim_from(vertices: &mut [LineVertex], start: usize) {
    for v in &mut vertices[start..] {
        *v = dimmed(*v);
    }
}

#[cfg(test)]
mod tests {
    use glam::{DVec3, Vec3};

    use super::*;

    /// Points one second and one centimetre apart along X from `x0_m`.
    fn track(n: usize, x0_m: f64) -> Track {
        Track::from_points((0..n).map(|k| PathPoint {
            t_s: k as f64,
            position_m: DVec3::new(x0_m + k as f64 * 0.01, 0.0, 0.0),
        }))
    }

    #[test]
    fn each_path_is_laid_out_coloured_then_dimmed_one_after_another() {
        let (a, b) = (track(4, 0.0), track(3, 0.1));
        let mut vertices = vec![LineVertex::new(Vec3::ONE, [1.0; 4])];
        let mut layouts = vec![];
        lay_out(
            [
                (PathSource::Device(1), &a, (0.0, 3.0)),
                (PathSource::Expert(0), &b, (0.0, 2.0)),
            ],
            &mut vertices,
            &mut layouts,
        );
        assert_eq!(
            layouts,
            [
                Layout {
                    source: PathSource::Device(1),
                    coloured: 0,
                    dimmed: 4,
                    len: 4
                },
                Layout {
                    source: PathSource::Expert(0),
                    coloured: 8,
                    dimmed: 11,
                    len: 3
                },
            ]
        );
        assert_eq!(vertices.len(), 14);
        let mut device = Vec::new();
        device_path_strip(1, a.points().iter().copied(), (0.0, 3.0), &mut device);
        assert_eq!(vertices[..4], device[..]);
        assert_eq!(
            vertices[4..8],
            device.iter().map(|v| dimmed(*v)).collect::<Vec<_>>()[..]
        );
        let mut expert = Vec::new();
        ramp_path_strip(
            expert_colour,
            b.points().iter().copied(),
            (0.0, 2.0),
            &mut expert,
        );
        assert_eq!(vertices[8..11], expert[..]);
        assert_ne!(vertices[8].colour_srgba, vertices[0].colour_srgba);
    }

    #[test]
    fn the_cursor_splits_the_path_and_joins_both_strips_to_itself() {
        let a = track(4, 0.0);
        let mut vertices = Vec::new();
        let mut layouts = Vec::new();
        lay_out(
            [(PathSource::Device(0), &a, (0.0, 3.0))],
            &mut vertices,
            &mut layouts,
        );
        let layout = layouts[0];
        let draw = |t_s| {
            let mut pane = Pane::default();
            draw_to_cursor(&layout, &a, (t_s, (0.0, 3.0)), &vertices, 0.002, &mut pane);
            pane
        };
        let mut cross = Vec::new();
        marker_segments(Vec3::ZERO, 0.002, &mut cross);

        // Between the second and the third point: two coloured, two dimmed.
        let mid = draw(1.5);
        assert_eq!(mid.ranges, [0..2, 6..8]);
        let cursor = Vec3::new(0.015, 0.0, 0.0);
        let [before, head, from_cursor, after] = mid.markers[..4] else {
            panic!("{:?}", mid.markers);
        };
        assert_eq!(before, vertices[1]);
        assert!((head.position_m - cursor).length() < 1e-6);
        // Coloured as the path would be at 1.5 s: between its neighbours' colours.
        let (c1, c2) = (vertices[1].colour_srgba, vertices[2].colour_srgba);
        assert!((0..3).all(|c| (head.colour_srgba[c] - (c1[c] + c2[c]) / 2.0).abs() < 1e-4));
        assert_eq!(from_cursor.position_m, head.position_m);
        assert_eq!(from_cursor.colour_srgba, vertices[6].colour_srgba);
        assert_eq!(after, vertices[6]);
        assert_eq!(mid.markers.len(), 4 + cross.len());
        assert!((mid.markers[4].position_m - cursor).length() < 0.0021);

        // Before the first point: all dimmed, no cursor.
        let early = draw(-1.0);
        assert_eq!(early.ranges, [0..0, 4..8]);
        assert!(early.markers.is_empty());

        // After the end: all coloured, the cursor stays at the last point, nothing after it.
        let late = draw(9.0);
        assert_eq!(late.ranges, [0..4, 8..8]);
        assert_eq!(late.markers.len(), 2 + cross.len());
        assert_eq!(late.markers[0], vertices[3]);
        assert!((late.markers[1].position_m - Vec3::new(0.03, 0.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn a_broken_path_is_drawn_strip_by_strip_and_the_cursor_is_not_joined_across_the_gap() {
        // Two points, a gap (out of the port), two more.
        let mut a = Track::default();
        for (t, x) in [(0.0, 0.0), (1.0, 0.01)] {
            a.push(t, DVec3::new(x, 0.0, 0.0));
        }
        a.interrupt();
        for (t, x) in [(3.0, 0.1), (4.0, 0.11)] {
            a.push(t, DVec3::new(x, 0.0, 0.0));
        }
        a.close(usize::MAX);
        assert_eq!(a.strip_starts(), [2]);
        let mut vertices = Vec::new();
        let mut layouts = Vec::new();
        lay_out(
            [(PathSource::Device(0), &a, (0.0, 4.0))],
            &mut vertices,
            &mut layouts,
        );
        let layout = layouts[0];
        let draw = |t_s| {
            let mut pane = Pane::default();
            draw_to_cursor(&layout, &a, (t_s, (0.0, 4.0)), &vertices, 0.002, &mut pane);
            pane
        };
        // In the first strip: its coloured and dimmed parts, then the second strip dimmed.
        assert_eq!(draw(0.5).ranges, [0..1, 5..6, 1..1, 6..8]);
        // In the gap: no range spans it, and no cursor or joins.
        let gap = draw(2.0);
        assert_eq!(gap.ranges, [0..2, 6..6, 2..2, 6..8]);
        assert!(gap.markers.is_empty(), "{:?}", gap.markers);
        // At the last point before the gap: the cursor there, joined back only.
        let edge = draw(1.0);
        let mut cross = Vec::new();
        marker_segments(Vec3::ZERO, 0.002, &mut cross);
        assert_eq!(edge.markers.len(), 2 + cross.len());
        assert_eq!(edge.markers[0], vertices[1]);
        // In the second strip: joined both ways.
        let late = draw(3.5);
        assert_eq!(late.ranges, [0..2, 7..7, 2..3, 7..8]);
        assert_eq!(late.markers.len(), 4 + cross.len());
    }
}
