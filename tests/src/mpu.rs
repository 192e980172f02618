//! Known counts for the harness's MPU-6050 model (`tests/simavr/harness.c`), and what the
//! sketch must stream for them.
//!
//! The model follows InvenSense "MPU-6000 and MPU-6050 Register Map and Descriptions",
//! RM-MPU-6000A-00 rev 4.2: the n-th burst read of ACCEL_XOUT_H..GYRO_ZOUT_L gets row n.

use std::fmt::Write as _;
use std::path::Path;

/// Six counts in the order of the registers and of a profile-2 sample: accelerometer x, y,
/// z, gyro x, y, z (PROTOCOL.md).
pub type Counts = [i16; 6];

/// Row `n` of IMU `imu`'s counts: the int16 extremes and byte-order tell-tales first (a
/// swapped byte or a read at the wrong register offset changes them), then values spread
/// over the whole int16 range, different on every channel and IMU.
pub fn counts(imu: u8, n: usize) -> Counts {
    const EDGES: [Counts; 4] = [
        [i16::MIN, i16::MAX, -1, 0, 0x0102, -0x0102],
        [0x7F00, 0x00FF, -0x8000 + 1, 0x1234, 0x5678, -0x5678],
        [0, 0, 8192, 0, 0, 0],
        [1, -1, 256, -256, 0x7FFF, 0x0080],
    ];
    if n < EDGES.len() {
        let mut row = EDGES[n];
        if imu == 1 {
            row.reverse();
        }
        return row;
    }
    std::array::from_fn(|c| {
        let x = (n as u64)
            .wrapping_mul(7919)
            .wrapping_add(c as u64 * 4099)
            .wrapping_add(u64::from(imu) * 21011);
        x as u16 as i16
    })
}

/// Writes `rows` rows of [`counts`] for IMU `imu` in the harness's format.
pub fn write_counts_file(path: &Path, imu: u8, rows: usize) {
    let mut text = String::from("laptrace-mpu-counts 1\n");
    for n in 0..rows {
        let c = counts(imu, n);
        writeln!(
            text,
            "{} {} {} {} {} {}",
            c[0], c[1], c[2], c[3], c[4], c[5]
        )
        .unwrap();
    }
    std::fs::write(path, text).unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
}
