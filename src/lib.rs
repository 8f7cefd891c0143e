//! scanrender: a scan-line / Reyes software renderer (work in progress).
pub mod geometry;
