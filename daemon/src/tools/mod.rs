//! The command-line tools beside collection and serving: `beed doctor` (installation check),
//! `beed bench` (benchmarks that print their figures) and `beed compare` (several runs'
//! interaction curves in one figure).

pub mod bench;
pub mod compare;
pub mod doctor;
