//! `bee` owns the BEE algorithm and nothing else: the VAE, latent dynamics, relevance
//! discriminators and SMM models, the CEM planner, the explorers (BEE, Disagreement, SMM, Random),
//! the replay buffer and the training schedule. It does no I/O: the daemon feeds it frames and
//! persists what it returns.

pub mod device;

pub use device::{select_device, set_torch_threads, DeviceError, DeviceKind};
