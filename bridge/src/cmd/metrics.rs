//! `laptrace metrics TRAJECTORY.csv [SECOND.csv] [--json]`: the skill metrics of a tracked
//! trajectory (`core::metrics`), from the CSV `laptrace process --instrument` writes
//! (`time_s,…,tip_x_m,tip_y_m,tip_z_m,depth_m[,device]`). Two instruments: a second file
//! (the right hand), or a `device` column (first device seen: left). Columns are found by
//! name; the others are ignored. Rows with a non-finite tip (not yet tracking) are skipped.

use std::io::Read as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use clap::Args;
use glam::DVec3;
use laptrace_core::metrics::{
    instrument_metrics, pair_metrics, Dominant, MetricSettings, TrajectorySample,
};

/// Options of `laptrace metrics`.
#[derive(Debug, Clone, Args)]
pub struct MetricsArgs {
    /// Trajectory CSV from `laptrace process --instrument`.
    pub trajectory: PathBuf,
    /// A second instrument's trajectory (the right hand; the first file is the left).
    pub second: Option<PathBuf>,
    /// Print JSON instead of `name value` lines.
    #[arg(long)]
    pub json: bool,
    /// Ignore samples before this time, seconds (e.g. the initial rest and the pivot
    /// calibration).
    #[arg(long = "from", value_name = "S")]
    pub from_s: Option<f64>,
    /// The dominant hand with two instruments, for `handedness_ratio`.
    #[arg(long, value_name = "left|right", default_value = "right")]
    pub dominant: String,
}

/// Per device (in order of first appearance), its samples.
type Devices = Vec<(String, Vec<TrajectorySample>)>;

/// Parses a trajectory CSV; errors name `file:line:column`.
pub fn read_trajectory(text: &str, name: &str, from_s: f64) -> anyhow::Result<Devices> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let Some((header_line, header)) = lines.next() else {
        bail!("{name}:1:1: empty file; expected a header with time_s, tip_x_m, tip_y_m, tip_z_m, depth_m");
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |col: &str| columns.iter().position(|c| *c == col);
    let mut index = [0usize; 5];
    for (slot, col) in index
        .iter_mut()
        .zip(["time_s", "tip_x_m", "tip_y_m", "tip_z_m", "depth_m"])
    {
        *slot = find(col).with_context(|| {
            format!(
                "{name}:{}:1: no `{col}` column in the header (is this the output of `laptrace process --instrument`?)",
                header_line + 1
            )
        })?;
    }
    let device = find("device");
    let mut devices: Devices = Vec::new();
    for (i, line) in lines {
        let mut starts = Vec::with_capacity(columns.len());
        let mut fields = Vec::with_capacity(columns.len());
        let mut at = 0;
        for f in line.split(',') {
            starts.push(at + 1);
            fields.push(f.trim());
            at += f.len() + 1;
        }
        let value = |k: usize| -> anyhow::Result<f64> {
            let f = fields.get(k).with_context(|| {
                format!(
                    "{name}:{}:{}: {} fields, the header has {}",
                    i + 1,
                    line.len() + 1,
                    fields.len(),
                    columns.len()
                )
            })?;
            f.parse::<f64>().with_context(|| {
                format!(
                    "{name}:{}:{}: `{f}` is not a number (column `{}`)",
                    i + 1,
                    starts[k],
                    columns[k]
                )
            })
        };
        let [t, x, y, z, d] = [
            value(index[0])?,
            value(index[1])?,
            value(index[2])?,
            value(index[3])?,
            value(index[4])?,
        ];
        let tip = DVec3::new(x, y, z);
        if !(t.is_finite() && tip.is_finite() && d.is_finite()) || t < from_s {
            continue;
        }
        let id = match device {
            Some(k) => fields.get(k).copied().unwrap_or("").to_owned(),
            None => String::new(),
        };
        let sample = TrajectorySample {
            t_s: t,
            tip_m: tip,
            depth_m: d,
            // The tracker's world frame has the instrument's pivot at the origin.
            shaft_unit: tip.normalize_or_zero(),
        };
        match devices.iter_mut().find(|(d, _)| *d == id) {
            Some((_, samples)) => {
                if let Some(last) = samples.last() {
                    if t <= last.t_s {
                        bail!(
                            "{name}:{}:{}: time {t} s is not after the previous sample's ({} s)",
                            i + 1,
                            starts[index[0]],
                            last.t_s
                        );
                    }
                }
                samples.push(sample);
            }
            None => devices.push((id, vec![sample])),
        }
    }
    if devices.is_empty() {
        bail!("{name}: no tracked samples (every tip is empty or NaN, or before --from)");
    }
    Ok(devices)
}

