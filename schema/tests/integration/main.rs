//! schema's integration tests, one module per concern, in one test binary: one compile and
//! link instead of one per file. `crash` (it times real kills) and `video_tool` (it sets
//! `BEED_FFMPEG` for its whole process) stay binaries of their own.

#[path = "../common/mod.rs"]
mod common;

mod damage;
mod final_obs;
mod many_writers;
mod object_store;
mod old_dataset;
mod python_interop;
mod s3_readers;
mod snapshots;
mod store;
mod video;
