//! Loading a replay: the session's details, its raw recording and the aligned experts
//! fetched at once, the recording tracked with `core` in pieces (the page stays responsive
//! and shows progress), and the results left in an [`Inbox`] that the view empties on its
//! next frame. It runs from the page's first moment, while the GPU starts.

use std::cell::RefCell;
use std::rc::Rc;

use crate::app::api::{self, ApiError};
use crate::app::{dom, instruments};
use crate::compare::{experts_of, AssessmentAnswer, ExpertPath};
use crate::replay::{Recording, RecordingBuilder};
use crate::route::ReplaySource;
use crate::sessions::Session;

/// Bytes fed to the tracker between checks of the time budget.
const PIECE_BYTES: usize = 64 * 1024;
/// Longest stretch of tracking before the page gets to paint (ms).
const TRACKING_BUDGET_MS: f64 = 40.0;

/// What the loading task has for the view: it runs from the page's first moment, while the
/// GPU starts, and the view takes its results on the next frame.
#[derive(Debug, Default)]
pub struct Inbox {
    pub session: Option<Session>,
    pub progress: Option<u8>,
    pub outcome: Option<Result<Recording, ApiError>>,
    /// The aligned experts, or why there are none.
    pub experts: Option<Result<Vec<ExpertPath>, String>>,
}

/// Starts fetching and tracking the replay of `source` now; the view takes the results
/// from the returned inbox.
pub fn start_loading(source: ReplaySource) -> Rc<RefCell<Inbox>> {
    let inbox = Rc::new(RefCell::new(Inbox::default()));
    wasm_bindgen_futures::spawn_local({
        let inbox = Rc::clone(&inbox);
        let source = source.clone();
        async move {
            let outcome = load(&inbox, &source).await;
            inbox.borrow_mut().outcome = Some(outcome);
        }
    });
    wasm_bindgen_futures::spawn_local({
        let inbox = Rc::clone(&inbox);
        async move {
            let experts = load_experts(&source).await;
            inbox.borrow_mut().experts = Some(experts);
        }
    });
    inbox
}

/// The experts the bridge aligned this session with, or why there are none.
async fn load_experts(source: &ReplaySource) -> Result<Vec<ExpertPath>, String> {
    let answer = async {
        let response = api::response(api::start("GET", &source.assessment_url(), None)?).await?;
        api::json_of::<AssessmentAnswer>(&response).await
    };
    match answer.await {
        Ok(answer) => experts_of(answer),
        Err(error) => Err(format!("no expert comparison: {}", error.message)),
    }
}

async fn load(inbox: &Rc<RefCell<Inbox>>, source: &ReplaySource) -> Result<Recording, ApiError> {
    // Both requests start now; the recording downloads while the details are read.
    let meta = api::start("GET", &source.meta_url(), None);
    let raw = api::start("GET", &source.raw_url(), None);
    let meta = api::response(meta?).await?;
    let session: Session = api::json_of(&meta).await?;
    // Each device as the session recorded it, else as this browser remembers it.
    let book = session.settings_book(instruments::remembered());
    inbox.borrow_mut().session = Some(session);
    let raw = api::response(raw?).await?;
    let bytes = api::bytes_of(&raw).await?;
    let fetched_ms = dom::now_ms();

    let mut builder = RecordingBuilder::new(book);
    let mut slice_start_ms = dom::now_ms();
    let mut done = 0;
    for piece in bytes.chunks(PIECE_BYTES) {
        builder.push(piece);
        done += piece.len();
        if dom::now_ms() - slice_start_ms > TRACKING_BUDGET_MS {
            inbox.borrow_mut().progress = Some((done * 100 / bytes.len().max(1)) as u8);
            dom::next_task().await;
            slice_start_ms = dom::now_ms();
        }
    }
    let recording = builder.finish();
    let tracked_ms = dom::now_ms();
    web_sys::console::info_1(
        &format!(
            "LapTrace replay: {} bytes fetched {fetched_ms:.0} ms after the page opened; {} \
             samples tracked ({} tracker) in {:.0} ms; {} path points",
            bytes.len(),
            recording.stats.samples,
            recording.tracker,
            tracked_ms - fetched_ms,
            recording.point_count()
        )
        .into(),
    );
    if let Some(canvas) = dom::document().and_then(|d| d.get_element_by_id("view")) {
        let _ = canvas.set_attribute("data-replay-fetched-ms", &format!("{fetched_ms:.0}"));
        let _ = canvas.set_attribute("data-replay-tracked-ms", &format!("{tracked_ms:.0}"));
    }
    Ok(recording)
}
