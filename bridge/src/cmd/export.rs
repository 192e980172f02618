//! `laptrace export SESSION --format csv|json|raw|mcap [--data-dir DIR] [--out FILE]`.

use std::io::{Read as _, Write as _};
use std::path::Path;

use anyhow::{bail, Context as _};

use crate::cmd::cli::ExportArgs;
use crate::cmd::{config, progress};
use crate::export::{self, Format};
use crate::store::ids::SessionId;
use crate::store::recorder::now_us;
use crate::store::{Library, LIBRARY_FILE};

/// Runs the export; the library is opened read-only, so `laptrace serve` may be recording.
pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    let data_dir = config::export_data_dir(args)?;
    if !data_dir.join(LIBRARY_FILE).is_file() {
        bail!(
            "no session library at {}; is {} the folder `laptrace serve --data-dir` records into?",
            data_dir.join(LIBRARY_FILE).display(),
            data_dir.display()
        );
    }
    let library = Library::open_read_only(&data_dir)?;
    let id = resolve(&library, &args.session, &data_dir)?;
    let session = library
        .get(&id)?
        .with_context(|| format!("session {id} is gone from the library"))?;
    let raw_path = library.raw_path(&id);
    let cannot = || format!("cannot read the recording {}", raw_path.display());
    let file = std::fs::File::open(&raw_path).with_context(cannot)?;
    let reading = progress::bytes(
        file.metadata().map_or(0, |m| m.len()),
        &format!("reading session {id}"),
    );
    let mut raw = Vec::new();
    reading
        .wrap_read(file)
        .read_to_end(&mut raw)
        .with_context(cannot)?;
    reading.finish_and_clear();
    let raw_len = raw.len() as u64;
    let tracking = |what: &str| progress::bytes(raw_len, what);
    let bytes = match args.format {
        Format::Raw => raw,
        Format::Csv => {
            let bar = tracking("tracking for the CSV");
            let csv = export::csv(&raw, &mut |n| bar.inc(n as u64));
            bar.finish_and_clear();
            csv
        }
        Format::Mcap => {
            let metrics = library.assessment(&id)?.map(|a| a.metrics_json);
            let bar = tracking("tracking for the MCAP");
            let mcap = crate::export::mcap::mcap(
                &session,
                &raw,
                metrics.as_deref(),
                &crate::tracking::TrackingConfig::default(),
                &mut |n| bar.inc(n as u64),
            )
            .map_err(|e| anyhow::anyhow!("writing the MCAP of session {id}: {e}"))?;
            bar.finish_and_clear();
            mcap
        }
        Format::Json => {
            let summing = progress::spinner("summarising the recording");
            let mut text =
                serde_json::to_vec_pretty(&export::json(&session, raw.as_slice(), now_us())?)?;
            summing.finish_and_clear();
            text.push(b'\n');
            text
        }
    };
    match &args.out {
        Some(out) => {
            crate::out_file::write_atomically(out, &bytes)?;
            eprintln!("wrote {} bytes to {}", bytes.len(), out.display());
        }
        None => {
            let mut stdout = std::io::stdout().lock();
            stdout
                .write_all(&bytes)
                .and_then(|()| stdout.flush())
                .context("writing to standard output")?;
        }
    }
    Ok(())
}

/// A full id, or a unique prefix of one.
fn resolve(library: &Library, given: &str, data_dir: &Path) -> anyhow::Result<SessionId> {
    if let Some(id) = SessionId::parse(given) {
        if library.get(&id)?.is_some() {
            return Ok(id);
        }
    }
    let matches = if given.len() >= 4 {
        library.ids_with_prefix(given)?
    } else {
        Vec::new()
    };
    match matches.as_slice() {
        [one] => Ok(one.clone()),
        [] => bail!(
            "no session {given:?} in {}; give its id as the session list shows it (GET /api/sessions), or at least its first 4 characters",
            data_dir.join(LIBRARY_FILE).display()
        ),
        many => bail!(
            "{given:?} is the start of {} sessions ({}); give more characters",
            many.len(),
            many.iter().map(SessionId::as_str).collect::<Vec<_>>().join(", ")
        ),
    }
}
