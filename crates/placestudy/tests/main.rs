//! placestudy's integration tests, one test binary: replays decide as the library does (`decision`) and
//! the same results on one thread and two (`determinism`).

mod decision;
mod determinism;
