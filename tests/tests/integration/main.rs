//! The end-to-end tests, one module per user flow, in one test binary: one compile and link
//! instead of one per file. `panda` and `load` time real deadlines, so they stay binaries of
//! their own and run alone (scripts/test_binaries.py).

mod auth_and_examples;
mod bad_requests;
mod browser_safety;
mod dashboard_api;
mod disk_full;
mod download_hold;
mod foxglove_layout;
mod http_flow;
mod learner_faults;
mod many_collectors;
mod pull_verify;
mod recovery;
mod serve_learner;
mod serve_s3;
mod worker;
