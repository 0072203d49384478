//! Why the server refused a request: one typed error per refusal, each
//! with its HTTP status and the stable code the page acts on
//! ([`ErrorBody::error`]). Handlers return `Result<Response, ApiError>`;
//! the body is built here, once.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;

use super::protocol::{ErrorBody, InvalidRequest};
use crate::experiment::definition::ParticipantField;
use crate::experiment::open::OpenError;
use crate::experiment::trial::ScreenTooSmall;

/// A refused request.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// 404 `not_found`: no such page, image or file.
    #[error("{0}")]
    NotFound(&'static str),
    /// 404 `closed`: the study takes participants by invitation only.
    #[error("this study takes participants by invitation only")]
    Closed,
    /// 404 `unknown_token`: the link is not one of this study's.
    #[error("this link is not valid for this study")]
    UnknownToken,
    /// 400 `bad_request`: the request breaks the protocol.
    #[error("{0}")]
    BadRequest(String),
    /// 429 `rate`: too many requests.
    #[error("{0}")]
    RateLimited(&'static str),
    /// 409 `duplicate`: this recruitment id enrolled already.
    #[error("{0}")]
    Duplicate(String),
    /// 409 `other_tab`: the study is open in another tab.
    #[error("{0}")]
    OtherTab(&'static str),
    /// 409 `run_gone`: the run ended; the page reopens the session.
    #[error("{0}")]
    RunGone(&'static str),
    /// 409 `gap`: events are missing before this batch.
    #[error("{message}")]
    Gap {
        /// What was wrong.
        message: String,
        /// The next event number expected.
        next_seq: u64,
    },
    /// 422 `too_small`: the screen cannot show the stimuli.
    #[error("{0}. Use a larger screen, or a fullscreen window.")]
    TooSmall(ScreenTooSmall),
    /// 422 `participant_fields`: ask for these fields, then open again.
    #[error("{message}")]
    ParticipantFields {
        /// What is missing or wrong (empty on the first ask).
        message: String,
        /// The experiment's fields.
        fields: Vec<ParticipantField>,
    },
    /// 413 `budget`: the participant sent or wrote all the study records
    /// of one participant (`serve --participant-budget-mib`,
    /// `--participant-budget-events`); the page stops with the message.
    #[error("{0}")]
    OverBudget(String),
    /// 401 `unauthorised`: the admin routes need the admin token.
    #[error("the data needs the admin token (Authorization: Bearer …)")]
    Unauthorised,
    /// 500 `server`: something failed on the server; logged with its cause.
    #[error("{context} failed on the server; try again")]
    Server {
        /// What was being done.
        context: &'static str,
        /// The cause, for the server's log only.
        cause: String,
    },
}

impl ApiError {
    /// A server-side failure while doing `context`.
    pub fn server(context: &'static str, cause: &dyn std::fmt::Display) -> ApiError {
        ApiError::Server {
            context,
            cause: cause.to_string(),
        }
    }

    /// The status and the code of the body.
    fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            ApiError::NotFound(_) => (StatusCode::NOT_FOUND, "not_found"),
            ApiError::Closed => (StatusCode::NOT_FOUND, "closed"),
            ApiError::UnknownToken => (StatusCode::NOT_FOUND, "unknown_token"),
            ApiError::BadRequest(_) => (StatusCode::BAD_REQUEST, "bad_request"),
            ApiError::RateLimited(_) => (StatusCode::TOO_MANY_REQUESTS, "rate"),
            ApiError::Duplicate(_) => (StatusCode::CONFLICT, "duplicate"),
            ApiError::OtherTab(_) => (StatusCode::CONFLICT, "other_tab"),
            ApiError::RunGone(_) => (StatusCode::CONFLICT, "run_gone"),
            ApiError::Gap { .. } => (StatusCode::CONFLICT, "gap"),
            ApiError::TooSmall(_) => (StatusCode::UNPROCESSABLE_ENTITY, "too_small"),
            ApiError::ParticipantFields { .. } => {
                (StatusCode::UNPROCESSABLE_ENTITY, "participant_fields")
            }
            ApiError::OverBudget(_) => (StatusCode::PAYLOAD_TOO_LARGE, "budget"),
            ApiError::Unauthorised => (StatusCode::UNAUTHORIZED, "unauthorised"),
            ApiError::Server { .. } => (StatusCode::INTERNAL_SERVER_ERROR, "server"),
        }
    }
}

impl From<InvalidRequest> for ApiError {
    fn from(e: InvalidRequest) -> ApiError {
        ApiError::BadRequest(e.to_string())
    }
}

impl From<OpenError> for ApiError {
    fn from(e: OpenError) -> ApiError {
        match e {
            OpenError::Screen(e) => ApiError::TooSmall(e),
            OpenError::Session(e) => ApiError::server("opening the session", &e),
            // The data folder gave this participant's id to someone else
            // too: the experimenter must look (the log says who).
            OpenError::Subject(e) => ApiError::server("opening the session", &e),
        }
    }
}

impl From<tokio::task::JoinError> for ApiError {
    fn from(e: tokio::task::JoinError) -> ApiError {
        ApiError::server("handling the request", &e)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Server { context, cause } = &self {
            eprintln!("texsearch serve: {context}: {cause}");
        }
        let (status, code) = self.status_and_code();
        let message = self.to_string();
        let (next_seq, fields) = match self {
            ApiError::Gap { next_seq, .. } => (Some(next_seq), Vec::new()),
            ApiError::ParticipantFields { fields, .. } => (None, fields),
            _ => (None, Vec::new()),
        };
        let body = ErrorBody {
            error: code.into(),
            message,
            next_seq,
            fields,
            link: None,
            too_small: None,
        };
        (status, Json(body)).into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_server_failure_tells_the_page_what_failed_but_not_why() {
        let e = ApiError::server("recording events", &"No space left on device (os error 28)");
        let response = e.into_response();
        assert_eq!(response.status(), StatusCode::INTERNAL_SERVER_ERROR);
        let body = axum::body::to_bytes(response.into_body(), 1 << 16)
            .await
            .unwrap();
        let body: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(body["error"], "server");
        assert_eq!(
            body["message"],
            "recording events failed on the server; try again"
        );
        assert!(!body.to_string().contains("No space"));
    }

    #[test]
    fn each_refusal_has_its_status_and_code() {
        let cases = [
            (ApiError::Closed, 404, "closed"),
            (ApiError::UnknownToken, 404, "unknown_token"),
            (ApiError::RunGone("x"), 409, "run_gone"),
            (
                ApiError::Gap {
                    message: "x".into(),
                    next_seq: 3,
                },
                409,
                "gap",
            ),
            (
                ApiError::TooSmall(ScreenTooSmall {
                    screen_width_px: 300,
                    screen_height_px: 200,
                    stimulus_width_px: 320,
                    stimulus_height_px: 240,
                }),
                422,
                "too_small",
            ),
            (ApiError::Unauthorised, 401, "unauthorised"),
            (ApiError::OverBudget("x".into()), 413, "budget"),
        ];
        for (e, status, code) in cases {
            let (s, c) = e.status_and_code();
            assert_eq!((s.as_u16(), c), (status, code), "{e:?}");
        }
    }
}
