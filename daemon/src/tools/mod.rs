//! The command-line tools beside collection and serving: `beed doctor` (installation check),
//! `beed bench` (benchmarks that print their figures), `beed compare` (several runs'
//! interaction curves), `beed pull` (a version into a local folder, checked) and `beed verify`
//! (every file of a version against its manifest), `beed cut` (a version now) and
//! `beed fake-bridge` (the fake Panda bridge as a process).

pub mod bench;
pub mod compare;
pub mod cut;
pub mod doctor;
pub mod export;
pub mod fake_bridge;
pub mod pull;
pub mod verify;
