//! Online sessions: `texsearch serve`, the same experiment in a web browser,
//! recorded by the same trial state machine and session writer as in the
//! lab.
//!
//! - [`protocol`]: the JSON messages between the browser and the server and
//!   the bounds every request is checked against.
//! - [`replay`]: the adapter that replays a browser's timestamped event
//!   stream through [`crate::experiment::Session`], and turns the machine's
//!   screens into generic pages for the client.
//! - [`registry`]: participants, link tokens, recruitment parameters.
//! - [`server`]: the HTTP server (axum on tokio): the embedded client
//!   (`web/`), the stimulus images named in the manifest and nothing else,
//!   the session API, the admin download.
//! - [`listener`]: the connections it is served on (hyper): the bounds on
//!   connections, the timeouts, the shutdown with a deadline.
//!
//! What the server writes into the experiment's data folder is what
//! `texsearch run` writes (`sub-<id>_ses-<n>.csv`, `.json`,
//! `_events.jsonl`), with the browser's facts and `"online": true` in each
//! run's display record, plus `online/participants.tsv`. docs/online.md
//! describes running a study; the timing is in docs/present.md.
//!
//! ```no_run
//! use texsearch::online::{serve, ServeOptions};
//! serve(&ServeOptions {
//!     experiment: "experiments/texture-search.toml".into(),
//!     listen: "127.0.0.1:8080".parse().unwrap(),
//!     session: 1,
//!     invite: 3,
//!     public_url: None,
//!     limits: Default::default(),
//! })?;
//! # Ok::<(), texsearch::online::OnlineError>(())
//! ```

pub mod errors;
pub mod listener;
pub mod protocol;
pub mod registry;
pub mod replay;
pub mod server;

use std::net::SocketAddr;
use std::path::PathBuf;

pub use listener::Limits;
pub use server::{serve, serve_loaded, ServeOptions};

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum OnlineError {
    /// The experiment or its stimulus set could not be read.
    #[error(transparent)]
    Definition(#[from] crate::experiment::definition::DefinitionError),
    /// The participant registry could not be read or written.
    #[error(transparent)]
    Registry(#[from] registry::RegistryError),
    /// The admin token could not be read or stored.
    #[error(transparent)]
    Write(#[from] crate::atomic::AtomicError),
    /// A file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The address could not be listened on.
    #[error("listening on {addr}: {source}")]
    Listen {
        /// The address.
        addr: SocketAddr,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An image of the stimulus set is missing or not the one its
    /// manifest lists.
    #[error(transparent)]
    Image(#[from] crate::stimuli::set::VerifyError),
    /// The experiment's `[preview] image` cannot be read or made servable.
    #[error("target preview image: {0}")]
    PreviewImage(#[from] crate::experiment::definition::PreviewImageError),
    /// The experiment shows target previews but the set has none for a layout.
    #[error(transparent)]
    MissingPreview(#[from] crate::stimuli::set::MissingPreview),
}
