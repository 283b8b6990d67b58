//! placelib's integration tests, one test binary: the sample book against a full refit (`book`), discovery along a route (`discovery`), the fast engines against the naive reference
//! (`engines`), library bytes on mutated files (`mutations`) and pruning against the full search
//! (`pruning`).

mod book;
mod discovery;
mod engines;
mod mcl;
mod mutations;
mod placemaps;
mod pruning;
