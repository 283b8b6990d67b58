//! sonar-sim's integration tests, one test binary: the shared floor plans (`floorplans`) and the
//! parsers on mutated files (`mutations`).

mod floorplans;
mod mutations;
