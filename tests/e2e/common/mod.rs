//! The real `heatseek serve` on an ephemeral loopback port, and a small HTTP
//! client for the end-to-end tests.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

pub struct Server {
    pub child: Child,
    pub base: String,
}

impl Server {
    /// Starts `heatseek serve` on the store in `data`, with extra environment
    /// (configuration overrides), and waits until it listens.
    pub fn start(data: &Path, env: &[(&str, &str)]) -> Server {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_heatseek"));
        cmd.arg("serve")
            .arg("--data")
            .arg(data)
            .args(["--bind", "127.0.0.1:0"])
            .env("HEATSEEK_LOG", "warn")
            .env("HEATSEEK_WORKER__AUTO_TRAIN_AFTER", "0")
            .env("HEATSEEK_PIPELINE__EIGENPAIRS", "120")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().expect("spawn heatseek serve");
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        out.read_line(&mut line).expect("first line");
        let base = line
            .trim()
            .strip_prefix("heatseek listening on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_string();
        // Keep draining stdout so the server never blocks on it.
        std::thread::spawn(move || {
            let mut sink = Vec::new();
            let _ = out.read_to_end(&mut sink);
        });
        let server = Server { child, base };
        // Searches rank scaled once the radii are computed after the start
        // (`starting` until then): the tests compare scaled rankings.
        within(Duration::from_secs(120), "radii computed", || {
            get(&server.url("/health")).json()["status"] != "starting"
        });
        server
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// SIGTERM, then waits for a clean exit.
    pub fn stop(mut self) {
        let status = terminate(&mut self.child, "server");
        assert!(status.success(), "graceful exit, got {status}");
        std::mem::forget(self);
    }
}

/// Sends SIGTERM to `child` and waits (at most a minute) for it to exit.
pub fn terminate(child: &mut Child, what: &str) -> std::process::ExitStatus {
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{what} did not stop"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One HTTP answer.
pub struct Answer {
    pub status: u16,
    pub content_type: String,
    pub headers: Vec<(String, String)>,
    pub bytes: Vec<u8>,
}

impl Answer {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.bytes).unwrap_or_else(|e| {
            panic!(
                "not JSON ({e}): {:?}",
                String::from_utf8_lossy(&self.bytes[..self.bytes.len().min(300)])
            )
        })
    }

    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    /// The error body's code (and checks the body is the JSON error shape).
    pub fn error_code(&self) -> String {
        let v = self.json();
        assert!(
            v["error"]["message"]
                .as_str()
                .is_some_and(|m| !m.is_empty()),
            "{v}"
        );
        v["error"]["code"].as_str().expect("error code").to_string()
    }
}

pub fn call(
    method: &str,
    url: &str,
    body: Option<(&[u8], &str)>,
    headers: &[(&str, &str)],
) -> Answer {
    let agent = ureq::AgentBuilder::new()
        .timeout(Duration::from_secs(300))
        .build();
    let mut req = agent.request(method, url);
    for (k, v) in headers {
        req = req.set(k, v);
    }
    let result = match body {
        Some((bytes, ct)) => req.set("Content-Type", ct).send_bytes(bytes),
        None => req.call(),
    };
    let resp = match result {
        Ok(r) => r,
        Err(ureq::Error::Status(_, r)) => r,
        Err(e) => panic!("{method} {url}: {e}"),
    };
    let status = resp.status();
    let content_type = resp.header("content-type").unwrap_or("").to_string();
    let headers = resp
        .headers_names()
        .into_iter()
        .map(|n| {
            let v = resp.header(&n).unwrap_or("").to_string();
            (n, v)
        })
        .collect();
    let mut bytes = Vec::new();
    resp.into_reader().read_to_end(&mut bytes).unwrap();
    Answer {
        status,
        content_type,
        headers,
        bytes,
    }
}

pub fn get(url: &str) -> Answer {
    call("GET", url, None, &[])
}

/// A multipart/form-data body of files (field name, file name, bytes).
pub fn multipart(files: &[(&str, &str, &[u8])]) -> (Vec<u8>, String) {
    let boundary = "heatseek-test-boundary-7d3f";
    let mut body = Vec::new();
    for (field, name, bytes) in files {
        body.extend_from_slice(
            format!(
                "--{boundary}\r\nContent-Disposition: form-data; name=\"{field}\"; filename=\"{name}\"\r\nContent-Type: application/octet-stream\r\n\r\n"
            )
            .as_bytes(),
        );
        body.extend_from_slice(bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    (body, format!("multipart/form-data; boundary={boundary}"))
}

/// A `heatseek worker` process, its log in a file.
pub struct WorkerProcess {
    pub child: Child,
    pub log: std::path::PathBuf,
}

impl WorkerProcess {
    pub fn start(dir: &Path, name: &str, env: &[(&str, &str)]) -> WorkerProcess {
        Self::start_with(dir, name, env, false)
    }

    /// A worker whose stdin is a pipe ([`WorkerProcess::send`]), for the
    /// fault points that hold until a line arrives.
    pub fn start_held(dir: &Path, name: &str, env: &[(&str, &str)]) -> WorkerProcess {
        Self::start_with(dir, name, env, true)
    }

    /// Writes `line` to the worker's stdin.
    pub fn send(&mut self, line: &str) {
        let stdin = self.child.stdin.as_mut().expect("started with start_held");
        writeln!(stdin, "{line}").unwrap();
        stdin.flush().unwrap();
    }

    /// How many times `text` occurs in the log.
    pub fn count(&self, text: &str) -> usize {
        self.log().matches(text).count()
    }

    fn start_with(dir: &Path, name: &str, env: &[(&str, &str)], piped: bool) -> WorkerProcess {
        let log = dir.join(format!("{name}.log"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_heatseek"));
        cmd.arg("worker")
            .arg("--data")
            .arg(dir.join(name))
            .args(["--health-s", "1"])
            .env("HEATSEEK_LOG", "info")
            .env("HEATSEEK_WORKER__AUTO_TRAIN_AFTER", "0")
            .env("HEATSEEK_PIPELINE__EIGENPAIRS", "120")
            .env("HEATSEEK_PIPELINE__THREADS", "1")
            .stdin(if piped { Stdio::piped() } else { Stdio::null() })
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap());
        for (k, v) in env {
            cmd.env(k, v);
        }
        WorkerProcess {
            child: cmd.spawn().expect("spawn heatseek worker"),
            log,
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn log(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    /// SIGTERM, and a clean exit within a minute; returns the log.
    pub fn stop(mut self) -> String {
        let status = terminate(&mut self.child, "worker");
        let log = self.log();
        assert!(status.success(), "clean exit, got {status}: {log}");
        std::mem::forget(self);
        log
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A SQL query's first column of every row, as text (the test reads the
/// lease columns, which the HTTP API does not show).
pub fn sql(url: &str, query: &str) -> Vec<String> {
    let (url, query) = (url.to_string(), query.to_string());
    std::thread::spawn(move || {
        let mut c = postgres::Client::connect(&url, postgres::NoTls).unwrap();
        c.query(query.as_str(), &[])
            .unwrap()
            .iter()
            .map(|r| r.get::<_, String>(0))
            .collect()
    })
    .join()
    .unwrap()
}

/// Polls `f` until it is true; returns how long it took, or panics after `limit`.
pub fn within(limit: Duration, what: &str, mut f: impl FnMut() -> bool) -> Duration {
    let start = Instant::now();
    loop {
        if f() {
            return start.elapsed();
        }
        assert!(start.elapsed() < limit, "{what}: not within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs `cmd` to its end; asserts that it succeeded (with its stderr in the
/// message) and returns its output.
pub fn succeeds(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().expect("run heatseek");
    assert!(
        out.status.success(),
        "{:?} failed ({}): {}",
        cmd.get_args().collect::<Vec<_>>(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}
