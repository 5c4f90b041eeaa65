//! `beed-build` owns the linker settings that every package with binaries or tests needs:
//! an rpath to the cached libmujoco and libtorch (an `LD_LIBRARY_PATH` in cargo's `[env]` does not
//! reach the test runner), and on the CUDA path the `--no-as-needed` link of `torch_cuda`, without
//! which `Cuda::is_available()` stays false.

use std::env;
use std::path::{Path, PathBuf};

/// Which native libraries a package links.
#[derive(Clone, Copy, Debug, Default)]
pub struct Natives {
    /// Links libmujoco (through mujoco-rs).
    pub mujoco: bool,
    /// Links libtorch (through tch).
    pub torch: bool,
}

/// Emits the rpath (and CUDA) link arguments for a package's binaries, tests and examples.
pub fn link(natives: Natives) {
    if natives.mujoco {
        if let Some(dir) = dir_from_env("MUJOCO_DYNAMIC_LINK_DIR", None) {
            rpath(&dir);
        }
    }
    if natives.torch {
        if let Some(lib) = dir_from_env("LIBTORCH", Some("lib")) {
            rpath(&lib);
            // The full CUDA wheel ships libtorch_cuda.so; the CPU path removes it. libtorch_cuda's
            // kernels register themselves from static initialisers, so the linker must keep it.
            if lib.join("libtorch_cuda.so").exists() {
                println!("cargo:rustc-link-arg=-Wl,--no-as-needed");
                println!("cargo:rustc-link-arg=-ltorch_cuda");
                println!("cargo:rustc-link-arg=-ltorch");
                println!("cargo:rustc-link-arg=-Wl,--as-needed");
            }
        }
    }
}

fn dir_from_env(var: &str, sub: Option<&str>) -> Option<PathBuf> {
    println!("cargo:rerun-if-env-changed={var}");
    let raw = env::var_os(var)?;
    let mut dir = PathBuf::from(raw);
    if let Some(sub) = sub {
        dir.push(sub);
    }
    // Resolve the in-clone `.deps` links so the binary keeps working if the clone moves.
    Some(dir.canonicalize().unwrap_or(dir))
}

fn rpath(dir: &Path) {
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
}

/// Exposes the native library folders and the git revision to the crate as compile-time
/// environment variables (`BEED_LIBTORCH_LIB`, `BEED_TORCH_CUDA` = 1 for a build against the
/// CUDA libtorch, `BEED_MUJOCO_LIB`, `BEED_GIT_REV`), for `doctor` and for dataset provenance.
pub fn provenance() {
    if let Some(dir) = dir_from_env("LIBTORCH", Some("lib")) {
        println!("cargo:rustc-env=BEED_LIBTORCH_LIB={}", dir.display());
        let cuda = dir.join("libtorch_cuda.so").exists();
        println!("cargo:rustc-env=BEED_TORCH_CUDA={}", u8::from(cuda));
    }
    if let Some(dir) = dir_from_env("MUJOCO_DYNAMIC_LINK_DIR", None) {
        println!("cargo:rustc-env=BEED_MUJOCO_LIB={}", dir.display());
    }
    let rev = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=BEED_GIT_REV={rev}");
    if let Ok(top) = std::process::Command::new("git")
        .args(["rev-parse", "--git-dir"])
        .output()
    {
        let git_dir = String::from_utf8_lossy(&top.stdout).trim().to_string();
        if !git_dir.is_empty() {
            // HEAD names the branch; a commit rewrites the branch's ref file under refs/heads (or
            // creates it, where refs were packed), and packing rewrites packed-refs. Cargo scans a
            // watched folder's files. Only paths that exist: cargo reruns a script whose watched
            // path is missing on every build, which recompiles the crate each time (a repository
            // that never packed its refs has no packed-refs).
            for name in ["HEAD", "refs/heads", "packed-refs"] {
                let path = format!("{git_dir}/{name}");
                if std::path::Path::new(&path).exists() {
                    println!("cargo:rerun-if-changed={path}");
                }
            }
        }
    }
}
