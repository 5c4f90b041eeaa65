//! Choosing where tensors live (`device = "cpu" | "cuda"`) and how many CPU threads libtorch uses.

use serde::{Deserialize, Serialize};
use tch::Device;

/// The `device` setting of a run or an offline job.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceKind {
    /// The CPU (the default everywhere).
    #[default]
    Cpu,
    /// The first CUDA GPU; fails clearly when none is usable.
    Cuda,
}

/// The requested device is not usable here.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// `device = "cuda"` was asked for but this libtorch cannot see a GPU.
    #[error(
        "device \"cuda\" was requested but CUDA is not available to libtorch. This build links \
         the CPU libtorch unless it was set up with `scripts/setup.sh --gpu` (BEED_GPU=1); check \
         also that `nvidia-smi` sees a GPU. Use device = \"cpu\" to run without one"
    )]
    CudaUnavailable,
}

/// Resolves the setting to a tch device, refusing CUDA when it is absent.
pub fn select_device(kind: DeviceKind) -> Result<Device, DeviceError> {
    match kind {
        DeviceKind::Cpu => Ok(Device::Cpu),
        DeviceKind::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        DeviceKind::Cuda => Err(DeviceError::CudaUnavailable),
    }
}

/// Caps libtorch's intra-op threads, so that the async runtime and the renderer keep a core.
///
/// `0` means "all cores but one" (at least one).
pub fn set_torch_threads(threads: usize) -> usize {
    let n = if threads == 0 {
        std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .saturating_sub(1)
            .max(1)
    } else {
        threads
    };
    tch::set_num_threads(n as i32);
    n
}

impl std::str::FromStr for DeviceKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            other => Err(format!("unknown device '{other}': use \"cpu\" or \"cuda\"")),
        }
    }
}
