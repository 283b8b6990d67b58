//! Pictures: a small canvas with a bitmap font, plans of worlds and evidence grids.

pub mod canvas;
pub mod grid;
pub mod plan;
