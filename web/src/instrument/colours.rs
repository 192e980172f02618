//! Each device's colours: its ramp from old (dark) to new (bright) for the path, its
//! swatch, and the CSS the legend and the cards paint with. One hue per device, so the two
//! hands stay apart while "newer is brighter" still reads.

/// Colour of a device's path, old (`age` 0) to new (1): one hue per device, dark to
/// bright, so "newer is brighter" still reads and the two hands stay apart. Orange and
/// blue for devices 0 and 1 (apart for every common colour-vision deficiency), then
/// magenta and green.
pub fn device_colour(device_id: u8, age: f32) -> [f32; 3] {
    let (old, new) = DEVICE_RAMPS[usize::from(device_id) % DEVICE_RAMPS.len()];
    let age = if age.is_nan() {
        1.0
    } else {
        age.clamp(0.0, 1.0)
    };
    [0, 1, 2].map(|c| old[c] + (new[c] - old[c]) * age)
}

/// The device's colour at its newest: the shaft, the swatch.
pub fn device_swatch(device_id: u8) -> [f32; 3] {
    device_colour(device_id, 1.0)
}

/// `(oldest, newest)` sRGB of each device's ramp.
const DEVICE_RAMPS: [([f32; 3], [f32; 3]); 4] = [
    ([0.50, 0.22, 0.05], [1.00, 0.66, 0.16]),
    ([0.08, 0.26, 0.52], [0.36, 0.78, 1.00]),
    ([0.45, 0.12, 0.42], [0.98, 0.48, 0.92]),
    ([0.14, 0.38, 0.14], [0.52, 0.92, 0.42]),
];

/// A CSS colour.
pub fn css_rgb([r, g, b]: [f32; 3]) -> String {
    let c = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round();
    format!("rgb({}, {}, {})", c(r), c(g), c(b))
}

/// A CSS gradient of the device's ramp, old to new, for the legend.
pub fn css_ramp(device_id: u8) -> String {
    css_gradient_of(|age| device_colour(device_id, age))
}

/// The legend bar's CSS background: `ramps` (CSS gradients) stacked in equal stripes, the
/// first on top.
pub fn legend_stripes(ramps: &[String]) -> String {
    let n = ramps.len().max(1);
    ramps
        .iter()
        .enumerate()
        .map(|(k, ramp)| {
            let y = if n == 1 {
                0.0
            } else {
                k as f64 * 100.0 / (n - 1) as f64
            };
            format!("{ramp} 0 {y:.0}% / 100% {:.3}% no-repeat", 100.0 / n as f64)
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// A CSS gradient of a colour ramp (`colour_of(age)`, 0 old to 1 new), left to right.
pub fn css_gradient_of(colour_of: impl Fn(f32) -> [f32; 3]) -> String {
    format!(
        "linear-gradient(to right, {}, {})",
        css_rgb(colour_of(0.0)),
        css_rgb(colour_of(1.0))
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_colours_are_two_distinct_hues_that_brighten_with_time() {
        let luma = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        for id in 0..4u8 {
            assert!(luma(device_colour(id, 1.0)) > luma(device_colour(id, 0.0)) + 0.2);
            // The oldest end stays visible on the background.
            let bg = crate::geometry::BACKGROUND_SRGB;
            assert!(
                luma(device_colour(id, 0.0)) > luma(bg) + 0.08,
                "device {id}"
            );
        }
        let [r0, _, b0] = device_swatch(0);
        let [r1, _, b1] = device_swatch(1);
        assert!(r0 > b0 + 0.5, "device 0 is orange");
        assert!(b1 > r1 + 0.5, "device 1 is blue");
        assert_eq!(device_colour(4, 0.3), device_colour(0, 0.3));
        assert_eq!(device_colour(1, f32::NAN), device_swatch(1));
        assert_eq!(css_rgb(device_swatch(0)), "rgb(255, 168, 41)");
        assert!(css_ramp(1).starts_with("linear-gradient(to right, rgb(20, 66, 133)"));
    }

    #[test]
    fn legend_stripes_stack_the_ramps_top_to_bottom() {
        let two = legend_stripes(&["A".into(), "B".into()]);
        assert_eq!(
            two,
            "A 0 0% / 100% 50.000% no-repeat, B 0 100% / 100% 50.000% no-repeat"
        );
        let three = legend_stripes(&["A".into(), "B".into(), "C".into()]);
        assert!(three.contains("B 0 50% / 100% 33.333%"), "{three}");
        assert!(three.starts_with("A 0 0%") && three.contains("C 0 100%"));
    }
}
