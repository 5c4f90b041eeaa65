//! `beed fake-bridge`: the fake Panda bridge (`robot::fake`) as a process, or its example
//! photos written to a folder.

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// `beed fake-bridge`'s arguments.
#[derive(Args)]
pub struct FakeBridgeArgs {
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: std::net::SocketAddr,
    /// Control rate in Hz (must match the robot config's control_hz).
    #[arg(long, default_value_t = 10)]
    pub hz: u32,
    /// Faults, name=value: latency_ms=30, drop_every=7, reflex_at=20,45, user_stop_at=150,
    /// gripper_stall_at=12, gripper_stall_steps=3, freeze_camera_at=40, exit_at=120. Counts are
    /// applied Step commands, from 1.
    #[arg(long = "fault", value_name = "NAME=VALUE")]
    pub faults: Vec<String>,
    /// Write this many example photos (renders of the scene's example states, at the camera's
    /// capture size) into --examples-out and exit.
    #[arg(long, default_value_t = 0)]
    pub examples: usize,
    /// Folder for --examples.
    #[arg(long, default_value = "data/fake-robot-examples")]
    pub examples_out: PathBuf,
}

/// Runs `beed fake-bridge`.
pub fn command(a: FakeBridgeArgs) -> Result<()> {
    use robot::fake::{FakeBridge, FakeConfig, Faults};
    let faults = Faults::parse(&a.faults).map_err(anyhow::Error::msg)?;
    let cfg = FakeConfig {
        listen: a.listen,
        hz: a.hz,
        faults,
        exit_process: true,
        ..FakeConfig::default()
    };
    if a.examples > 0 {
        let n = robot::fake::write_examples(&cfg, a.examples, &a.examples_out)?;
        println!("wrote {n} example photos to {}", a.examples_out.display());
        return Ok(());
    }
    let bridge = FakeBridge::spawn(cfg)?;
    eprintln!("fake bridge: listening on {}", bridge.addr);
    bridge.wait();
    Ok(())
}
