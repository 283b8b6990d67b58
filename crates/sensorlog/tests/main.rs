//! sensorlog's integration tests, one test binary: the shared CARMEN log (`carmen`) and the parsers on
//! mutated files (`mutations`).

mod carmen;
mod mutations;
