fn main() {
    beed_build::link(beed_build::Natives {
        mujoco: true,
        torch: true,
    });
    beed_build::provenance();
}
