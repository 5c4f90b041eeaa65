//! `beed doctor`: checks the installation the way a user needs it checked, and says how to fix
//! whatever fails.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

struct Report {
    failures: usize,
}

impl Report {
    fn ok(&self, what: &str, detail: impl std::fmt::Display) {
        println!("  [ ok ] {what}: {detail}");
    }
    fn fail(&mut self, what: &str, detail: impl std::fmt::Display, fix: &str) {
        self.failures += 1;
        println!("  [FAIL] {what}: {detail}\n         fix: {fix}");
    }
    fn info(&self, what: &str, detail: impl std::fmt::Display) {
        println!("  [info] {what}: {detail}");
    }
}

/// Runs every check and prints a report; fails if any check failed. With `robot`, also checks
/// the bridge and the camera of that robot config (nothing is commanded; the arm stays still).
pub fn run(out: &Path, robot: Option<&robot::RobotConfig>) -> ExitCode {
    let mut r = Report { failures: 0 };
    println!(
        "beed {} (git {})",
        env!("CARGO_PKG_VERSION"),
        env!("BEED_GIT_REV")
    );
    r.info(
        "libtorch",
        option_env!("BEED_LIBTORCH_LIB").unwrap_or("(unknown at build time)"),
    );
    r.info(
        "libmujoco",
        option_env!("BEED_MUJOCO_LIB").unwrap_or("(unknown at build time)"),
    );

    check_torch(&mut r);
    check_render(&mut r, out);
    if let Some(cfg) = robot {
        check_robot(&mut r, cfg, out);
    }

    if r.failures == 0 {
        println!("all checks passed");
        ExitCode::SUCCESS
    } else {
        println!("{} check(s) failed", r.failures);
        ExitCode::FAILURE
    }
}

fn check_torch(r: &mut Report) {
    let threads = bee::set_torch_threads(0);
    r.info(
        "torch threads",
        format!(
            "{threads} with `torch_threads = 0` (every core, for `beed collect` and `beed serve`)"
        ),
    );
    let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    r.info(
        "OpenMP waiting",
        match (var("OMP_WAIT_POLICY"), var("GOMP_SPINCOUNT")) {
            (Some(p), _) => format!("OMP_WAIT_POLICY={p} (set by you)"),
            (None, Some(c)) if c == bee::OMP_SPIN_COUNT => {
                format!("GOMP_SPINCOUNT={c} (beed's bounded spin)")
            }
            (None, Some(c)) => format!("GOMP_SPINCOUNT={c} (set by you)"),
            (None, None) => "libgomp's default spin (an empty OMP_WAIT_POLICY was set)".into(),
        },
    );
    let bf16 = bee::cpu_has_bf16();
    let auto = bee::resolve_precision(bee::Precision::Auto, bee::DeviceKind::Cpu, bf16);
    r.info(
        "precision",
        format!(
            "CPU bf16 (avx512_bf16 or AMX): {}; precision = \"auto\" runs {} here (the default is \"fp32\")",
            if bf16 { "yes" } else { "no" },
            auto.precision.as_str()
        ),
    );
    // A product whose answer is known: ones(256×256) @ ones(256×256) has every entry = 256.
    let t = Instant::now();
    let a = Tensor::ones([256, 256], (Kind::Float, Device::Cpu));
    let c = a.matmul(&a);
    let max_err = f64::try_from((c - 256.0).abs().max()).unwrap_or(f64::NAN);
    if max_err == 0.0 {
        r.ok(
            "libtorch CPU",
            format!(
                "256×256 matmul exact in {:.1} ms",
                t.elapsed().as_secs_f64() * 1e3
            ),
        );
    } else {
        r.fail(
            "libtorch CPU",
            format!("matmul is wrong (max error {max_err})"),
            "reinstall libtorch: rm -rf ~/.cache/beed/libtorch-* && scripts/setup.sh",
        );
    }
    if tch::Cuda::is_available() {
        let n = tch::Cuda::device_count();
        let ok = Tensor::ones([4], (Kind::Float, Device::Cuda(0))).sum(Kind::Float);
        r.ok(
            "CUDA",
            format!(
                "{n} device(s), cuDNN {}, test sum = {}",
                tch::Cuda::cudnn_is_available(),
                f64::try_from(ok).unwrap_or(f64::NAN)
            ),
        );
    } else if option_env!("BEED_TORCH_CUDA") == Some("1") {
        r.info(
            "CUDA",
            "CUDA build, but no CUDA device: check the driver and `nvidia-smi`",
        );
    } else {
        r.info(
            "CUDA",
            "not available (CPU build; `scripts/setup.sh --gpu` builds against the CUDA wheel)",
        );
    }
}

