//! The report page, `/report/<id>` and `/s/<token>/report`: a session's metrics next to the
//! expert reference, plots of tip speed and depth over time with the idle periods shaded,
//! the tip path from above and from the side with the closest expert's aligned path
//! overlaid, and the trainee's progress over sessions.
//!
//! Rendered on the server as plain HTML with inline SVG, with no script at all. Why: the
//! numbers and the plots come from the same [`Report`] the JSON API answers, so what is
//! printed is what is exported; the page prints the same in any browser (print to PDF gives
//! a clean page: a print stylesheet hides the links and keeps figures whole); it opens
//! instantly without the wasm app; and it is tested by reading its HTML, with no
//! JavaScript build step (an ARCHITECTURE.md invariant).

pub mod svg;

use std::fmt::Write as _;

use crate::assessment::{
    format_value, metric_info, Direction, InstrumentTraces, MetricView, Overlay, Progress, Report,
};
use svg::{render, Chart, Line};

/// The page's stylesheet (screen and print).
pub const STYLE: &str = include_str!("report.css");

/// Metrics charted in the progress section, in this order.
const PROGRESS_METRICS: &[&str] = &[
    "task_time_s",
    "path_length_m",
    "depth_path_m",
    "angular_path_rad",
    "idle_time_s",
    "movements",
    "economy_of_motion",
    "normalized_jerk",
    "ldlj",
    "sparc",
];

/// Where the page's links go (a share link's holder gets the shared routes).
#[derive(Debug, Clone)]
pub struct Links {
    /// Metrics as CSV.
    pub csv: String,
    /// Metrics as JSON.
    pub json: String,
    /// The replay in the app.
    pub replay: String,
}

/// `s` safe in HTML text and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `YYYY-MM-DD HH:MM UTC` of µs since the Unix epoch.
pub fn utc_time(us: i64) -> String {
    let s = us.div_euclid(1_000_000);
    let (days, secs) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        secs / 3600,
        (secs / 60) % 60
    )
}

fn shown(m: &MetricView, x: Option<f64>) -> String {
    match x {
        Some(x) => format_value(&metric_info(&m.name), x),
        None => "—".to_owned(),
    }
}

