use std::path::PathBuf;

fn main() {
    beed_build::link(beed_build::Natives {
        mujoco: true,
        torch: true,
    });
    shim();
}

/// Compiles `csrc/shim.cpp` (the libtorch calls tch lacks) against the same libtorch headers
/// that torch-sys builds with, with the same C++ ABI.
fn shim() {
    println!("cargo:rerun-if-changed=csrc/shim.cpp");
    println!("cargo:rerun-if-changed=csrc/lstm.cpp");
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=LIBTORCH_CXX11_ABI");
    let libtorch = std::env::var_os("LIBTORCH").map(PathBuf::from).expect(
        "LIBTORCH is not set: run scripts/setup.sh, then `source scripts/env.sh` (or build from \
         the repository root, where .cargo/config.toml points at .deps/libtorch)",
    );
    let include = libtorch.join("include");
    assert!(
        include.join("ATen/core/Tensor.h").is_file(),
        "no libtorch headers in {}: run scripts/setup.sh",
        include.display()
    );
    let abi = std::env::var("LIBTORCH_CXX11_ABI").unwrap_or_else(|_| "1".into());
    cc::Build::new()
        .cpp(true)
        .file("csrc/shim.cpp")
        .include(&include)
        .flag("-std=c++17")
        .flag(format!("-D_GLIBCXX_USE_CXX11_ABI={abi}"))
        .flag("-DGLOG_USE_GLOG_EXPORT")
        .flag_if_supported("-Wno-unused-parameter")
        .warnings(false)
        .compile("beed_shim");
    // The LSTM kernel alone is built with fast math, so that tanhf vectorises through libmvec
    // (csrc/lstm.cpp says why that is safe there); it includes no libtorch header.
    cc::Build::new()
        .cpp(true)
        .file("csrc/lstm.cpp")
        .flag("-std=c++17")
        .flag("-ffast-math")
        .flag("-fopenmp-simd")
        .opt_level(3)
        .warnings(false)
        .compile("beed_lstm");
    println!("cargo:rustc-link-lib=dylib=mvec");
}
