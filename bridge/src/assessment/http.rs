//! The assessment routes (docs/SESSIONS-API.md, "Assessment"): the report's data, the
//! metrics exports, a trainee's progress, the report page, and their share-link variants.
//!
//! Access follows the session API: reads need no token (writes do, beyond loopback, and
//! there are none here); a share link opens its one session's report, without the notes,
//! the other sessions' names and ids, or the trainee's progress over sessions that were
//! not shared.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;

use super::{
    build_report, experts_key, progress, AssessError, Assessment, Comparison, InstrumentTraces,
    MetricView, Progress, Reference, Report, Viewer, ASSESSMENT_VERSION,
};
use crate::http::visible::Visible;
use crate::http::{AppError, AppState};
use crate::report::{self, Links};
use crate::store::ids::SessionId;
use crate::store::recorder::now_us;
use crate::store::sessions::Sessions;
use crate::store::{Session, MAX_NAME_CHARS};

/// How long a page waits for metrics still being computed before it says so.
const PAGE_WAIT: Duration = Duration::from_secs(120);

impl From<AssessError> for AppError {
    fn from(e: AssessError) -> Self {
        match e {
            AssessError::NotFound => Self::NotFound("no such session".into()),
            AssessError::StillOpen(_) => Self::Conflict(e.to_string()),
            AssessError::Library(_) | AssessError::Stopped => Self::Internal(e.to_string()),
        }
    }
}

fn sessions(state: &AppState) -> Result<Arc<Sessions>, AppError> {
    state.sessions.clone().ok_or(AppError::NoDataDir)
}

fn json_error(e: serde_json::Error) -> AppError {
    AppError::Internal(format!("stored metrics are unreadable: {e}"))
}

/// The report of `session` for `viewer`, computing its metrics first if they are missing.
pub(crate) async fn report_of(
    sessions: &Arc<Sessions>,
    session: Session,
    viewer: Viewer,
) -> Result<Report, AppError> {
    if session.ended_at_us.is_none() {
        return Err(AssessError::StillOpen(session.id).into());
    }
    // Metrics, then the comparison with the task's experts, both computed (if at all) on
    // the assessor's one thread: a report only reads what is stored.
    sessions.assessor().ensure(&session.id).await?;
    let id = session.id.clone();
    let task = session.task.clone();
    let trainee = session.trainee.clone();
    let lab = viewer == Viewer::Lab;
    let read = {
        let (id, task) = (id.clone(), task.clone());
        move |lib: &crate::store::Library| {
            let experts = lib.expert_assessments(&task, &id, ASSESSMENT_VERSION)?;
            let comparison = lib.comparison(&id)?;
            Ok((experts, comparison))
        }
    };
    let (mut experts, mut comparison) = sessions.db(read.clone()).await?;
    if comparison
        .as_ref()
        .is_none_or(|(key, _)| *key != experts_key(&experts))
    {
        sessions.assessor().ensure_comparison(&id).await?;
        (experts, comparison) = sessions.db(read).await?;
    }
    let (stored, traces, history) = sessions
        .db(move |lib| {
            let stored = lib.assessment(&id)?;
            let traces = lib.assessment_traces(&id)?;
            let history = if lab && !trainee.trim().is_empty() {
                lib.trainee_assessments(&trainee, Some(&task), ASSESSMENT_VERSION)?
            } else {
                Vec::new()
            };
            Ok((stored, traces, history))
        })
        .await?;
    let stored = stored.ok_or(AssessError::NotFound)?;
    let session_view = session.view(now_us(), lab);
    tokio::task::spawn_blocking(move || {
        let assessment: Assessment =
            serde_json::from_str(&stored.metrics_json).map_err(json_error)?;
        let traces: Vec<(u8, InstrumentTraces)> = match traces {
            Some(t) => serde_json::from_str(&t).map_err(json_error)?,
            None => Vec::new(),
        };
        let assessment = assessment.join(traces);
        let comparison: Comparison = match comparison {
            Some((_, json)) => serde_json::from_str(&json).map_err(json_error)?,
            None => Comparison::default(),
        };
        let progress = (!history.is_empty())
            .then(|| progress(&session.trainee, Some(&session.task), &history));
        Ok(build_report(
            session_view,
            &assessment,
            &experts,
            &comparison,
            progress,
            viewer,
        ))
    })
    .await
    .map_err(|e| AppError::Internal(format!("building the report: {e}")))?
}

/// `GET /api/sessions/{id}/assessment`, `GET /api/shared/{token}/assessment`
pub(crate) async fn assessment(visible: Visible) -> Result<Json<Report>, AppError> {
    let viewer = visible.viewer();
    Ok(Json(
        report_of(&visible.sessions, visible.session, viewer).await?,
    ))
}

