//! `beed fake-bridge`: the fake Panda bridge (`robot::fake`) as a process, or its example
//! photos written to a folder.

use crate::cli::FakeBridgeArgs;
use anyhow::Result;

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
