//! Every picture: a small canvas, the embedded font, charts (plotters), plans of worlds, alignments over
//! plans and evidence grids.

pub mod canvas;
pub mod chart;
pub mod font;
pub mod grid;
pub mod overlay;
pub mod plan;