fn attachment(
    body: impl IntoResponse,
    id: &SessionId,
    extension: &str,
    content_type: &str,
) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type.to_owned()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"laptrace-{id}-metrics.{extension}\""),
            ),
            (header::CACHE_CONTROL, "no-cache".to_owned()),
        ],
        body,
    )
        .into_response()
}

/// The header of `metrics.csv`.
pub const METRICS_CSV_HEADER: &str = "session_id,trainee,task,expert,instrument,device_id,metric,value,expert_median,expert_min,expert_max,expert_n,ratio_to_expert_median,verdict";

/// A text field of the CSV: quoted when it holds a comma, a quote or a line break. One that
/// a spreadsheet would run as a formula (starting with `=`, `+`, `-`, `@`, a tab or a
/// carriage return) gets a leading `'` and quotes, as OWASP's "CSV Injection" advises.
pub fn csv_field(s: &str) -> String {
    let formula = s.starts_with(['=', '+', '-', '@', '\t', '\r']);
    if formula {
        format!("\"'{}\"", s.replace('"', "\"\""))
    } else if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

fn number(x: Option<f64>) -> String {
    x.filter(|v| v.is_finite())
        .map_or(String::new(), |v| format!("{v}"))
}

/// The metrics of `report`, one row per instrument and metric (the pair's as instrument
/// `pair`), SI units as the names say; `.` decimal, `\n` line ends. Each instrument with
/// metrics also has a row `withdrawals` (times out of the port) and `out_of_port_s` (the
/// time out, left out of the metrics), with no reference.
pub fn metrics_csv(report: &Report) -> String {
    let s = &report.session;
    let prefix = format!(
        "{},{},{},{}",
        csv_field(&s.id),
        csv_field(&s.trainee),
        csv_field(&s.task),
        u8::from(s.expert)
    );
    let mut out = String::from(METRICS_CSV_HEADER);
    out.push('\n');
    // (instrument, device, metric, value, reference, ratio, verdict)
    type Row<'a> = (
        &'a str,
        Option<u8>,
        &'a str,
        Option<f64>,
        Option<&'a Reference>,
        Option<f64>,
        Option<&'static str>,
    );
    fn metric<'a>(role: &'a str, device: Option<u8>, m: &'a MetricView) -> Row<'a> {
        (
            role,
            device,
            m.name.as_str(),
            m.value,
            m.reference.as_ref(),
            m.ratio,
            m.verdict,
        )
    }
    let mut rows: Vec<Row> = Vec::new();
    for i in &report.instruments {
        let (role, device) = (i.role.as_str(), Some(i.device_id));
        rows.extend(i.metrics.iter().map(|m| metric(role, device, m)));
        if i.error.is_none() {
            let withdrawals = Some(f64::from(i.withdrawals));
            rows.push((role, device, "withdrawals", withdrawals, None, None, None));
            let out_s = Some(i.out_of_port_s);
            rows.push((role, device, "out_of_port_s", out_s, None, None, None));
        }
    }
    rows.extend(report.pair.iter().map(|m| metric("pair", None, m)));
    for (role, device, name, value, r, ratio, verdict) in rows {
        out.push_str(&format!(
            "{prefix},{},{},{},{},{},{},{},{},{},{}\n",
            csv_field(role),
            device.map_or(String::new(), |d| d.to_string()),
            name,
            number(value),
            number(r.map(|r| r.median)),
            number(r.map(|r| r.min)),
            number(r.map(|r| r.max)),
            r.map_or(String::new(), |r| r.n.to_string()),
            number(ratio),
            verdict.unwrap_or(""),
        ));
    }
    out
}

/// The report without what only the plots need (the traces and the overlaid path).
pub fn metrics_json(mut report: Report) -> Report {
    for i in &mut report.instruments {
        i.traces = None;
        if let Some(e) = &mut i.expert {
            e.tip_m.clear();
            e.time_s.clear();
        }
    }
    report
}

fn csv_response(report: &Report, id: &SessionId) -> Response {
    attachment(metrics_csv(report), id, "csv", "text/csv; charset=utf-8")
}

fn json_response(report: Report, id: &SessionId) -> Result<Response, AppError> {
    let text = serde_json::to_vec_pretty(&metrics_json(report))
        .map_err(|e| AppError::Internal(format!("metrics of {id}: {e}")))?;
    Ok(attachment(text, id, "json", "application/json"))
}

/// The report of `visible` and its session's id.
async fn report_with_id(visible: Visible) -> Result<(Report, SessionId), AppError> {
    let viewer = visible.viewer();
    let id = visible.session.id.clone();
    Ok((
        report_of(&visible.sessions, visible.session, viewer).await?,
        id,
    ))
}

