//! `beed bench bridge`: the round-trip cost of one control step over the bridge protocol, the
//! budget a 10–20 Hz loop must fit in. Each step is a `Step` (a zero-velocity command with the
//! gripper open: it moves nothing) and a `GetState` with the camera frame when the bridge serves
//! one. Without `--bridge` it measures the in-process fake bridge on loopback.
//!
//! Prints p50/p95/p99/max of `step_ms`, `state_ms` and `control_step_ms` (their sum), and
//! `steps_over_budget` at the given rate.

use anyhow::{anyhow, Result};
use robot::client::BridgeClient;
use robot::fake::{FakeBridge, FakeConfig};
use robot::proto::StepRequest;
use std::time::{Duration, Instant};

fn quantiles(name: &str, v: &mut [f64]) {
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    println!(
        "{name:<16} p50 {:7.3}  p95 {:7.3}  p99 {:7.3}  max {:7.3}  (ms)",
        q(0.5),
        q(0.95),
        q(0.99),
        v[v.len() - 1]
    );
}

/// Measures `steps` control steps against `bridge` (or a fresh fake), paced at `hz` unless the
/// bridge runs simulated time.
pub fn bridge(addr: Option<&str>, steps: usize, hz: u32) -> Result<()> {
    let fake = match addr {
        Some(_) => None,
        None => Some(FakeBridge::spawn(FakeConfig::default())?),
    };
    let uri = match (&fake, addr) {
        (Some(f), _) => format!("http://{}", f.addr),
        (None, Some(a)) if a.contains("://") => a.to_string(),
        (None, Some(a)) => format!("http://{a}"),
        (None, None) => unreachable!("one of the two is set"),
    };
    let mut c =
        BridgeClient::new(&uri, Duration::from_millis(1000), 1).map_err(|e| anyhow!("{e}"))?;
    let h = c.health().map_err(|e| anyhow!("{e}"))?;
    println!(
        "bridge {uri}: {} ({}), camera {}, sim_time {}, {steps} steps at {hz} Hz",
        h.bridge, h.robot_model, h.camera, h.sim_time
    );
    let first = c.get_state(false).map_err(|e| anyhow!("{e}"))?;
    let seq0 = first.state.map_or(0, |s| s.last_seq);
    let period = Duration::from_secs_f64(1.0 / hz.max(1) as f64);
    let (mut step_ms, mut state_ms, mut total_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut bytes = 0usize;
    let mut tick = Instant::now();
    for seq in seq0 + 1..=seq0 + steps.max(1) as u64 {
        let t0 = Instant::now();
        c.step(StepRequest {
            seq,
            deadline_ms: 200,
            ..Default::default()
        })
        .map_err(|e| anyhow!("{e}"))?;
        let t1 = Instant::now();
        let r = c.get_state(h.camera).map_err(|e| anyhow!("{e}"))?;
        let t2 = Instant::now();
        bytes = r.image.map_or(0, |i| i.rgb.len());
        step_ms.push((t1 - t0).as_secs_f64() * 1e3);
        state_ms.push((t2 - t1).as_secs_f64() * 1e3);
        total_ms.push((t2 - t0).as_secs_f64() * 1e3);
        if !h.sim_time {
            tick += period;
            if let Some(wait) = tick.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
    }
    let _ = c.stop();
    let budget = period.as_secs_f64() * 1e3;
    let over = total_ms.iter().filter(|&&t| t > budget).count();
    println!("frame bytes      {bytes}");
    quantiles("step_ms", &mut step_ms);
    quantiles("state_ms", &mut state_ms);
    quantiles("control_step_ms", &mut total_ms);
    println!(
        "steps_over_budget {over} of {} ({budget:.0} ms budget)",
        total_ms.len()
    );
    Ok(())
}
