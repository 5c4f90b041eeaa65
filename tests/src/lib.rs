//! End-to-end tests of the whole system: they start a real `beed` on loopback, drive it over
//! HTTP and check the datasets it writes on disk. The tests live in `tests/tests/`; this library
//! holds their shared helpers: [`Daemon`] (a `beed serve` child on 127.0.0.1 with a free port),
//! a small HTTP client, bounded waiting, and tiny run configs.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Path of a binary built from this workspace (`beed`, `bee-offline`) next to the test executable.
///
/// Cargo builds another package's binaries only when asked: `scripts/test.sh` runs
/// `cargo build --bins` before `cargo test`.
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test-binary> -> target/<profile>/<name>
    let profile_dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile>");
    profile_dir.join(name)
}

/// A response: status, headers we look at, body.
#[derive(Debug)]
pub struct Resp {
    /// HTTP status.
    pub status: u16,
    /// Body bytes.
    pub body: Vec<u8>,
    /// `X-Sha256`, when sent.
    pub sha256: Option<String>,
    /// `Content-Type`.
    pub content_type: String,
}

impl Resp {
    /// The body as JSON (panics with the body when it is not).
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "not JSON ({e}): {} {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    /// The body as text.
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

/// A running `beed serve` on 127.0.0.1 (killed when dropped).
pub struct Daemon {
    /// The `beed serve` process (its combined output is `log`).
    pub proc: Listening,
    /// `127.0.0.1:PORT`.
    pub addr: String,
    /// The data folder.
    pub data_dir: PathBuf,
    /// Its stderr log file.
    pub log: PathBuf,
    client: Client,
}

/// An HTTP client of one daemon, optionally sending a bearer token.
#[derive(Clone)]
pub struct Client {
    base: String,
    agent: ureq::Agent,
    token: Option<String>,
}

impl std::ops::Deref for Daemon {
    type Target = Client;
    fn deref(&self) -> &Client {
        &self.client
    }
}

impl Daemon {
    /// Starts `beed serve --data-dir DATA --listen 127.0.0.1:0 ARGS` and waits (≤ 60 s) for the
    /// address it prints.
    pub fn start(data_dir: &Path, args: &[&str]) -> Daemon {
        Self::start_with(data_dir.as_os_str(), data_dir, &[], args)
    }

    /// Starts `beed serve` on `location` (a folder, or `s3://bucket/prefix`) with extra
    /// environment `envs`; `local` names the log file (beside it) and is `data_dir`.
    pub fn start_with(
        location: &std::ffi::OsStr,
        local: &Path,
        envs: &[(String, String)],
        args: &[&str],
    ) -> Daemon {
        let data_dir = local;
        let log = data_dir.with_extension(format!(
            "{}.log",
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        let mut cmd = Command::new(workspace_bin("beed"));
        cmd.arg("serve")
            .arg("--data-dir")
            .arg(location)
            .args(["--listen", "127.0.0.1:0"])
            .args(args)
            .envs(envs.iter().map(|(k, v)| (k, v)))
            .env("LP_NUM_THREADS", "0")
            .env("MUJOCO_GL", "egl")
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()),
            );
        let proc = Listening::start(cmd, &log);
        assert!(
            proc.addr.starts_with("127.0.0.1:"),
            "not loopback: {}",
            proc.addr
        );
        let base = format!("http://{}", proc.addr);
        Daemon {
            addr: proc.addr.clone(),
            proc,
            data_dir: data_dir.to_path_buf(),
            log,
            client: Client {
                base,
                agent: ureq::AgentBuilder::new()
                    .timeout(Duration::from_secs(120))
                    .build(),
                token: None,
            },
        }
    }

    /// A client of the same daemon that sends `token` (it does not own the process).
    pub fn client(&self, token: Option<&str>) -> Client {
        Client {
            base: self.base.clone(),
            agent: self.agent.clone(),
            token: token.map(str::to_string),
        }
    }

