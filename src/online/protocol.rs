//! The messages between the browser client and the server, and the bounds
//! every one of them is checked against.
//!
//! The client talks JSON over three POST endpoints: `/api/enrol` (open
//! enrolment), `/api/open` (start or resume a run, one per page load) and
//! `/api/events` (a batch of timestamped events). Events are numbered from 0
//! within a run by their position in the stream; a batch says the number of
//! its first event, so a resent batch is recognised and acknowledged
//! without being applied twice.
//!
//! Every time is a `performance.now()` reading of the page, in milliseconds
//! (rAF callback times for frames, `Event.timeStamp` for input), so a run's
//! clock is the page's clock. Coordinates are device pixels of the canvas.
//!
//! Nothing here does I/O; [`validate_batch`] is a pure check of a batch
//! against the run's state.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::experiment::trial::{Key, Rect, ScreenInput, ScreenTooSmall};

/// Largest request body accepted, bytes.
pub const MAX_BODY_BYTES: usize = 256 * 1024;
/// Most events in one batch.
pub const MAX_EVENTS_PER_BATCH: usize = 2_000;
/// Most events in one run (about ten hours of 240 Hz frames).
pub const MAX_EVENTS_PER_RUN: u64 = 10_000_000;
/// Latest time accepted, ms since the page loaded (7 days).
pub const MAX_TIME_MS: f64 = 7.0 * 24.0 * 3600.0 * 1000.0;
/// Longest string field (user agent, tab id, screen id), bytes.
pub const MAX_TEXT_BYTES: usize = 512;
/// Largest canvas side accepted, device pixels.
pub const MAX_CANVAS_PX: u32 = 16_384;
/// How far outside the canvas a pointer coordinate may lie, device pixels
/// (pointer events at the very edge may report a fraction beyond it).
pub const COORDINATE_SLACK_PX: f64 = 2.0;
/// Most recruitment parameters recorded per participant.
pub const MAX_ID_PARAMS: usize = 16;

/// What the client tells the server about the browser and the display.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClientInfo {
    /// `navigator.userAgent`.
    pub user_agent: String,
    /// `screen.width`, CSS pixels.
    pub screen_width_css: f64,
    /// `screen.height`, CSS pixels.
    pub screen_height_css: f64,
    /// `window.devicePixelRatio`.
    pub device_pixel_ratio: f64,
    /// The canvas in device pixels: the run's screen width.
    pub canvas_width_px: u32,
    /// The canvas in device pixels: the run's screen height.
    pub canvas_height_px: u32,
    /// Refresh rate estimated from the median rAF interval before the run.
    pub refresh_hz: f64,
    /// Whether the page is in fullscreen (Fullscreen API).
    pub fullscreen: bool,
}

/// `POST /api/enrol`: the open enrolment link was followed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnrolRequest {
    /// The link's query parameters (only the recruitment ones are kept).
    pub params: BTreeMap<String, String>,
}

/// The answer to an enrolment: the participant's own link token.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnrolResponse {
    /// The participant's token (their link is `/s/<token>`).
    pub token: String,
}

/// `POST /api/open`: a page (re)opens the participant's session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenRequest {
    /// The participant's token.
    pub token: String,
    /// A random id of the browser tab (kept across reloads of that tab).
    pub tab: String,
    /// The browser and display.
    pub client: ClientInfo,
}

/// How the client draws things that are not pictures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClientConfig {
    /// Grey level around the stimulus and of the calibration screen.
    pub background_grey: u8,
    /// Grey level of text and of the calibration dot.
    pub ink_grey: u8,
    /// Radius of the calibration dot, device pixels.
    pub dot_radius_px: f64,
    /// A calibration click at most this far from the centre is accepted.
    pub click_tolerance_px: f64,
    /// Where the stimulus is drawn, device pixels.
    pub stimulus_rect: Rect,
    /// Stimulus width in its own pixels.
    pub stimulus_width_px: u32,
    /// Stimulus height in its own pixels.
    pub stimulus_height_px: u32,
}

