//! The session a request may see, and how it was reached: by its id on the lab's routes
//! (`/api/sessions/{id}/…`, `/report/{id}`) or by a share link's token (`/api/shared/{token}/…`,
//! `/s/{token}/report`). One extractor, so that each read route has one handler for both,
//! and the path is validated in one place.

use std::collections::HashMap;
use std::sync::Arc;

use axum::extract::{FromRequestParts, Path};
use axum::http::request::Parts;

use crate::assessment::Viewer;
use crate::http::{AppError, AppState};
use crate::store::ids::{SessionId, Token};
use crate::store::sessions::Sessions;
use crate::store::{Session, SessionView};

/// How a [`Visible`] session was reached.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Via {
    /// The lab's own routes: everything about the session.
    Lab,
    /// A share link: this session only, without its notes.
    Share(Token),
}

/// The session named by the request's `{id}` or `{token}` path parameter.
#[derive(Debug)]
pub(crate) struct Visible {
    pub sessions: Arc<Sessions>,
    pub session: Session,
    pub via: Via,
}

impl Visible {
    /// Who reads: the lab or a share link's holder.
    pub fn viewer(&self) -> Viewer {
        match self.via {
            Via::Lab => Viewer::Lab,
            Via::Share(_) => Viewer::Shared,
        }
    }

    /// The API prefix of this session as it was reached (`/api/sessions/ID` or
    /// `/api/shared/TOKEN`), for the links a page gives.
    pub fn api_base(&self) -> String {
        match &self.via {
            Via::Lab => format!("/api/sessions/{}", self.session.id),
            Via::Share(token) => format!("/api/shared/{}", token.as_str()),
        }
    }

    /// The replay of this session as it was reached.
    pub fn replay_url(&self) -> String {
        match &self.via {
            Via::Lab => format!("/?session={}", self.session.id),
            Via::Share(token) => format!("/s/{}", token.as_str()),
        }
    }

    /// The session as this viewer may see it (the notes only for the lab).
    pub fn session_view(&self, now_us: u64) -> SessionView {
        self.session.view(now_us, self.via == Via::Lab)
    }
}

impl FromRequestParts<AppState> for Visible {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, AppError> {
        let sessions = state.sessions.clone().ok_or(AppError::NoDataDir)?;
        let Path(params) = Path::<HashMap<String, String>>::from_request_parts(parts, state)
            .await
            .map_err(|_| AppError::NotFound("no such session or share link".into()))?;
        if let Some(id) = params.get("id") {
            let id =
                SessionId::parse(id).ok_or_else(|| AppError::NotFound("no such session".into()))?;
            let session = sessions.get(&id).await?;
            return Ok(Self {
                sessions,
                session,
                via: Via::Lab,
            });
        }
        if let Some(token) = params.get("token") {
            let token = Token::parse(token)
                .ok_or_else(|| AppError::NotFound("no such share link".into()))?;
            let session = sessions.shared(&token).await?;
            return Ok(Self {
                sessions,
                session,
                via: Via::Share(token),
            });
        }
        Err(AppError::Internal(format!(
            "route {} names neither {{id}} nor {{token}}",
            parts.uri.path()
        )))
    }
}