fn title_case(role: &str) -> String {
    let mut c = role.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

fn metric_rows(out: &mut String, metrics: &[MetricView]) {
    for m in metrics {
        let r = m.reference.as_ref();
        let verdict = m.verdict.unwrap_or("none");
        let _ = write!(
            out,
            r#"<tr data-metric="{name}" class="verdict-{verdict}"><th scope="row">{label}<span class="name">{name}</span></th><td class="value">{value}</td><td class="median">{median}</td><td class="range">{range}</td><td class="n">{n}</td><td class="ratio">{ratio}</td><td class="sentence">{sentence}</td></tr>"#,
            name = escape(&m.name),
            label = escape(m.label),
            value = shown(m, m.value),
            median = r.map_or("—".to_owned(), |r| shown(m, Some(r.median))),
            range = r.map_or("—".to_owned(), |r| format!(
                "{} – {}",
                shown(m, Some(r.min)),
                shown(m, Some(r.max))
            )),
            n = r.map_or("—".to_owned(), |r| r.n.to_string()),
            ratio = m.ratio.map_or("—".to_owned(), |q| format!("{q:.2}×")),
            sentence = escape(&m.sentence),
        );
    }
}

fn metric_table(out: &mut String, id: &str, metrics: &[MetricView]) {
    let _ = write!(
        out,
        r#"<table class="metrics" id="{id}"><thead><tr><th scope="col">metric</th><th scope="col">this session</th><th scope="col">expert median</th><th scope="col">expert range</th><th scope="col">n</th><th scope="col">÷ median</th><th scope="col">in words</th></tr></thead><tbody>"#
    );
    metric_rows(out, metrics);
    out.push_str("</tbody></table>");
}

fn time_chart(
    id: String,
    t: &InstrumentTraces,
    values: &[f32],
    scale: f64,
    y_label: &str,
    from_zero: bool,
) -> String {
    let points = values
        .iter()
        .enumerate()
        .map(|(k, v)| (t.t0_s + k as f64 * t.plot_dt_s, f64::from(*v) * scale))
        .collect();
    render(&Chart {
        id,
        width: 720.0,
        height: 170.0,
        x_label: "time (s, from the recording's start)".into(),
        y_label: y_label.into(),
        lines: vec![Line {
            points,
            class: "you",
        }],
        bands: t.idle_s.iter().map(|b| (b[0], b[1])).collect(),
        equal_scale: false,
        y_from_zero: from_zero,
        dots: Vec::new(),
        x_integer: false,
    })
}

fn path_chart(
    id: String,
    t: &InstrumentTraces,
    expert: Option<&Overlay>,
    axes: (usize, usize),
    x_label: &str,
    y_label: &str,
) -> String {
    let pick = |p: &[f32; 3]| (f64::from(p[axes.0]) * 1e3, f64::from(p[axes.1]) * 1e3);
    let mut lines = Vec::new();
    if let Some(e) = expert {
        lines.push(Line {
            points: e.tip_m.iter().map(pick).collect(),
            class: "expert",
        });
    }
    let mine: Vec<(f64, f64)> = t.tip_m.iter().map(pick).collect();
    let dots = mine
        .first()
        .map(|p| vec![(*p, "start")])
        .unwrap_or_default();
    lines.push(Line {
        points: mine,
        class: "you",
    });
    render(&Chart {
        id,
        width: 355.0,
        height: 300.0,
        x_label: x_label.into(),
        y_label: y_label.into(),
        lines,
        bands: Vec::new(),
        equal_scale: true,
        y_from_zero: false,
        dots,
        x_integer: false,
    })
}

fn progress_section(out: &mut String, progress: &Progress, current_id: &str) {
    let _ = write!(
        out,
        r#"<section class="progress" id="progress"><h2>Progress of {} over {} sessions{}</h2><p class="note">One point per session, oldest first; the ringed point is this session. Lines: left (blue), right (green) or the single instrument.</p><div class="grid">"#,
        escape(&progress.trainee),
        progress.sessions,
        progress
            .task
            .as_deref()
            .map(|t| format!(" of {}", escape(t)))
            .unwrap_or_default()
    );
    for name in PROGRESS_METRICS {
        let series: Vec<_> = progress.series.iter().filter(|s| s.name == *name).collect();
        if series.is_empty() {
            continue;
        }
        let info = metric_info(name);
        let mut lines = Vec::new();
        let mut dots = Vec::new();
        for s in &series {
            let class = match s.role.as_str() {
                "right" => "right",
                _ => "left",
            };
            let points: Vec<(f64, f64)> = s
                .points
                .iter()
                .enumerate()
                .map(|(k, p)| ((k + 1) as f64, p.value.map_or(f64::NAN, |v| v * info.scale)))
                .collect();
            for (p, point) in s.points.iter().zip(&points) {
                if p.session_id == current_id {
                    dots.push((*point, "current"));
                }
            }
            lines.push(Line { points, class });
        }
        let better = match info.direction {
            Direction::Lower => " (lower is better)",
            Direction::Higher => " (higher is better)",
            Direction::Neutral => "",
        };
        let unit = if info.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", info.unit)
        };
        let _ = write!(
            out,
            r#"<figure class="small"><figcaption>{}{}</figcaption>{}</figure>"#,
            escape(info.label),
            better,
            render(&Chart {
                id: format!("progress-{name}"),
                width: 230.0,
                height: 150.0,
                x_label: "session".into(),
                y_label: unit
                    .trim()
                    .trim_matches(|c| c == '(' || c == ')')
                    .to_owned(),
                lines,
                bands: Vec::new(),
                equal_scale: false,
                y_from_zero: false,
                dots,
                x_integer: true,
            })
        );
    }
    out.push_str("</div></section>");
}

