//! The BROAD-layout CSV (`../shared/data/broad/`, SI units, plain or gzip): its columns
//! found by their header names, errors as `FILE:LINE: column NAME: …`.

use std::io::{BufRead, BufReader, Read};

use anyhow::{anyhow, bail, Context as _};
use glam::DVec3;
use laptrace_core::profile::ImuSample;

use super::samples::{Origin, RecordingInfo, TimedSamples};

/// The BROAD columns read; every other column is ignored.
pub const BROAD_COLUMNS: [&str; 7] = ["t_s", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z"];

/// Reads a BROAD-layout CSV (plain or gzip, told apart by the gzip magic bytes): the
/// columns of [`BROAD_COLUMNS`] found by their header names, every other column ignored.
/// `name` is the file's name in messages.
pub fn read_broad(input: impl Read, name: &str) -> anyhow::Result<TimedSamples> {
    let (mut samples, mut times_s) = (Vec::new(), Vec::new());
    let info = read_broad_with(input, name, |t_s, s| {
        times_s.push(t_s);
        samples.push(s);
        Ok(())
    })?;
    Ok(TimedSamples::of(samples, times_s, info))
}

/// [`read_broad`], handing each sample and its time to `on_sample` instead of keeping it.
pub fn read_broad_with(
    input: impl Read,
    name: &str,
    on_sample: impl FnMut(f64, ImuSample) -> anyhow::Result<()>,
) -> anyhow::Result<RecordingInfo> {
    let mut buffered = BufReader::with_capacity(1 << 16, input);
    let magic = buffered
        .fill_buf()
        .with_context(|| format!("cannot read {name}"))?;
    let gzip = magic.starts_with(&[0x1f, 0x8b]);
    let reader: Box<dyn BufRead> = if gzip {
        Box::new(BufReader::with_capacity(
            1 << 16,
            flate2::bufread::MultiGzDecoder::new(buffered),
        ))
    } else {
        Box::new(buffered)
    };
    parse_broad(reader, name, gzip, on_sample)
}

fn parse_broad(
    reader: impl BufRead,
    name: &str,
    gzip: bool,
    mut on_sample: impl FnMut(f64, ImuSample) -> anyhow::Result<()>,
) -> anyhow::Result<RecordingInfo> {
    let mut columns: Option<[usize; 7]> = None;
    let mut width = 0;
    let mut previous_t_s: Option<f64> = None;
    let mut runs: Vec<(usize, u64)> = Vec::new();
    let mut count = 0usize;
    let mut previous_line = 0u64;
    let mut line_no = 0u64;
    for line in reader.lines() {
        line_no += 1;
        let line = line.map_err(|e| {
            let hint = if gzip {
                " (the gzip stream is truncated or corrupt)"
            } else if e.kind() == std::io::ErrorKind::InvalidData {
                " (not UTF-8 text: is this a CSV?)"
            } else {
                ""
            };
            anyhow!("{name}:{line_no}: cannot read: {e}{hint}")
        })?;
        let line = line.strip_suffix('\r').unwrap_or(&line);
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some(cols) = columns else {
            columns = Some(header_columns(&fields, name, line_no)?);
            width = fields.len();
            continue;
        };
        let mut v = [0.0f64; 7];
        for (k, &c) in cols.iter().enumerate() {
            let column = BROAD_COLUMNS[k];
            let field = fields.get(c).ok_or_else(|| {
                anyhow!(
                    "{name}:{line_no}: column {column}: missing ({} fields, the header has {width})",
                    fields.len()
                )
            })?;
            let x: f64 = field.parse().map_err(|_| {
                anyhow!("{name}:{line_no}: column {column}: `{field}` is not a number")
            })?;
            if !x.is_finite() {
                bail!("{name}:{line_no}: column {column}: `{field}` is not a finite number");
            }
            v[k] = x;
        }
        if let Some(prev) = previous_t_s {
            if v[0] <= prev {
                bail!(
                    "{name}:{line_no}: column t_s: time {} s is not after the previous row's {prev} s \
                     (the rows must be in time order, without repeats)",
                    v[0]
                );
            }
        }
        previous_t_s = Some(v[0]);
        if count == 0 || line_no != previous_line + 1 {
            runs.push((count, line_no));
        }
        previous_line = line_no;
        count += 1;
        on_sample(
            v[0],
            ImuSample {
                gyr_rad_s: DVec3::new(v[1], v[2], v[3]),
                acc_m_s2: DVec3::new(v[4], v[5], v[6]),
            },
        )?;
    }
    if columns.is_none() {
        bail!(
            "{name}: empty file: expected a header line naming {}",
            BROAD_COLUMNS.join(",")
        );
    }
    Ok(RecordingInfo {
        origin: Origin::Lines(runs),
        profile: None,
        device_id: None,
        samples_lost: 0,
    })
}

/// Where each of [`BROAD_COLUMNS`] is in the header.
fn header_columns(fields: &[&str], name: &str, line_no: u64) -> anyhow::Result<[usize; 7]> {
    let mut cols = [0usize; 7];
    for (k, column) in BROAD_COLUMNS.iter().enumerate() {
        let found: Vec<usize> = fields
            .iter()
            .enumerate()
            .filter(|(_, f)| f.trim_start_matches('\u{feff}') == *column)
            .map(|(i, _)| i)
            .collect();
        match found.as_slice() {
            [i] => cols[k] = *i,
            [] => bail!(
                "{name}:{line_no}: column {column}: not in the header (need {}; the header has {})",
                BROAD_COLUMNS.join(","),
                fields.join(",")
            ),
            _ => bail!(
                "{name}:{line_no}: column {column}: appears {} times in the header",
                found.len()
            ),
        }
    }
    Ok(cols)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_by_name_and_errors_name_line_and_column() {
        let csv = "x,acc_x,acc_y,acc_z,t_s,gyr_x,gyr_y,gyr_z\n\
                   9,0,0,9.8,0.000,0,0,0\n\
                   9,0,0,9.8,0.010,0.1,0,0\n";
        let rec = read_broad(csv.as_bytes(), "a.csv").unwrap();
        assert_eq!(rec.samples.len(), 2);
        assert_eq!(rec.samples[1].gyr_rad_s.x, 0.1);
        assert_eq!(rec.samples[0].acc_m_s2.z, 9.8);
        assert_eq!(rec.times_s, vec![0.0, 0.01]);

        let bad =
            "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0,0,0,0,0,0,9.8\n0.01,0,0,0,0,abc,9.8\n";
        let e = read_broad(bad.as_bytes(), "t.csv").unwrap_err().to_string();
        assert_eq!(e, "t.csv:3: column acc_y: `abc` is not a number");

        let back =
            "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0.02,0,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n";
        let e = read_broad(back.as_bytes(), "t.csv")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.csv:3: column t_s:"), "{e}");

        let missing = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_z\n";
        let e = read_broad(missing.as_bytes(), "t.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.csv:1: column acc_y: not in the header"),
            "{e}"
        );
    }

    #[test]
    fn lines_of_samples_after_blank_lines() {
        let csv = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0,0,0,0,0,0,9.8\n\n\n0.01,0,0,0,0,0,9.8\n0.02,0,0,0,0,0,9.8\n";
        let rec = read_broad(csv.as_bytes(), "a.csv").unwrap();
        let lines: Vec<Option<u64>> = (0..3).map(|i| rec.origin.line(i)).collect();
        assert_eq!(lines, vec![Some(2), Some(5), Some(6)]);
        assert_eq!(rec.origin.name(2), "line 6");
    }
}
