//! texsearch: visual-search experiments on texture-power-map emphasis.
//!
//! The library reproduces the visual-search experiment of Su (2005),
//! *Perceptual Picture Emphasis Using Texture Power Maps*. Its modules follow
//! the experiment's three jobs:
//!
//! - [`stimuli`]: stimulus sets and their manifest.
//! - [`condition`]: the five search conditions every part names alike.
//! - [`analysis`]: per-condition search-time tables and the three-way ANOVA.

pub mod analysis;
pub mod condition;
pub mod stimuli;
