//! Every sketch and build variant compiles with Debian's arduino-mk, and fits the Uno with
//! room for the stack (the sketches run in `firmware_in_simavr.rs` and
//! `mpu6050_in_simavr.rs`). Sizes are printed and written to
//! `target/laptrace-system-tests/sketches/sizes.md` (firmware/README.md quotes them).

use std::fmt::Write as _;

use laptrace_system_tests::build::{self, FLASH_BYTES, RAM_BYTES};
use laptrace_system_tests::out_dir;

/// Static RAM a sketch may take, leaving the rest of the 2 KiB for the stack.
const MAX_STATIC_RAM_BYTES: u32 = RAM_BYTES * 3 / 4;

#[test]
fn every_sketch_builds_and_fits() {
    let variants: &[(&str, &[(&str, &str)])] = &[
        ("laptrace_analog", &[]),
        ("laptrace_analog", &[("LAPTRACE_BAUD", "1000000")]),
        ("laptrace_mpu6050", &[]),
        ("laptrace_mpu6050", &[("LAPTRACE_BAUD", "1000000")]),
    ];
    let mut table = String::from("| sketch | settings | flash (bytes) | static RAM (bytes) |\n");
    table.push_str("| --- | --- | --- | --- |\n");
    for (name, settings) in variants {
        let sketch = build::sketch(name, settings);
        let shown: Vec<String> = settings.iter().map(|(k, v)| format!("{k}={v}")).collect();
        writeln!(
            table,
            "| {name} | {} | {} ({:.1} %) | {} ({:.1} %) |",
            if shown.is_empty() {
                "defaults".to_owned()
            } else {
                shown.join(" ")
            },
            sketch.flash_bytes,
            100.0 * f64::from(sketch.flash_bytes) / f64::from(FLASH_BYTES),
            sketch.ram_bytes,
            100.0 * f64::from(sketch.ram_bytes) / f64::from(RAM_BYTES),
        )
        .unwrap();
        assert!(
            sketch.flash_bytes < FLASH_BYTES,
            "{name} {settings:?}: {sketch:?}"
        );
        assert!(
            sketch.ram_bytes < MAX_STATIC_RAM_BYTES,
            "{name} {settings:?}: {sketch:?}"
        );
    }
    eprintln!("{table}");
    std::fs::write(out_dir("sketches").join("sizes.md"), &table).unwrap();
}