/// The whole page.
pub fn page(report: &Report, links: &Links, shared: bool) -> String {
    let s = &report.session;
    let (trainee, task, id) = (&s.trainee, &s.task, &s.id);
    let (started, duration_s, expert) = (s.started_at_us, s.duration_s, s.expert);
    let name_or = |x: &str, placeholder: &str| {
        if x.trim().is_empty() {
            placeholder.to_owned()
        } else {
            escape(x)
        }
    };
    let mut out = String::with_capacity(64 * 1024);
    let _ = write!(
        out,
        r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1"><title>LapTrace report · {trainee_t} · {task_t}</title><style>{STYLE}</style></head><body><main id="report" data-session="{id}">"#,
        trainee_t = name_or(trainee, "no name"),
        task_t = name_or(task, "no task"),
        id = escape(id),
    );
    // The 3-D replay beside the closest expert, when there is one to align with.
    let compare = if report.instruments.iter().any(|i| i.expert.is_some()) {
        let sep = if links.replay.contains('?') { '&' } else { '?' };
        format!(
            r#"<a id="compare-link" href="{}{sep}compare=side">compare in 3-D with the expert</a>"#,
            escape(&links.replay)
        )
    } else {
        String::new()
    };
    let _ = write!(
        out,
        r#"<nav class="controls" id="controls"><a href="{csv}" download>metrics CSV</a><a href="{json}" download>metrics JSON</a><a href="{replay}">open the replay</a>{compare}<span class="hint">print this page (Ctrl+P) for a PDF</span></nav>"#,
        csv = escape(&links.csv),
        json = escape(&links.json),
        replay = escape(&links.replay),
    );
    let _ = write!(
        out,
        r#"<header><h1>Skill report: {trainee} · {task}{badge}</h1><p class="meta">{when} · {dur:.1} s recorded · {n} expert session{plural} of this task as reference{shared}</p></header>"#,
        trainee = name_or(trainee, "no name"),
        task = name_or(task, "no task"),
        badge = if expert {
            r#" <span class="badge">expert reference</span>"#
        } else {
            ""
        },
        when = utc_time(started),
        dur = duration_s,
        n = report.expert_sessions,
        plural = if report.expert_sessions == 1 { "" } else { "s" },
        shared = if shared { " · shared read-only" } else { "" },
    );
    if let Some(e) = &report.error {
        let _ = write!(
            out,
            r#"<p class="error" id="error">No metrics: {}</p>"#,
            escape(e)
        );
    }
    // The headline: what a trainee reads first.
    let headline: Vec<String> = report
        .instruments
        .iter()
        .flat_map(|i| {
            i.metrics
                .iter()
                .filter(|m| {
                    [
                        "task_time_s",
                        "path_length_m",
                        "depth_path_m",
                        "idle_time_s",
                    ]
                    .contains(&m.name.as_str())
                        && m.reference.is_some()
                })
                .map(move |m| {
                    format!(
                        "<li><b>{}:</b> {}</li>",
                        escape(&title_case(&i.role)),
                        escape(&m.sentence)
                    )
                })
        })
        .collect();
    if !headline.is_empty() {
        let _ = write!(
            out,
            r#"<section class="summary"><h2>In short</h2><ul>{}</ul></section>"#,
            headline.join("")
        );
    }
    for inst in &report.instruments {
        let role = escape(&inst.role);
        let _ = write!(
            out,
            r#"<section class="instrument" id="instrument-{role}"><h2>{} instrument <span class="dim">(device {})</span></h2>"#,
            escape(&title_case(&inst.role)),
            inst.device_id
        );
        if let (Some(g), Some(c)) = (&inst.geometry, &inst.calibration) {
            let _ = write!(
                out,
                r#"<p class="note">Tracked with shaft axis {} and {:.0} mm from sensor to tip ({}); pivot calibrated {:.0} ± {:.1} mm from the sensor, ending at {:.1} s; the metrics cover what follows.</p>"#,
                escape(&g.shaft_axis),
                g.sensor_to_tip_m * 1e3,
                escape(&g.source),
                c.sensor_to_pivot_m * 1e3,
                c.sensor_to_pivot_sigma_m * 1e3,
                c.ended_at_s
            );
        }
        if let Some(w) = inst.withdrawals_sentence() {
            let _ = write!(
                out,
                r#"<p class="note" id="withdrawals-{role}" data-withdrawals="{}" data-out-of-port-s="{:.1}">{}</p>"#,
                inst.withdrawals,
                inst.out_of_port_s,
                escape(&w)
            );
        }
        if let Some(e) = &inst.error {
            let _ = write!(
                out,
                r#"<p class="error">No metrics for this instrument: {}</p>"#,
                escape(e)
            );
        }
        if !inst.metrics.is_empty() {
            metric_table(&mut out, &format!("metrics-{role}"), &inst.metrics);
        }
        if let Some(t) = &inst.traces {
            let _ = write!(
                out,
                r#"<figure class="wide"><figcaption>Tip speed and insertion depth over time; grey: idle periods within the task</figcaption>{}{}</figure>"#,
                time_chart(
                    format!("speed-{role}"),
                    t,
                    &t.speed_m_s,
                    1e3,
                    "tip speed (mm/s)",
                    true
                ),
                time_chart(
                    format!("depth-{role}"),
                    t,
                    &t.depth_m,
                    1e3,
                    "depth (mm)",
                    false
                ),
            );
            let legend = match &inst.expert {
                Some(e) => format!(
                    r#"<span class="key you">this session</span> <span class="key expert">closest expert{}, aligned (heading turned {:.0}°; mean distance {})</span>"#,
                    e.trainee
                        .as_deref()
                        .filter(|t| !t.trim().is_empty())
                        .map(|t| format!(" ({})", escape(t)))
                        .unwrap_or_default(),
                    e.heading_rad.to_degrees(),
                    format_value(&metric_info("dtw_distance_m"), e.dtw_distance_m)
                ),
                None => r#"<span class="key you">this session</span> (no expert session of this task to overlay yet)"#.to_owned(),
            };
            let _ = write!(
                out,
                r#"<figure class="paths"><figcaption>Tip path, millimetres from the port: from above and from the side. {legend}</figcaption><div class="pair">{}{}</div></figure>"#,
                path_chart(
                    format!("path-top-{role}"),
                    t,
                    inst.expert.as_ref(),
                    (0, 1),
                    "x (mm)",
                    "y (mm)"
                ),
                path_chart(
                    format!("path-side-{role}"),
                    t,
                    inst.expert.as_ref(),
                    (0, 2),
                    "x (mm)",
                    "z (mm), up"
                ),
            );
        }
        out.push_str("</section>");
    }
    if !report.pair.is_empty() {
        out.push_str(r#"<section class="pair-metrics"><h2>Both hands</h2>"#);
        metric_table(&mut out, "metrics-pair", &report.pair);
        out.push_str("</section>");
    }
    if let Some(p) = report.progress.as_ref().filter(|p| p.sessions > 1) {
        progress_section(&mut out, p, id);
    }
    let _ = write!(
        out,
        r#"<footer><p class="note">{} Metrics computed {}. Ratios are to the median of the expert sessions of the same task; “better” and “worse” follow each metric's direction in the literature, and neutral metrics are shown without a judgement.</p></footer></main></body></html>"#,
        escape(&report.processing),
        utc_time(report.computed_at_us)
    );
    out
}

/// A page that says why there is no report.
pub fn message_page(title: &str, sentence: &str) -> String {
    format!(
        r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><title>LapTrace report · {t}</title><style>{STYLE}</style></head><body><main id="report"><h1>{t}</h1><p class="error" id="error">{s}</p></main></body></html>"#,
        t = escape(title),
        s = escape(sentence)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_dates() {
        assert_eq!(
            escape(r#"<a href="x">O'Neil & co</a>"#),
            "&lt;a href=&quot;x&quot;&gt;O&#39;Neil &amp; co&lt;/a&gt;"
        );
        assert_eq!(utc_time(0), "1970-01-01 00:00 UTC");
        assert_eq!(
            utc_time(1_709_164_800_000_000 + 3_723_000_000),
            "2024-02-29 01:02 UTC"
        );
    }
}
