//! Benchmark: control steps per second of every domain on one core, physics only and with the
//! 64×64 render, next to the same scene XML driven through the Python `mujoco` bindings.
//!
//! `cargo run --release -p sim --example env_bench -- [--steps N]`
//! Run it pinned to one core (`taskset -c 0 …`) for per-core figures. The Python peer is
//! `bench/mujoco_step.py`, run through `bench/python` (the venv of `scripts/setup.sh --bench`,
//! or `BEED_BENCH_PYTHON`); without it, the Python columns are skipped with a note.

use sim::{Env, SimConfig, TabletopEnv, DOMAINS};
use std::process::Command;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut steps = 2000usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--steps" => steps = args.next().ok_or("--steps needs a value")?.parse()?,
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let python = concat!(env!("CARGO_MANIFEST_DIR"), "/../bench/python");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../bench/mujoco_step.py");
    let cfg = SimConfig::default();
    println!(
        "sim benchmark: {steps} control steps per figure, 20 Hz, 64x64 render, MuJoCo {}",
        sim::mujoco_version()
    );
    println!(
        "{:<8} {:>10} {:>12} {:>12} {:>12} {:>14}",
        "domain", "substeps", "rust phys/s", "rust +rend/s", "py +rend/s", "rust/py (rend)"
    );
    for d in DOMAINS {
        let mut env = TabletopEnv::new(d, &cfg)?;
        let physics = rate(&mut env, steps, false)?;
        let rendered = rate(&mut env, steps, true)?;
        let xml_path = std::env::temp_dir().join(format!("beed-bench-{d}.xml"));
        std::fs::write(&xml_path, env.scene_xml())?;
        let py = Command::new(python)
            .args([
                script,
                "--xml",
                xml_path.to_str().unwrap(),
                "--steps",
                &steps.to_string(),
            ])
            .args(["--substeps", &env.substeps().to_string()])
            .args(["--max-step", &cfg.control.max_step_m.to_string()])
            .env("MUJOCO_GL", "egl")
            .output();
        let (py_phys, py_rend) = match py {
            Ok(o) if o.status.success() => {
                let line = String::from_utf8_lossy(&o.stdout);
                (
                    field(&line, "physics_steps_per_s"),
                    field(&line, "render_steps_per_s"),
                )
            }
            Ok(o) => {
                eprintln!(
                    "python peer failed: {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                );
                (None, None)
            }
            Err(e) => {
                eprintln!("python peer not run ({python}: {e}); see bench/README.md");
                (None, None)
            }
        };
        let show = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
        println!(
            "{:<8} {:>10} {:>12.0} {:>12.0} {:>12} {:>14}",
            d,
            env.substeps(),
            physics,
            rendered,
            show(py_rend),
            py_rend.map_or("-".into(), |p| format!("{:.2}x", rendered / p)),
        );
        if let Some(p) = py_phys {
            println!(
                "{:<8} python physics only: {p:.0}/s (rust/py {:.2}x)",
                "",
                physics / p
            );
        }
    }
    Ok(())
}

/// Control steps per second over `steps` random actions, with or without rendering.
fn rate(env: &mut TabletopEnv, steps: usize, render: bool) -> Result<f64, sim::EnvError> {
    env.reset(0)?;
    let mut rng = sim::rng::SplitMix64::new(0);
    let t = Instant::now();
    for _ in 0..steps {
        let a: Vec<f32> = (0..5).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        if render {
            env.step(&a)?;
        } else {
            env.step_physics(&a)?;
        }
    }
    Ok(steps as f64 / t.elapsed().as_secs_f64())
}

/// A number field from a one-line JSON object (avoids a JSON dependency for one line).
fn field(line: &str, key: &str) -> Option<f64> {
    let at = line.find(&format!("\"{key}\":"))? + key.len() + 3;
    let rest = line[at..].trim_start();
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    rest[..end].trim().parse().ok()
}
