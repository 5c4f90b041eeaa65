fn main() {
    // The fake bridge (and so the tests) step the MuJoCo drawer scene; without it, no MuJoCo.
    beed_build::link(beed_build::Natives {
        mujoco: std::env::var_os("CARGO_FEATURE_FAKE").is_some(),
        torch: false,
    });
    println!("cargo:rerun-if-changed=proto/panda.proto");
    tonic_prost_build::configure()
        .compile_protos(&["proto/panda.proto"], &["proto"])
        .expect(
            "compiling proto/panda.proto (is protobuf-compiler installed? run scripts/setup.sh)",
        );
}