/// What the client shows. Generic pages, so that new screens of the
/// experiment's flow need no new client code.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum View {
    /// A page of text (instructions, consent, a break, the pause).
    Text {
        /// Optional heading.
        title: Option<String>,
        /// Paragraphs.
        paragraphs: Vec<String>,
        /// The text as Markdown blocks (the consent text, whose
        /// `paragraphs` are then its parts as plain text): when present,
        /// the client shows these instead of the paragraphs, building a
        /// heading, paragraph or list item of each, with its emphasis,
        /// from text nodes.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        blocks: Vec<crate::experiment::markdown::Block>,
        /// Buttons under the text, each sending a key (consent: agree,
        /// decline, scroll; the pause: go on, stop).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        buttons: Vec<Button>,
    },
    /// A page with an image and text (e.g. a target preview).
    Image {
        /// Image file of the stimulus set, or a route of the server
        /// (starting with `/`: the experiment's own preview image).
        image: String,
        /// Paragraphs under it.
        paragraphs: Vec<String>,
    },
    /// The calibration dot at the centre.
    Calibration {
        /// 1-based trial number.
        trial: usize,
    },
    /// A stimulus.
    Stimulus {
        /// 1-based trial number.
        trial: usize,
        /// Image file of the stimulus set.
        image: String,
    },
    /// The participant fields as a form (after consent): the page sends
    /// the values typed as a [`ClientEvent::Fields`] event.
    Form {
        /// Its heading.
        title: String,
        /// The experiment's `[participant] fields`.
        fields: Vec<crate::experiment::definition::ParticipantField>,
        /// What was wrong with the values sent last (absent on the first
        /// ask).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        message: Option<String>,
        /// Shown after an optional field's name.
        optional: String,
        /// The submit button's label.
        submit: String,
    },
    /// The end of the session.
    End {
        /// Paragraphs.
        paragraphs: Vec<String>,
        /// The label of the link to the study's outcome address, when the
        /// study names one.
        link_label: String,
    },
}

/// A button of a text page: clicking it sends `key`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Button {
    /// Its label.
    pub label: String,
    /// The key it sends.
    pub key: Key,
}

/// A screen as the server asks for it: number, id and view, and the screen
/// the client must show on the next frame by itself if the screen's rule
/// says so (an accepted calibration click brings the stimulus).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScreenMessage {
    /// 1-based number of the screen within the run.
    pub n: u32,
    /// Its id, echoed by the client in every frame that drew it.
    pub id: String,
    /// What to draw.
    pub view: View,
    /// What a click and each key do on it (the trial machine's
    /// [`Screen::input`](crate::experiment::trial::Screen::input)): the page
    /// sends every input as it is, and enters fullscreen again first when
    /// an input that goes on arrives outside it.
    pub input: ScreenInput,
    /// Shown from the next frame on after a calibration click within the
    /// tolerance of the centre, made after the calibration's first frame.
    pub on_accept: Option<Box<ScreenMessage>>,
}

/// The server's answer to `open`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenResponse {
    /// The run's key; every batch names it.
    pub run: String,
    /// The run number in the session sidecar.
    pub run_number: u32,
    /// The subject id.
    pub subject: String,
    /// Drawing parameters.
    pub config: ClientConfig,
    /// The screen to show now.
    pub screen: ScreenMessage,
    /// Every image the session shows, to be decoded before the first trial.
    pub images: Vec<String>,
    /// Number of the next event the server expects (0 for a new run).
    pub next_seq: u64,
    /// Whether the session is over.
    pub finished: bool,
    /// Where to send the participant now that the session is over: the
    /// completion link only when it is complete, the decline link when it
    /// was declined or stopped ([`OnlineSettings::outcome_url`]); absent
    /// while it runs or when the experiment names no such link.
    ///
    /// [`OnlineSettings::outcome_url`]: crate::experiment::definition::OnlineSettings::outcome_url
    pub outcome_url: Option<String>,
}

/// One event of the stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "k", deny_unknown_fields)]
pub enum ClientEvent {
    /// A rAF callback at time `t` drew screen `n` (id `s`).
    #[serde(rename = "f")]
    Frame {
        /// rAF time, ms.
        t: f64,
        /// Screen number drawn.
        n: u32,
        /// Screen id drawn.
        s: String,
    },
    /// The pointer moved to `(x, y)`.
    #[serde(rename = "m")]
    Move {
        /// Event time, ms.
        t: f64,
        /// Device pixels.
        x: f64,
        /// Device pixels.
        y: f64,
    },
    /// The primary button went down at `(x, y)`.
    #[serde(rename = "d")]
    Down {
        /// Event time, ms.
        t: f64,
        /// Device pixels.
        x: f64,
        /// Device pixels.
        y: f64,
    },
    /// A key went down (or fullscreen was left: Escape).
    #[serde(rename = "k")]
    Key {
        /// Event time, ms.
        t: f64,
        /// Which key, in the trial machine's words.
        key: Key,
    },
    /// The participant fields' form was sent: the values as typed, by
    /// field name (empty: not given). They go to the session sidecar only,
    /// never to the event log.
    #[serde(rename = "p")]
    Fields {
        /// Event time, ms.
        t: f64,
        /// The values.
        values: BTreeMap<String, String>,
    },
}

