//! Stimulus sets: layouts and their regions, the five conditions of each
//! layout, and the manifest that describes a generated set.
//!
//! This module turns layouts into images with [`crate::texture`]; it does not
//! present them or analyse responses.

pub mod builtin;
pub mod contrast;
pub mod generate;
pub mod layouts;
pub mod manifest;
pub mod region;
pub mod saliency;
pub mod scene;
pub mod set;
pub mod sheet;
pub mod staging;
pub mod traditional;
