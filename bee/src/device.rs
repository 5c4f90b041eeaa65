//! Choosing where tensors live (`device = "cpu" | "cuda"`), in which precision the networks
//! compute (`precision = "auto" | "bf16" | "fp32"`), and how many CPU threads libtorch uses.

use serde::{Deserialize, Serialize};
use tch::{Device, Kind};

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

/// Sets libtorch's intra-op threads and returns the count; `0` means every core. (`beed serve`
/// takes every core too: with both cores training, its load test keeps the p99 of a status
/// request under 5 ms; see `docs/results/precision.md`.)
pub fn set_torch_threads(threads: usize) -> usize {
    let n = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    tch::set_num_threads(n as i32);
    n
}

/// libgomp's spin count at barriers that [`ensure_bounded_omp_spin`] sets: about 0.2 ms of
/// spinning before a thread sleeps (a `pause` takes 13–24 ns here; libgomp's default of
/// 300,000 spins 4–7 ms).
pub const OMP_SPIN_COUNT: &str = "10000";

/// Bounds how long libtorch's OpenMP threads spin at barriers, re-executing the process once
/// with `GOMP_SPINCOUNT` set when neither it nor `OMP_WAIT_POLICY` is. libgomp reads them when
/// libtorch loads, before `main`, so setting them later has no effect. By default, idle threads
/// spin for several milliseconds and burn a core that the other half of the training pipeline,
/// the renderer or another run needs; fully passive waiting (`OMP_WAIT_POLICY=PASSIVE`) makes
/// every small op of a plan wake sleeping threads and doubles the plan's time
/// (`docs/results/precision.md`). An explicit value of either variable is kept.
pub fn ensure_bounded_omp_spin() {
    if std::env::var_os("OMP_WAIT_POLICY").is_some() || std::env::var_os("GOMP_SPINCOUNT").is_some()
    {
        return;
    }
    use std::os::unix::process::CommandExt;
    let Ok(exe) = std::env::current_exe() else {
        return;
    };
    let err = std::process::Command::new(exe)
        .args(std::env::args_os().skip(1))
        .env("GOMP_SPINCOUNT", OMP_SPIN_COUNT)
        .exec();
    // Only reached when exec failed: go on with libgomp's default.
    eprintln!(
        "warning: could not re-execute with GOMP_SPINCOUNT={OMP_SPIN_COUNT} ({err}); continuing"
    );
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

/// The `precision` setting: what the networks' convolutions and matmuls compute in.
///
/// In bf16 the VAE (forward and backward), the no-grad encodes and the plan's rollouts and
/// discriminator scores run in bfloat16 on oneDNN (AMX where the CPU has it); master weights,
/// optimizer state, losses and reductions stay fp32, and checkpoints hold fp32 weights either way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// bf16 where the CPU has `avx512_bf16` or AMX, else fp32 (resolved when a run starts).
    Auto,
    /// bfloat16 compute with fp32 master weights.
    Bf16,
    /// float32 throughout: the default. In the 200-episode check (three seeds each), bf16's
    /// encoder collapsed in two runs and BEE interacted less than half as often
    /// (`docs/results/precision.md`); the fixed-batch check in `bee/tests/precision.rs` passes.
    #[default]
    Fp32,
}

impl Precision {
    /// The name used in configs.
    pub fn as_str(self) -> &'static str {
        match self {
            Precision::Auto => "auto",
            Precision::Bf16 => "bf16",
            Precision::Fp32 => "fp32",
        }
    }

    /// The tensor kind the networks compute in (`Auto` must be resolved first; it counts as fp32).
    pub fn kind(self) -> Kind {
        match self {
            Precision::Bf16 => Kind::BFloat16,
            _ => Kind::Float,
        }
    }
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(Self::Auto),
            "bf16" => Ok(Self::Bf16),
            "fp32" => Ok(Self::Fp32),
            other => Err(format!(
                "unknown precision '{other}': use \"auto\", \"bf16\" or \"fp32\""
            )),
        }
    }
}

/// What a requested precision becomes on this machine, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ResolvedPrecision {
    /// `Bf16` or `Fp32`.
    pub precision: Precision,
    /// Set when bf16 was asked for but cannot run fast here, so fp32 is used instead.
    pub warning: Option<String>,
}

/// Whether this CPU computes bf16 natively (`avx512_bf16` or AMX), from `/proc/cpuinfo`.
pub fn cpu_has_bf16() -> bool {
    std::fs::read_to_string("/proc/cpuinfo")
        .map(|t| cpuinfo_has_bf16(&t))
        .unwrap_or(false)
}

