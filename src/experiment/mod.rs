//! Running subjects without a window: the experiment definition, the
//! counterbalanced schedule, the trial state machine and the session data
//! files, and their export to BIDS.
//!
//! - [`definition`]: the experiment file (TOML) and its stimulus set.
//! - [`schedule`]: which layout in which condition, in which order, for a
//!   subject's session; a pure function of seed, subject and session.
//! - [`trial`]: the state machine the presenter and the simulated observers
//!   drive: events in, actions out.
//! - [`session`]: a session's CSV, JSON sidecar and event log; appended and
//!   fsync'ed trial by trial; refusing to overwrite; resuming.
//! - [`bids`]: `texsearch export bids`.
//!
//! A presenter's whole loop, in outline:
//!
//! ```no_run
//! use texsearch::experiment::definition::Experiment;
//! use texsearch::experiment::session::{RunSetup, Session};
//! use texsearch::experiment::trial::{Action, Event, Geometry, Rect};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let experiment = Experiment::read("experiments/texture-search.toml".as_ref())?;
//! let stimuli = experiment.load_stimuli()?;
//! let m = &stimuli.manifest;
//! let rect = Rect::for_stimulus(&experiment.definition.display, 1920, 1080, m.width_px, m.height_px)?;
//! let geometry = Geometry {
//!     screen_width_px: 1920.0, screen_height_px: 1080.0, stimulus_rect: rect,
//!     stimulus_width_px: f64::from(m.width_px), stimulus_height_px: f64::from(m.height_px),
//!     refresh_hz: 60.0,
//! };
//! let setup = RunSetup::new(experiment.data_dir(), geometry);
//! let mut session = Session::start(&experiment, &stimuli, &"01".parse()?, 1, setup)?;
//! let mut actions = session.begin()?;
//! loop {
//!     for action in &actions {
//!         match action {
//!             Action::Show(_screen) => { /* draw it from the next frame on */ }
//!             Action::WarpCursor { .. } => { /* move the cursor */ }
//!             Action::Finish(_) => return Ok(()),
//!             _ => {}
//!         }
//!     }
//!     let event = Event::FramePresented { t_ns: 0 }; // from the window, really
//!     actions = session.handle(event)?;
//! }
//! # }
//! ```

pub mod bids;
pub mod definition;
pub mod schedule;
pub mod session;
pub mod trial;

pub use definition::{Assignment, Experiment, ResponsePolicy};
pub use schedule::{Schedule, SubjectId};
pub use session::{RunSetup, Session};
pub use trial::{Action, Event, TrialMachine};

use sha2::{Digest, Sha256};

/// The program name and version written into every output.
#[must_use]
pub fn software_version() -> String {
    format!("texsearch {}", env!("CARGO_PKG_VERSION"))
}

/// SHA-256 of `bytes`, lower-case hex.
#[must_use]
pub(crate) fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lower-case hex of `bytes`.
#[must_use]
pub(crate) fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The current UTC time as ISO 8601 with milliseconds, e.g.
/// `2026-01-31T12:00:00.250Z`.
#[must_use]
pub(crate) fn utc_now() -> String {
    let since = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    utc_iso8601(since.as_secs(), since.subsec_millis())
}

/// `secs` since the Unix epoch (plus `millis`) as ISO 8601 UTC.
fn utc_iso8601(secs: u64, millis: u32) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Howard Hinnant's days-to-civil algorithm (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3_600,
        rem % 3_600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_times_match_known_dates() {
        assert_eq!(utc_iso8601(0, 0), "1970-01-01T00:00:00.000Z");
        // 2000-02-29 (a leap day in a century leap year) 12:34:56 UTC.
        assert_eq!(utc_iso8601(951_827_696, 7), "2000-02-29T12:34:56.007Z");
        assert_eq!(utc_iso8601(1_798_761_599, 999), "2026-12-31T23:59:59.999Z");
    }

    #[test]
    fn sha256_of_abc_is_the_fips_vector() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
