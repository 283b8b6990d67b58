//! Pictures: a small canvas, the embedded font, plans of worlds, alignments over plans and evidence
//! grids (charts are `experiment::plot`'s).

pub mod canvas;
pub mod font;
pub mod grid;
pub mod overlay;
pub mod plan;
