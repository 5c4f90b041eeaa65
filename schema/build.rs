//! Compiles the `/step` protobuf message and keeps its file descriptor set, which every MCAP
//! file embeds as the channel schema (so readers need no generated code).
fn main() {
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR is set by cargo"));
    println!("cargo:rerun-if-changed=proto/beed_step.proto");
    prost_build::Config::new()
        .file_descriptor_set_path(out.join("beed_step.fds"))
        .compile_protos(&["proto/beed_step.proto"], &["proto"])
        .expect("protoc compiles proto/beed_step.proto (apt-get install protobuf-compiler)");
}
