//! Colour map for "time along the path": perceptually ordered, readable by colour-blind users
//! and in greyscale, which is why it is viridis rather than a rainbow.

/// Viridis sampled at nine evenly spaced points (sRGB, 0..=255), from matplotlib's table.
const VIRIDIS_SRGB8: [[u8; 3]; 9] = [
    [0x44, 0x01, 0x54],
    [0x47, 0x2c, 0x7a],
    [0x3b, 0x52, 0x8b],
    [0x2c, 0x72, 0x8e],
    [0x21, 0x91, 0x8c],
    [0x28, 0xae, 0x80],
    [0x5e, 0xc9, 0x62],
    [0xad, 0xdc, 0x30],
    [0xfd, 0xe7, 0x25],
];

/// Viridis at `u` in 0..=1 (clamped), as sRGB components in 0..=1.
///
/// Linear interpolation between the nine stops stays within one 8-bit step of the full
/// 256-entry table, which is more than a 1-pixel line can show.
pub fn viridis_srgb(u: f32) -> [f32; 3] {
    let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
    let last = (VIRIDIS_SRGB8.len() - 1) as f32;
    let x = u * last;
    let i = (x.floor() as usize).min(VIRIDIS_SRGB8.len() - 2);
    let f = x - i as f32;
    let (a, b) = (VIRIDIS_SRGB8[i], VIRIDIS_SRGB8[i + 1]);
    [0, 1, 2].map(|c| (f32::from(a[c]) * (1.0 - f) + f32::from(b[c]) * f) / 255.0)
}

/// A CSS `linear-gradient` running through `viridis_srgb` over `u_range`, for the legend
/// next to the view, so the legend always matches what the renderer draws.
pub fn css_gradient(u_range: (f32, f32)) -> String {
    let stops: Vec<String> = (0..=8)
        .map(|k| {
            let t = k as f32 / 8.0;
            let [r, g, b] = viridis_srgb(u_range.0 + (u_range.1 - u_range.0) * t);
            format!(
                "rgb({}, {}, {}) {:.1}%",
                (r * 255.0).round(),
                (g * 255.0).round(),
                (b * 255.0).round(),
                t * 100.0
            )
        })
        .collect();
    format!("linear-gradient(to right, {})", stops.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; 3], b: [u8; 3]) -> bool {
        a.iter()
            .zip(b)
            .all(|(x, y)| (x * 255.0 - f32::from(y)).abs() < 0.51)
    }

    #[test]
    fn ends_and_stops_are_exact() {
        assert!(close(viridis_srgb(0.0), VIRIDIS_SRGB8[0]));
        assert!(close(viridis_srgb(1.0), VIRIDIS_SRGB8[8]));
        assert!(close(viridis_srgb(0.5), VIRIDIS_SRGB8[4]));
    }

    #[test]
    fn out_of_range_and_nan_are_clamped() {
        assert_eq!(viridis_srgb(-3.0), viridis_srgb(0.0));
        assert_eq!(viridis_srgb(7.0), viridis_srgb(1.0));
        assert_eq!(viridis_srgb(f32::NAN), viridis_srgb(0.0));
    }

    #[test]
    fn brightness_increases_from_old_to_new() {
        // Rec. 709 luma: viridis is monotonic in lightness, which is what makes "newer is
        // brighter" readable on the dark background.
        let luma = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        let mut previous = -1.0;
        for k in 0..=100 {
            let y = luma(viridis_srgb(k as f32 / 100.0));
            assert!(y > previous, "luma not increasing at {k}");
            previous = y;
        }
    }

    #[test]
    fn css_gradient_has_nine_stops_spanning_the_range() {
        let css = css_gradient((0.0, 1.0));
        assert!(css.starts_with("linear-gradient(to right, rgb(68, 1, 84) 0.0%"));
        assert!(css.ends_with("rgb(253, 231, 37) 100.0%)"));
        assert_eq!(css.matches("rgb(").count(), 9);
    }
}