impl ClientEvent {
    /// The event's time, ms.
    #[must_use]
    pub fn t_ms(&self) -> f64 {
        match *self {
            ClientEvent::Frame { t, .. }
            | ClientEvent::Move { t, .. }
            | ClientEvent::Down { t, .. }
            | ClientEvent::Key { t, .. }
            | ClientEvent::Fields { t, .. } => t,
        }
    }
}

/// `POST /api/events`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventsRequest {
    /// The participant's token.
    pub token: String,
    /// The tab id given to `open`.
    pub tab: String,
    /// The run key `open` returned.
    pub run: String,
    /// Number of the first event in `events`.
    pub first: u64,
    /// The events, in the order they happened on the page.
    pub events: Vec<ClientEvent>,
}

/// The acknowledgement of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventsResponse {
    /// Every event numbered below this is applied and on disk.
    pub acked: u64,
    /// The screen the replay asks for now.
    pub screen: ScreenMessage,
    /// Whether the session is over.
    pub finished: bool,
    /// Where to send the participant now that the session is over: the
    /// completion link only when it is complete, the decline link when it
    /// was declined or stopped ([`OnlineSettings::outcome_url`]); absent
    /// while it runs or when the experiment names no such link.
    ///
    /// [`OnlineSettings::outcome_url`]: crate::experiment::definition::OnlineSettings::outcome_url
    pub outcome_url: Option<String>,
}

/// An error the server answers with (and its HTTP status).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorBody {
    /// A stable code the client acts on: `bad_request`, `unknown_token`,
    /// `other_tab`, `run_gone`, `gap`, `rate`, `too_small`, `closed`,
    /// `server`.
    pub error: String,
    /// A sentence for people.
    pub message: String,
    /// For `gap`: the next event number expected.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub next_seq: Option<u64>,
    /// For `participant_fields`: the experiment's `[participant] fields`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fields: Vec<crate::experiment::definition::ParticipantField>,
    /// For `too_small`: where to send the participant (the experiment's
    /// `screen_out_url`), when it names one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<String>,
    /// For `too_small`: the screen's size and the stimulus's, which the
    /// page's own words (`[texts] screened_out`) name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub too_small: Option<TooSmall>,
}

/// The sizes of a screen too small for the stimuli at native size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TooSmall {
    /// The page's canvas width.
    pub screen_width_px: u32,
    /// The page's canvas height.
    pub screen_height_px: u32,
    /// The stimulus width.
    pub stimulus_width_px: u32,
    /// The stimulus height.
    pub stimulus_height_px: u32,
}

impl From<&ScreenTooSmall> for TooSmall {
    fn from(e: &ScreenTooSmall) -> TooSmall {
        TooSmall {
            screen_width_px: e.screen_width_px,
            screen_height_px: e.screen_height_px,
            stimulus_width_px: e.stimulus_width_px,
            stimulus_height_px: e.stimulus_height_px,
        }
    }
}

/// Why a request was refused before anything was applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidRequest {
    /// A string field is too long or has characters it may not.
    #[error("{field}: {message}")]
    Field {
        /// The field.
        field: &'static str,
        /// What was expected.
        message: String,
    },
    /// An event is out of bounds.
    #[error("event {seq}: {message}")]
    Event {
        /// The event's number in the run.
        seq: u64,
        /// What was wrong.
        message: String,
    },
}

/// Checks a token, tab id or run key: 1 to 128 of `[A-Za-z0-9_-]`.
pub fn check_id(field: &'static str, value: &str) -> Result<(), InvalidRequest> {
    if value.is_empty()
        || value.len() > 128
        || !value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(InvalidRequest::Field {
            field,
            message: "expected 1 to 128 letters, digits, '-' or '_'".into(),
        });
    }
    Ok(())
}

/// Checks the participant values of a [`ClientEvent::Fields`] event: at
/// most as many as the experiment can have fields, names and values
/// bounded.
pub fn check_participant(values: &BTreeMap<String, String>) -> Result<(), InvalidRequest> {
    let field = |message: &str| InvalidRequest::Field {
        field: "participant",
        message: message.into(),
    };
    if values.len() > crate::experiment::participant::MAX_FIELDS {
        return Err(field("too many values"));
    }
    if values.iter().any(|(k, v)| {
        k.len() > 64 || v.chars().count() > crate::experiment::participant::MAX_TEXT_CHARS
    }) {
        return Err(field(
            "expected names of at most 64 bytes and values of at most 200 characters",
        ));
    }
    Ok(())
}

