//! texsearch: visual-search experiments on texture-power-map emphasis.
//!
//! The library reproduces the visual-search experiment of Su (2005),
//! *Perceptual Picture Emphasis Using Texture Power Maps*. Its modules follow
//! the experiment's three jobs:
//!
//! - [`texture`]: the image science (steerable pyramid, Gaussian blur,
//!   power-map emphasis); pure functions over image buffers, no I/O.
//! - [`imageio`]: reading photographs as grey levels and writing 8-bit PNGs.
//! - [`stimuli`]: stimulus sets and their manifest.
//! - [`provenance`]: versions, content hashes and timestamps every output records.
//! - [`assets`]: the bundled font.
//! - [`atomic`]: writing files and folders all or nothing.
//! - [`condition`]: the five search conditions every part names alike.
//! - [`experiment`]: the experiment file, schedule, trial state machine,
//!   session data files and BIDS export.
//! - [`analysis`]: per-condition search-time tables and the three-way ANOVA.
//! - [`present`]: `texsearch run`, the fullscreen presenter (winit + wgpu).
//! - [`sim`]: simulated observers, pilot runs and power analysis.
//! - [`online`]: `texsearch serve`, the experiment in a web browser.
//! - [`range`]: the allowed range of a number a user gives.
//! - [`commands`]: one entry point per `texsearch` command, each resolving
//!   the user's request into a plan first; the binary parses and prints.

pub mod analysis;
pub mod assets;
pub mod atomic;
pub mod bounded;
pub mod commands;
pub mod condition;
pub mod experiment;
pub mod imageio;
pub mod online;
pub mod present;
pub mod provenance;
pub mod range;
pub mod sim;
pub mod stimuli;
pub mod texture;
