//! texsearch: visual-search experiments on texture-power-map emphasis.
//!
//! The library reproduces the visual-search experiment of Su (2005),
//! *Perceptual Picture Emphasis Using Texture Power Maps*.