impl ClientInfo {
    /// Checks every field is within bounds.
    pub fn check(&self) -> Result<(), InvalidRequest> {
        let field = |field, message: &str| InvalidRequest::Field {
            field,
            message: message.into(),
        };
        if self.user_agent.len() > MAX_TEXT_BYTES || self.user_agent.chars().any(char::is_control) {
            return Err(field(
                "client.user_agent",
                "expected at most 512 bytes without control characters",
            ));
        }
        let css = |v: f64| v.is_finite() && (1.0..=100_000.0).contains(&v);
        if !css(self.screen_width_css) || !css(self.screen_height_css) {
            return Err(field(
                "client.screen",
                "expected sizes of 1 to 100000 CSS px",
            ));
        }
        if !(self.device_pixel_ratio.is_finite() && (0.1..=16.0).contains(&self.device_pixel_ratio))
        {
            return Err(field(
                "client.device_pixel_ratio",
                "expected a number from 0.1 to 16",
            ));
        }
        let side = 1..=MAX_CANVAS_PX;
        if !side.contains(&self.canvas_width_px) || !side.contains(&self.canvas_height_px) {
            return Err(field("client.canvas", "expected sides of 1 to 16384 px"));
        }
        if !(self.refresh_hz.is_finite() && (10.0..=1000.0).contains(&self.refresh_hz)) {
            return Err(field("client.refresh_hz", "expected 10 to 1000 Hz"));
        }
        Ok(())
    }
}

/// What [`validate_batch`] checks a batch against: the run so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamState {
    /// Latest frame time applied, ms.
    pub last_frame_ms: Option<f64>,
    /// Latest input (pointer or key) time applied, ms.
    pub last_input_ms: Option<f64>,
    /// Canvas width, device pixels.
    pub width_px: f64,
    /// Canvas height, device pixels.
    pub height_px: f64,
}

/// Checks `events` (numbered from `first`) against the run: finite times
/// in `0..=MAX_TIME_MS`, frame times non-decreasing, input times
/// non-decreasing (the two streams may interleave, as rAF and input
/// timestamps do), coordinates on the canvas, bounded screen ids. Returns
/// the state after the batch.
pub fn validate_batch(
    state: StreamState,
    first: u64,
    events: &[ClientEvent],
) -> Result<StreamState, InvalidRequest> {
    let mut s = state;
    for (i, event) in events.iter().enumerate() {
        let seq = first + i as u64;
        let bad = |message: String| InvalidRequest::Event { seq, message };
        let t = event.t_ms();
        if !(t.is_finite() && (0.0..=MAX_TIME_MS).contains(&t)) {
            return Err(bad(format!("time {t} ms outside 0..={MAX_TIME_MS}")));
        }
        match event {
            ClientEvent::Frame { n, s: id, .. } => {
                if let Some(last) = s.last_frame_ms.filter(|&last| t < last) {
                    return Err(bad(format!(
                        "frame time {t} ms before the previous frame's {last} ms"
                    )));
                }
                if *n == 0 || id.len() > 64 {
                    return Err(bad("screen number 0 or screen id over 64 bytes".into()));
                }
                s.last_frame_ms = Some(t);
            }
            ClientEvent::Move { x, y, .. } | ClientEvent::Down { x, y, .. } => {
                check_input_time(&mut s, t).map_err(bad)?;
                let on = |v: f64, max: f64| {
                    v.is_finite() && v >= -COORDINATE_SLACK_PX && v <= max + COORDINATE_SLACK_PX
                };
                if !on(*x, s.width_px) || !on(*y, s.height_px) {
                    return Err(bad(format!(
                        "pointer at ({x}, {y}) outside the {}×{} canvas",
                        s.width_px, s.height_px
                    )));
                }
            }
            ClientEvent::Key { .. } => check_input_time(&mut s, t).map_err(bad)?,
            ClientEvent::Fields { values, .. } => {
                check_input_time(&mut s, t).map_err(bad)?;
                check_participant(values).map_err(|e| bad(e.to_string()))?;
            }
        }
    }
    Ok(s)
}

fn check_input_time(s: &mut StreamState, t: f64) -> Result<(), String> {
    if let Some(last) = s.last_input_ms.filter(|&last| t < last) {
        return Err(format!(
            "input time {t} ms before the previous input's {last} ms"
        ));
    }
    s.last_input_ms = Some(t);
    Ok(())
}

