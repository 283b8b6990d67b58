//! The `placelearn` binary's tests, one test binary (each integration test binary links everything, so
//! they are modules of one): end-to-end runs on temporary folders (`sensing`, `library`, `experiments`,
//! sharing `common`), the bad-input corpus and the crash tests (`bad_inputs`), large and special inputs
//! under a memory limit (`resources`), and the architecture's invariants (`architecture`).

mod architecture;
mod bad_inputs;
mod common;
mod experiments;
mod library;
mod own_building;
mod resources;
mod sensing;
