//! plantruth's integration tests, one test binary: alignments recovered and refused (`align`) and
//! labelling (`labelling`).

mod align;
mod labelling;