/// `GET /api/sessions/{id}/metrics.csv`, `GET /api/shared/{token}/metrics.csv`
pub(crate) async fn csv(visible: Visible) -> Result<Response, AppError> {
    let (report, id) = report_with_id(visible).await?;
    Ok(csv_response(&report, &id))
}

/// `GET /api/sessions/{id}/metrics.json`, `GET /api/shared/{token}/metrics.json`
pub(crate) async fn json(visible: Visible) -> Result<Response, AppError> {
    let (report, id) = report_with_id(visible).await?;
    json_response(report, &id)
}

/// The query of `GET /api/trainees/{name}/progress`.
#[derive(Debug, Default, Deserialize)]
pub(crate) struct ProgressQuery {
    task: Option<String>,
}

/// `GET /api/trainees/{name}/progress?task=…`
pub(crate) async fn trainee_progress(
    State(state): State<AppState>,
    Path(name): Path<String>,
    query: Result<Query<ProgressQuery>, QueryRejection>,
) -> Result<Json<Progress>, AppError> {
    let sessions = sessions(&state)?;
    let Query(query) = query.map_err(|e| AppError::BadRequest(e.body_text()))?;
    let name = name.trim().to_owned();
    if name.is_empty() || name.chars().count() > MAX_NAME_CHARS {
        return Err(AppError::BadRequest(format!(
            "give the trainee's name (1 to {MAX_NAME_CHARS} characters) as it was recorded"
        )));
    }
    let task = query.task.filter(|t| !t.trim().is_empty());
    let (trainee, task_for_db) = (name.clone(), task.clone());
    let history = sessions
        .db(move |lib| {
            lib.trainee_assessments(&trainee, task_for_db.as_deref(), ASSESSMENT_VERSION)
        })
        .await?;
    Ok(Json(progress(&name, task.as_deref(), &history)))
}

fn html(status: StatusCode, body: String) -> Response {
    (
        status,
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

fn error_page(e: AppError) -> Response {
    let (status, title, sentence) = match e {
        AppError::NotFound(_) => (
            StatusCode::NOT_FOUND,
            "No such report",
            "There is no such session, or the share link was revoked.".to_owned(),
        ),
        AppError::Conflict(why) => (StatusCode::CONFLICT, "Still recording", why),
        AppError::NoDataDir => (
            StatusCode::SERVICE_UNAVAILABLE,
            "Recording is off",
            "Start the bridge with --data-dir to record sessions.".to_owned(),
        ),
        other => {
            let response = other.into_response();
            return html(
                response.status(),
                report::message_page(
                    "Report failed",
                    "The bridge could not build this report; its log says why.",
                ),
            );
        }
    };
    html(status, report::message_page(title, &sentence))
}

/// `GET /report/{id}`, `GET /s/{token}/report`: the report page, its links going the way
/// the page was reached.
pub(crate) async fn page(visible: Result<Visible, AppError>) -> Response {
    let visible = match visible {
        Ok(v) => v,
        Err(e) => return error_page(e),
    };
    let viewer = visible.viewer();
    let api = visible.api_base();
    let links = Links {
        csv: format!("{api}/metrics.csv"),
        json: format!("{api}/metrics.json"),
        replay: visible.replay_url(),
    };
    match tokio::time::timeout(
        PAGE_WAIT,
        report_of(&visible.sessions, visible.session, viewer),
    )
    .await
    {
        Ok(Ok(r)) => html(StatusCode::OK, report::page(&r, &links, viewer == Viewer::Shared)),
        Ok(Err(e)) => error_page(e),
        Err(_) => html(
            StatusCode::SERVICE_UNAVAILABLE,
            report::message_page(
                "Metrics still being computed",
                "The bridge is still computing this session's metrics (older sessions are done first after an upgrade); reload this page in a minute.",
            ),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::csv_field;

    #[test]
    fn csv_cells_that_a_spreadsheet_would_run_are_neutralised() {
        assert_eq!(csv_field("Ann"), "Ann");
        assert_eq!(csv_field("O'Neil, Ann"), "\"O'Neil, Ann\"");
        assert_eq!(csv_field("=HYPERLINK(\"x\")"), "\"'=HYPERLINK(\"\"x\"\")\"");
        for cell in ["+1", "-2+3", "@SUM(A1)", "\tx", "\rx"] {
            let out = csv_field(cell);
            assert!(out.starts_with("\"'"), "{cell:?} → {out:?}");
        }
        assert_eq!(csv_field("a-b"), "a-b");
    }
}
