//! `bee` owns the BEE algorithm and nothing else: the VAE, latent dynamics, relevance
//! discriminators and SMM models, the CEM planner, the explorers (BEE, Disagreement, SMM, Random),
//! the replay buffer and the training schedule. It does no I/O beyond model checkpoints handed
//! to it as paths: the daemon feeds it frames and persists what it returns.

pub mod augment;
pub mod config;
pub mod device;
pub mod explore;
mod ffi;
pub mod models;
pub mod optim;
pub mod planner;
pub mod probe;
pub mod replay;
pub mod world;

pub use config::{BeeConfig, Method, Preset};
pub use device::{
    cpu_description, cpu_has_bf16, ensure_bounded_omp_spin, resolve_precision, select_device,
    set_torch_threads, DeviceError, DeviceKind, Precision, ResolvedPrecision, OMP_SPIN_COUNT,
};
pub use explore::{
    is_policy_file, Contents, EncoderHealth, Explorer, ExplorerError, ProbeHealth, TrainStats,
};
pub use replay::{EpisodeData, Replay};