/// Milliseconds on the page's clock as nanoseconds (validated times only).
#[must_use]
pub fn ms_to_ns(t_ms: f64) -> u64 {
    (t_ms * 1e6).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> StreamState {
        StreamState {
            last_frame_ms: None,
            last_input_ms: None,
            width_px: 800.0,
            height_px: 600.0,
        }
    }

    fn frame(t: f64) -> ClientEvent {
        ClientEvent::Frame {
            t,
            n: 1,
            s: "instructions".into(),
        }
    }

    #[test]
    fn interleaved_frame_and_input_times_pass_but_each_must_not_go_back() {
        let events = [
            frame(100.0),
            ClientEvent::Down {
                t: 95.0,
                x: 1.0,
                y: 1.0,
            },
            frame(116.7),
            ClientEvent::Key {
                t: 120.0,
                key: Key::Continue,
            },
        ];
        let s = validate_batch(state(), 0, &events).unwrap();
        assert_eq!(
            (s.last_frame_ms, s.last_input_ms),
            (Some(116.7), Some(120.0))
        );
        let err = validate_batch(s, 4, &[frame(110.0)]).unwrap_err();
        assert!(err.to_string().starts_with("event 4: frame time"), "{err}");
        let err = validate_batch(
            s,
            4,
            &[ClientEvent::Down {
                t: 119.0,
                x: 0.0,
                y: 0.0,
            }],
        )
        .unwrap_err();
        assert!(err.to_string().contains("input time"), "{err}");
    }

    #[test]
    fn times_and_coordinates_out_of_bounds_are_refused_with_the_event_number() {
        for (event, words) in [
            (frame(f64::NAN), "time NaN"),
            (frame(-1.0), "time -1"),
            (frame(MAX_TIME_MS * 2.0), "outside"),
            (
                ClientEvent::Down {
                    t: 1.0,
                    x: 900.0,
                    y: 1.0,
                },
                "outside the 800×600",
            ),
            (
                ClientEvent::Move {
                    t: 1.0,
                    x: 1.0,
                    y: f64::INFINITY,
                },
                "outside",
            ),
        ] {
            let err = validate_batch(state(), 7, &[frame(0.5), event]).unwrap_err();
            let msg = err.to_string();
            assert!(msg.starts_with("event 8: ") && msg.contains(words), "{msg}");
        }
        let err = validate_batch(
            state(),
            0,
            &[ClientEvent::Frame {
                t: 1.0,
                n: 0,
                s: "x".into(),
            }],
        )
        .unwrap_err();
        assert!(err.to_string().contains("screen number 0"));
    }

    #[test]
    fn ids_allow_url_safe_characters_only() {
        assert!(check_id("token", "abc-DEF_09").is_ok());
        for bad in ["", "a/b", "../x", "a b", &"x".repeat(129)] {
            assert!(check_id("token", bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn client_info_bounds_are_checked() {
        let ok = ClientInfo {
            user_agent: "Mozilla/5.0".into(),
            screen_width_css: 1920.0,
            screen_height_css: 1080.0,
            device_pixel_ratio: 2.0,
            canvas_width_px: 3840,
            canvas_height_px: 2160,
            refresh_hz: 60.0,
            fullscreen: true,
        };
        assert!(ok.check().is_ok());
        let mut bad = ok.clone();
        bad.refresh_hz = 0.0;
        assert!(bad.check().unwrap_err().to_string().contains("refresh_hz"));
        let mut bad = ok.clone();
        bad.canvas_width_px = 0;
        assert!(bad.check().is_err());
        let mut bad = ok;
        bad.user_agent = "a\nb".into();
        assert!(bad.check().is_err());
    }

    #[test]
    fn events_parse_from_the_compact_wire_form() {
        let events: Vec<ClientEvent> = serde_json::from_str(
            r#"[{"k":"f","t":16.7,"n":2,"s":"calibration-1"},{"k":"d","t":20.5,"x":3,"y":4},{"k":"k","t":21,"key":"escape"}]"#,
        )
        .unwrap();
        assert_eq!(events.len(), 3);
        assert!(matches!(
            events[2],
            ClientEvent::Key {
                key: Key::Escape,
                ..
            }
        ));
        assert!(
            serde_json::from_str::<ClientEvent>(r#"{"k":"f","t":1,"n":1,"s":"x","extra":1}"#)
                .is_err()
        );
        assert_eq!(ms_to_ns(16.7), 16_700_000);
    }
}
