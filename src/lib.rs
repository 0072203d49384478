//! texsearch: visual-search experiments on texture-power-map emphasis.
//!
//! The library reproduces the visual-search experiment of Su (2005),
//! *Perceptual Picture Emphasis Using Texture Power Maps*. Its modules follow
//! the experiment's three jobs:
//!
//! - [`stimuli`]: stimulus sets and their manifest.
//! - [`condition`]: the five search conditions every part names alike.
//! - [`experiment`]: the experiment file, schedule, trial state machine,
//!   session data files and BIDS export.
//! - [`present`]: `texsearch run`, the fullscreen presenter (winit + wgpu).

pub mod condition;
pub mod experiment;
pub mod present;
pub mod stimuli;
