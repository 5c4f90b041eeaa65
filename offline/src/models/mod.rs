//! The offline networks, each a plain struct with `new(path, cfg)` and `forward`.

pub mod cdna;
pub mod convlstm;
pub mod mixed;
pub mod reward;
pub mod sv2p;
