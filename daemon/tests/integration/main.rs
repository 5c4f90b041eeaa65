//! The daemon's integration tests, one module per concern, in one test binary: one compile and
//! link instead of one per file. `panda` times a watchdog against real deadlines, so it stays
//! a binary of its own and runs alone (scripts/test_binaries.py).

mod collect;
mod doctor_cli;
mod learner;
mod openapi;
mod registries;
mod resume;
