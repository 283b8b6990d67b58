//! placelib's integration tests, one test binary: the fast engines against the naive reference
//! (`engines`), library bytes on mutated files (`mutations`) and pruning against the full search
//! (`pruning`).

mod engines;
mod mutations;
mod pruning;