/// The CPU as a benchmark line names it: model, logical CPUs, and the bf16 features that decide
/// whether bf16 is native (from `/proc/cpuinfo`).
pub fn cpu_description() -> String {
    let text = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    cpuinfo_description(&text)
}

/// The text behind [`cpu_description`], from the text of `/proc/cpuinfo`.
pub fn cpuinfo_description(cpuinfo: &str) -> String {
    let field = |k: &str| {
        cpuinfo
            .lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let cpus = cpuinfo
        .lines()
        .filter(|l| l.starts_with("processor"))
        .count();
    let flags = field("flags").unwrap_or_default();
    let has = |f: &str| flags.split_whitespace().any(|x| x == f);
    let yn = |b: bool| if b { "yes" } else { "no" };
    format!(
        "CPU: {} ({} logical CPUs; avx512_bf16 {}, amx_bf16 {}, avx2 {}; bf16 native: {})",
        field("model name").unwrap_or_else(|| "unknown".into()),
        cpus,
        yn(has("avx512_bf16")),
        yn(has("amx_bf16")),
        yn(has("avx2")),
        yn(cpuinfo_has_bf16(cpuinfo))
    )
}

/// The test behind [`cpu_has_bf16`], on the text of `/proc/cpuinfo`.
pub fn cpuinfo_has_bf16(cpuinfo: &str) -> bool {
    cpuinfo.lines().filter(|l| l.starts_with("flags")).any(|l| {
        l.split_whitespace()
            .any(|f| f == "avx512_bf16" || f == "amx_bf16")
    })
}

/// Resolves `Auto`, and falls back from `Bf16` to fp32 (with a warning) where bf16 would be
/// emulated: a CPU without `avx512_bf16` or AMX. On CUDA, `Auto` is fp32 and `Bf16` is kept.
pub fn resolve_precision(p: Precision, device: DeviceKind, cpu_bf16: bool) -> ResolvedPrecision {
    let ok = |precision| ResolvedPrecision {
        precision,
        warning: None,
    };
    match (p, device) {
        (Precision::Fp32, _) | (Precision::Auto, DeviceKind::Cuda) => ok(Precision::Fp32),
        (Precision::Bf16, DeviceKind::Cuda) => ok(Precision::Bf16),
        (_, DeviceKind::Cpu) if cpu_bf16 => ok(Precision::Bf16),
        (Precision::Auto, DeviceKind::Cpu) => ok(Precision::Fp32),
        (Precision::Bf16, DeviceKind::Cpu) => ResolvedPrecision {
            precision: Precision::Fp32,
            warning: Some(
                "precision \"bf16\" was set, but this CPU has neither avx512_bf16 nor AMX: \
                 continuing in fp32 (the checkpoint holds fp32 weights, so nothing is lost)"
                    .into(),
            ),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_is_found_in_cpuinfo_flags_and_resolved_per_device() {
        let amx = "processor\t: 0\nflags\t\t: fpu sse2 avx512f amx_bf16 amx_tile\n";
        assert_eq!(
            cpuinfo_description(
                "processor\t: 0\nmodel name\t: Xeon X\nflags\t\t: fpu avx512f amx_bf16\n"
            ),
            "CPU: Xeon X (1 logical CPUs; avx512_bf16 no, amx_bf16 yes, avx2 no; bf16 native: yes)"
        );
        let avx = "flags\t\t: fpu avx512f avx512_bf16\n";
        let none = "flags\t\t: fpu sse2 avx2 avx512f\nbugs\t\t: amx_bf16\n";
        assert!(cpuinfo_has_bf16(amx) && cpuinfo_has_bf16(avx));
        assert!(!cpuinfo_has_bf16(none), "only the flags line counts");
        let r = |p, d, b| resolve_precision(p, d, b);
        assert_eq!(
            r(Precision::Auto, DeviceKind::Cpu, true).precision,
            Precision::Bf16
        );
        assert_eq!(
            r(Precision::Auto, DeviceKind::Cpu, false).precision,
            Precision::Fp32
        );
        assert_eq!(
            r(Precision::Auto, DeviceKind::Cuda, true).precision,
            Precision::Fp32
        );
        assert_eq!(
            r(Precision::Fp32, DeviceKind::Cpu, true).precision,
            Precision::Fp32
        );
        let fallback = r(Precision::Bf16, DeviceKind::Cpu, false);
        assert_eq!(fallback.precision, Precision::Fp32);
        assert!(fallback.warning.unwrap().contains("continuing in fp32"));
        assert!(r(Precision::Bf16, DeviceKind::Cpu, true).warning.is_none());
        assert!("bf17".parse::<Precision>().unwrap_err().contains("bf16"));
    }
}