    /// Sends SIGTERM and waits (≤ `secs`) for the exit; returns whether it exited with 0.
    pub fn terminate(&mut self, secs: u64) -> bool {
        let _ = Command::new("kill")
            .args(["-TERM", &self.proc.child.id().to_string()])
            .status();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(secs) {
            if let Ok(Some(st)) = self.proc.child.try_wait() {
                return st.success();
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        panic!("beed serve did not exit within {secs} s of SIGTERM");
    }

    /// `kill -9`.
    pub fn kill9(&mut self) {
        self.proc.child.kill().expect("kill -9");
        let _ = self.proc.child.wait();
    }

    /// Sends raw request bytes (for paths an HTTP client would normalise) and returns the status.
    pub fn raw_status(&self, request_line_path: &str) -> (u16, String) {
        self.raw_request(&format!(
            "GET {request_line_path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
            self.addr
        ))
    }

    /// Sends `head` (request line and headers, nothing else) and returns the status and the
    /// whole response text.
    pub fn raw_request(&self, head: &str) -> (u16, String) {
        let mut s = std::net::TcpStream::connect(&self.addr).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        s.write_all(head.as_bytes()).unwrap();
        let mut out = Vec::new();
        let _ = s.take(1 << 20).read_to_end(&mut out);
        let out = String::from_utf8_lossy(&out).into_owned();
        let status = out
            .split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .unwrap_or(0);
        (status, out)
    }

    /// The daemon's log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Client {
    /// Sends a request; any status comes back as a [`Resp`].
    pub fn request(&self, method: &str, path: &str, body: Option<(&str, &[u8])>) -> Resp {
        self.send(method, path, &[], body)
    }

    /// A body-less request with extra headers.
    pub fn request_with(&self, method: &str, path: &str, headers: &[(&str, &str)]) -> Resp {
        self.send(method, path, headers, None)
    }

    fn send(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: Option<(&str, &[u8])>,
    ) -> Resp {
        let mut req = self.agent.request(method, &format!("{}{path}", self.base));
        for (k, v) in headers {
            req = req.set(k, v);
        }
        if let Some(t) = &self.token {
            req = req.set("Authorization", &format!("Bearer {t}"));
        }
        let res = match body {
            Some((ctype, b)) => req.set("Content-Type", ctype).send_bytes(b),
            None => req.call(),
        };
        let r = match res {
            Ok(r) => r,
            Err(ureq::Error::Status(_, r)) => r,
            Err(e) => panic!("{method} {path}: {e}"),
        };
        let status = r.status();
        let sha256 = r.header("x-sha256").map(str::to_string);
        let content_type = r.header("content-type").unwrap_or("").to_string();
        let mut body = Vec::new();
        r.into_reader()
            .take(1 << 30)
            .read_to_end(&mut body)
            .expect("reading the body");
        Resp {
            status,
            body,
            sha256,
            content_type,
        }
    }

    /// GET.
    pub fn get(&self, path: &str) -> Resp {
        self.request("GET", path, None)
    }

    /// POST a JSON body.
    pub fn post_json(&self, path: &str, body: &serde_json::Value) -> Resp {
        self.request(
            "POST",
            path,
            Some(("application/json", body.to_string().as_bytes())),
        )
    }

    /// POST with no body.
    pub fn post(&self, path: &str) -> Resp {
        self.request("POST", path, Some(("application/json", b"")))
    }

    /// Opens the run's event stream; returns a reader of `(event, data)` pairs.
    pub fn events(&self, run: &str) -> EventStream {
        self.stream(&format!("/v1/runs/{run}/events"))
    }

    /// Subscribes to every run's events (`/v1/events`).
    pub fn all_events(&self) -> EventStream {
        self.stream("/v1/events")
    }

    fn stream(&self, path: &str) -> EventStream {
        let mut req = self.agent.get(&format!("{}{path}", self.base));
        if let Some(t) = &self.token {
            req = req.set("Authorization", &format!("Bearer {t}"));
        }
        let r = req.call().expect("events");
        assert!(r
            .header("content-type")
            .unwrap_or("")
            .starts_with("text/event-stream"));
        EventStream {
            lines: Box::new(BufReader::new(r.into_reader())),
        }
    }

    /// Polls the run's status until `pred` holds (at most `secs` seconds; panics after).
    pub fn wait_run(
        &self,
        run: &str,
        secs: u64,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let t0 = Instant::now();
        loop {
            let v = self.get(&format!("/v1/runs/{run}")).json();
            if pred(&v) {
                return v;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(secs),
                "run {run} did not get there in {secs} s: {v}"
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

/// Server-sent events, read line by line.
pub struct EventStream {
    lines: Box<dyn BufRead + Send>,
}

impl EventStream {
    /// The next `(event name, JSON data)`; `None` when the stream ends.
    pub fn next_event(&mut self) -> Option<(String, serde_json::Value)> {
        let (mut name, mut data) = (String::new(), String::new());
        loop {
            let mut line = String::new();
            if self.lines.read_line(&mut line).ok()? == 0 {
                return None;
            }
            let line = line.trim_end_matches(['\r', '\n']);
            if line.is_empty() {
                if !data.is_empty() {
                    return Some((
                        name,
                        serde_json::from_str(&data).expect("event data is JSON"),
                    ));
                }
                continue;
            }
            if let Some(v) = line.strip_prefix("event:") {
                name = v.trim().to_string();
            } else if let Some(v) = line.strip_prefix("data:") {
                data.push_str(v.trim_start());
            }
        }
    }
}

/// Runs `beed ARGS` with the extra environment `env` (an S3 server's variables, say): whether
/// it succeeded, and its stdout and stderr.
pub fn run_beed_with(env: &[(&str, String)], args: &[&str]) -> (bool, String) {
    let o = Command::new(workspace_bin("beed"))
        .args(args)
        .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    (o.status.success(), text)
}

/// [`run_beed_with`] that panics with the output unless `beed` succeeds.
pub fn beed_with(env: &[(&str, String)], args: &[&str]) -> String {
    let (ok, text) = run_beed_with(env, args);
    assert!(ok, "beed {args:?}: {text}");
    text
}

/// Pulls dataset `name` from `url` into `dir` with `beed pull`, as a training machine would,
/// checks every file, and asserts that it holds episodes `0..per_worker` of each of job
/// `job`'s `workers` workers (run ids `<job>-w<i>`) exactly once. Returns the reader.
pub fn pull_job_once(
    env: &[(&str, String)],
    url: &str,
    name: &str,
    dir: &Path,
    (job, workers, per_worker): (&str, u64, u64),
) -> schema::DatasetReader {
    let out = beed_with(env, &["pull", url, name, dir.to_str().unwrap()]);
    assert!(out.contains(&format!("pulled {name}@v")), "{out}");
    let r = schema::DatasetReader::open_version_dir(dir).unwrap();
    r.verify().unwrap();
    let mut got: Vec<(String, u64)> = r
        .episodes()
        .iter()
        .map(|e| (e.meta.run_id.clone(), e.meta.run_episode_index))
        .collect();
    got.sort();
    let want: Vec<(String, u64)> = (0..workers)
        .flat_map(|i| (0..per_worker).map(move |k| (format!("{job}-w{i}"), k)))
        .collect();
    assert_eq!(got, want, "each requested episode exactly once");
    r
}

/// A `tiny` run config: small models, short episodes, few examples.
pub fn tiny_run(run_id: &str, dataset: &str, episodes: usize) -> serde_json::Value {
    serde_json::json!({
        "run_id": run_id,
        "dataset": dataset,
        "domain": "blocks",
        "method": "bee",
        "preset": "tiny",
        "episodes": episodes,
        "episode_length": 10,
        "examples": 4,
        "version_every": 2,
    })
}

/// Lower-case hex sha256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The `p`-th percentile (0–100) of `v` (sorted in place), nearest rank.
pub fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    if v.is_empty() {
        return f64::NAN;
    }
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}

/// A child process that prints `listening on ADDR` (to stderr or stdout) once it serves: the
/// fake Panda bridge (`beed fake-bridge`) or the Python bridge. Killed when dropped.
pub struct Listening {
    /// The child process.
    pub child: Child,
    /// `host:port` it printed.
    pub addr: String,
    /// Its combined stdout/stderr log.
    pub log: PathBuf,
}

impl Listening {
    /// Starts `cmd` with its output in `log` and waits (≤ 60 s) for its `listening on` line.
    pub fn start(mut cmd: Command, log: &Path) -> Listening {
        let f = std::fs::File::create(log).expect("log file");
        let mut child = cmd
            .stdout(f.try_clone().expect("log file"))
            .stderr(f)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {cmd:?}: {e}"));
        let t0 = Instant::now();
        loop {
            let text = std::fs::read_to_string(log).unwrap_or_default();
            if let Some(rest) = text.split("listening on ").nth(1) {
                let addr = rest.split_whitespace().next().unwrap_or_default();
                let addr = addr.trim_start_matches("http://").to_string();
                return Listening {
                    child,
                    addr,
                    log: log.to_path_buf(),
                };
            }
            if let Ok(Some(st)) = child.try_wait() {
                panic!("{cmd:?} exited ({st}) before listening:\n{text}");
            }
            if t0.elapsed() > Duration::from_secs(60) {
                let _ = child.kill();
                panic!("{cmd:?} printed no 'listening on' line in 60 s:\n{text}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// `beed fake-bridge --listen LISTEN` with `--fault` for each of `faults`.
    pub fn fake_bridge(listen: &str, faults: &[&str], log: &Path) -> Listening {
        let mut cmd = Command::new(workspace_bin("beed"));
        cmd.args(["fake-bridge", "--listen", listen])
            .env("MUJOCO_GL", "egl");
        for f in faults {
            cmd.args(["--fault", f]);
        }
        Listening::start(cmd, log)
    }

    /// Waits (≤ `secs`) for the process to exit; its status.
    pub fn wait_exit(&mut self, secs: u64) -> Option<std::process::ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(secs) {
            if let Ok(Some(st)) = self.child.try_wait() {
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for Listening {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A robot section for a bridge at `addr`, with the fake's workspace box.
pub fn fake_robot_section(addr: &str) -> serde_json::Value {
    serde_json::json!({
        "bridge": addr,
        "workspace_low": [0.25, -0.2, 0.02],
        "workspace_high": [0.75, 0.28, 0.2],
    })
}

/// Writes `k` example photos of the fake robot's scene into `dir` (`beed fake-bridge --examples`).
pub fn fake_robot_examples(dir: &Path, k: usize) {
    let out = Command::new(workspace_bin("beed"))
        .args([
            "fake-bridge",
            "--examples",
            &k.to_string(),
            "--examples-out",
        ])
        .arg(dir)
        .env("MUJOCO_GL", "egl")
        .output()
        .expect("beed fake-bridge --examples");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A `multipart/form-data` body of `(field, file name, bytes)` parts (PNG files when named).
pub fn multipart(parts: &[(&str, &str, &[u8])]) -> (String, Vec<u8>) {
    let b = "beedboundary7f3a";
    let mut body = Vec::new();
    for (field, fname, bytes) in parts {
        body.extend(format!("--{b}\r\nContent-Disposition: form-data; name=\"{field}\"").bytes());
        if !fname.is_empty() {
            body.extend(format!("; filename=\"{fname}\"\r\nContent-Type: image/png").bytes());
        }
        body.extend(b"\r\n\r\n");
        body.extend_from_slice(bytes);
        body.extend(b"\r\n");
    }
    body.extend(format!("--{b}--\r\n").bytes());
    (format!("multipart/form-data; boundary={b}"), body)
}

/// The test venv's python (`BEED_TEST_PYTHON`, else `$BEED_CACHE/venv-test`, default
/// `~/.cache/beed/venv-test`), as `scripts/setup.sh --test` builds it.
pub fn test_python() -> PathBuf {
    std::env::var_os("BEED_TEST_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            let cache = std::env::var_os("BEED_CACHE")
                .map(PathBuf::from)
                .unwrap_or_else(|| {
                    PathBuf::from(std::env::var_os("HOME").expect("HOME")).join(".cache/beed")
                });
            cache.join("venv-test/bin/python")
        })
}
