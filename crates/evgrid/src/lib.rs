//! Evidence grids (built in the evidence-grid issue).
