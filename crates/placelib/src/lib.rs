//! The place library (built in the place-library issue).
