//! Rectangles of the canvas that a frame draws into: one for the live view and a replay,
//! two side by side for the replay's comparison with an expert (the trainee on the left).

/// Most views in one frame.
pub const MAX_VIEWS: usize = 2;

/// A rectangle of the canvas, physical pixels from its top-left corner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Viewport {
    pub x_px: u32,
    pub y_px: u32,
    pub width_px: u32,
    pub height_px: u32,
}

impl Viewport {
    /// `count` views side by side across a canvas of `size_px`, left to right; the last
    /// takes the odd pixel.
    pub fn side_by_side((width_px, height_px): (u32, u32), count: usize) -> Vec<Self> {
        let count = count.clamp(1, MAX_VIEWS) as u32;
        let each_px = width_px / count;
        (0..count)
            .map(|k| Self {
                x_px: k * each_px,
                y_px: 0,
                width_px: if k + 1 == count {
                    width_px - k * each_px
                } else {
                    each_px
                },
                height_px,
            })
            .collect()
    }

    /// Width over height (1 for an empty rectangle).
    pub fn aspect(&self) -> f32 {
        if self.width_px == 0 || self.height_px == 0 {
            1.0
        } else {
            self.width_px as f32 / self.height_px as f32
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_by_side_views_tile_the_canvas() {
        let one = Viewport::side_by_side((801, 600), 1);
        assert_eq!(
            one,
            vec![Viewport {
                x_px: 0,
                y_px: 0,
                width_px: 801,
                height_px: 600
            }]
        );
        let two = Viewport::side_by_side((801, 600), 2);
        assert_eq!((two[0].x_px, two[0].width_px), (0, 400));
        assert_eq!((two[1].x_px, two[1].width_px), (400, 401));
        assert!(two.iter().all(|v| v.height_px == 600));
        assert!((two[0].aspect() - 400.0 / 600.0).abs() < 1e-6);
        // More than the renderer draws is clamped, an empty canvas has an aspect of 1.
        assert_eq!(Viewport::side_by_side((900, 10), 5).len(), MAX_VIEWS);
        assert_eq!(Viewport::side_by_side((0, 0), 2)[0].aspect(), 1.0);
    }
}
