//! Files bundled into the binary, embedded once and shared by every part
//! that needs them.
//!
//! DejaVu Sans (`assets/fonts/DejaVuSans.ttf`, Bitstream Vera licence in
//! `assets/fonts/LICENSE-DejaVu.txt`) sets the presenter's screen text and
//! the analysis figures, so both look the same on every machine and need no
//! system font.

/// DejaVu Sans, TrueType.
pub static DEJAVU_SANS_TTF: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