fn check_render(r: &mut Report, out: &Path) {
    r.info("MuJoCo", sim::mujoco_version());
    match sim::check::render_check() {
        Ok(check) if check.colours > 8 => {
            r.ok(
                "headless render",
                format!(
                    "64×64 frame, {} colours, {:.0} frames/s",
                    check.colours, check.frames_per_s
                ),
            );
            let path = out.join("doctor-frame.png");
            match std::fs::create_dir_all(out)
                .map_err(|e| e.to_string())
                .and_then(|_| check.frame.save_png(&path).map_err(|e| e.to_string()))
            {
                Ok(()) => r.ok("frame saved", path.display()),
                Err(e) => r.fail("frame saved", e, "pass a writable folder with --out"),
            }
        }
        Ok(check) => r.fail(
            "headless render",
            format!("the frame is blank ({} colour)", check.colours),
            "the EGL driver rendered nothing: install libgl1-mesa-dri and libegl-mesa0",
        ),
        Err(e) => r.fail(
            "headless render",
            &e,
            "see the message above; scripts/setup.sh installs the EGL packages",
        ),
    }
}

fn check_robot(r: &mut Report, cfg: &robot::RobotConfig, out: &Path) {
    use robot::PandaEnv;
    let mut env = match PandaEnv::connect(cfg) {
        Ok(e) => e,
        Err(e) => {
            return r.fail(
                "robot bridge",
                e,
                "see the message; `beed fake-bridge` tries the robot path without an arm",
            )
        }
    };
    let h = env.bridge_health().clone();
    r.ok(
        "robot bridge",
        format!(
            "{} at {}: {} ({}), watchdog {} ms, {}",
            h.robot_model,
            cfg.bridge,
            h.bridge,
            format!("{:?}", h.mode()).to_lowercase(),
            h.watchdog_ms,
            if h.sim_time {
                "simulated time"
            } else {
                "real time"
            }
        ),
    );
    match env.look() {
        Ok(obs) => {
            let s = &obs.state;
            let pose = format!(
                "x {:.3} y {:.3} z {:.3} m, yaw {:.2} rad, gripper {:.3} m",
                s[0], s[1], s[2], s[3], s[4]
            );
            if env.inside_workspace() {
                r.ok("end effector", format!("{pose}, inside the workspace box"));
            } else {
                r.fail(
                    "end effector",
                    format!("{pose}: outside the workspace box"),
                    "move the arm into the box (commands would only move it back in), or fix \
                     robot.workspace_low/high",
                );
            }
            let path = out.join("robot-frame.png");
            let frame = sim::Frame {
                width: cfg.camera.width as usize,
                height: cfg.camera.height as usize,
                rgb: obs.image,
            };
            match std::fs::create_dir_all(out)
                .map_err(|e| e.to_string())
                .and_then(|_| frame.save_png(&path).map_err(|e| e.to_string()))
            {
                Ok(()) => r.ok(
                    "camera frame",
                    format!("saved as the dataset sees it: {}", path.display()),
                ),
                Err(e) => r.fail("camera frame", e, "pass a writable folder with --out"),
            }
        }
        Err(e) => r.fail(
            "robot state and camera",
            e,
            "check the camera settings in the robot config ([camera])",
        ),
    }
}