fn read_file(path: &Path, from_s: f64) -> anyhow::Result<Devices> {
    let cannot = || format!("cannot read {}", path.display());
    let file = std::fs::File::open(path).with_context(cannot)?;
    let reading = crate::cmd::progress::bytes(
        file.metadata().map_or(0, |m| m.len()),
        &format!("reading {}", path.display()),
    );
    let mut text = String::new();
    reading
        .wrap_read(file)
        .read_to_string(&mut text)
        .with_context(cannot)?;
    reading.finish_and_clear();
    let parsing = crate::cmd::progress::spinner(&format!("parsing {}", path.display()));
    let devices = read_trajectory(&text, &path.display().to_string(), from_s);
    parsing.finish_and_clear();
    devices
}

fn json_number(x: f64) -> serde_json::Value {
    serde_json::Number::from_f64(x).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

fn object(named: &[(&'static str, f64)]) -> serde_json::Value {
    serde_json::Value::Object(
        named
            .iter()
            .map(|(k, v)| ((*k).to_owned(), json_number(*v)))
            .collect(),
    )
}

/// The report `laptrace metrics` prints.
pub fn report(args: &MetricsArgs) -> anyhow::Result<String> {
    let from_s = args.from_s.unwrap_or(f64::NEG_INFINITY);
    let mut devices = read_file(&args.trajectory, from_s)?;
    if let Some(second) = &args.second {
        let more = read_file(second, from_s)?;
        if devices.len() > 1 || more.len() > 1 {
            bail!(
                "give either two files of one instrument each, or one file with a `device` column"
            );
        }
        devices.extend(more);
    }
    let settings = MetricSettings::default();
    let dominant = match args.dominant.as_str() {
        "left" => Dominant::Left,
        "right" => Dominant::Right,
        other => bail!("--dominant {other:?}: use left or right"),
    };
    let name_of = |i: usize| devices[i].0.clone();
    // Cleared when dropped, before the report is printed.
    let _computing = crate::cmd::progress::spinner("computing the metrics");
    match devices.len() {
        1 => {
            let m = instrument_metrics(&devices[0].1, &settings)
                .with_context(|| args.trajectory.display().to_string())?;
            Ok(if args.json {
                format!("{}\n", object(&m.named()))
            } else {
                m.named()
                    .iter()
                    .map(|(k, v)| format!("{k} {v}\n"))
                    .collect()
            })
        }
        2 => {
            let p = pair_metrics(&devices[0].1, &devices[1].1, dominant, &settings)?;
            if args.json {
                let mut out = serde_json::Map::new();
                out.insert("left".into(), object(&p.instruments[0].named()));
                out.insert("right".into(), object(&p.instruments[1].named()));
                out.insert("pair".into(), object(&p.named()));
                if !name_of(0).is_empty() {
                    out.insert(
                        "devices".into(),
                        serde_json::json!([name_of(0), name_of(1)]),
                    );
                }
                Ok(format!("{}\n", serde_json::Value::Object(out)))
            } else {
                let mut s = String::new();
                for (side, m) in ["left", "right"].iter().zip(&p.instruments) {
                    for (k, v) in m.named() {
                        s.push_str(&format!("{side}.{k} {v}\n"));
                    }
                }
                for (k, v) in p.named() {
                    s.push_str(&format!("{k} {v}\n"));
                }
                Ok(s)
            }
        }
        n => bail!(
            "{}: {n} devices; metrics take one instrument or two",
            args.trajectory.display()
        ),
    }
}

/// Runs `laptrace metrics`.
pub fn run(args: &MetricsArgs) -> anyhow::Result<()> {
    print!("{}", report(args)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_file_line_and_column() {
        let text =
            "time_s,tip_x_m,tip_y_m,tip_z_m,depth_m\n0.0,0.1,0.2,-0.1,0.24\n0.01,0.1,x,-0.1,0.24\n";
        let e = read_trajectory(text, "a.csv", 0.0).unwrap_err().to_string();
        assert!(e.starts_with("a.csv:3:10:"), "{e}");
        let e = read_trajectory("time_s,tip_x_m\n", "b.csv", 0.0)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("b.csv:1:1:") && e.contains("tip_y_m"), "{e}");
    }
}
