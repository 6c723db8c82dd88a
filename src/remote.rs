//! The command line as a client of a running server: `ingest --server URL`
//! and `search --server URL`.

use std::collections::HashSet;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use heatseek_store::content_hash;
use serde_json::{json, Value};

/// One answer: status and JSON body.
pub struct Answer {
    pub status: u16,
    pub body: Value,
    pub retry_after: Option<u64>,
}

pub struct Client {
    base: String,
    key: Option<String>,
    agent: ureq::Agent,
}

impl Client {
    pub fn new(base: &str, key: Option<String>) -> Client {
        Client {
            base: base.trim_end_matches('/').to_string(),
            key,
            agent: ureq::AgentBuilder::new()
                .timeout(Duration::from_secs(3600))
                .build(),
        }
    }

    /// Sends a request; transport errors are errors, HTTP errors are answers.
    pub fn call(&self, method: &str, path: &str, body: Option<&[u8]>) -> anyhow::Result<Answer> {
        let url = format!("{}{}", self.base, path);
        let mut req = self.agent.request(method, &url);
        if let Some(k) = &self.key {
            req = req.set("Authorization", &format!("Bearer {k}"));
        }
        let result = match body {
            Some(b) => req
                .set("Content-Type", "application/octet-stream")
                .send_bytes(b),
            None => req.call(),
        };
        let resp = match result {
            Ok(r) => r,
            Err(ureq::Error::Status(_, r)) => r,
            Err(e) => return Err(anyhow::anyhow!("{method} {url}: {e}")),
        };
        let status = resp.status();
        let retry_after = resp.header("retry-after").and_then(|v| v.parse().ok());
        let text = resp.into_string().context("reading the answer")?;
        let body = serde_json::from_str(&text).unwrap_or(Value::String(text));
        Ok(Answer {
            status,
            body,
            retry_after,
        })
    }

    /// As [`Client::call`], retrying 429 and 503 answers (after their
    /// `Retry-After`, at most `tries` times).
    pub fn call_retrying(
        &self,
        method: &str,
        path: &str,
        body: Option<&[u8]>,
        tries: usize,
    ) -> anyhow::Result<Answer> {
        let mut attempt = 0;
        loop {
            let a = self.call(method, path, body)?;
            attempt += 1;
            if (a.status == 429 || a.status == 503) && attempt < tries {
                let wait = a.retry_after.unwrap_or(1).clamp(1, 60) * attempt as u64;
                std::thread::sleep(Duration::from_secs(wait.min(60)));
                continue;
            }
            return Ok(a);
        }
    }
}

fn error_text(a: &Answer) -> (String, String) {
    (
        a.body["error"]["code"]
            .as_str()
            .unwrap_or("http_error")
            .to_string(),
        a.body["error"]["message"]
            .as_str()
            .map(String::from)
            .unwrap_or_else(|| format!("HTTP {}: {}", a.status, a.body)),
    )
}

pub fn encode_query(s: &str) -> String {
    percent_encoding::utf8_percent_encode(s, percent_encoding::NON_ALPHANUMERIC).to_string()
}

/// `heatseek ingest PATH… --server URL`: uploads with `--jobs` requests in
/// flight (each waits for its task), skipping content the library holds,
/// retrying 429/503, then trains a vocabulary if there is none.
pub fn ingest(
    args: &crate::ingest::Args,
    base: &str,
    files: &[(PathBuf, PathBuf)],
) -> anyhow::Result<ExitCode> {
    let start = Instant::now();
    let client = Arc::new(Client::new(base, args.key.clone()));
    let json_out = args.json;
    // Content already stored.
    let mut known = HashSet::new();
    if !args.allow_duplicates {
        let mut after: Option<u64> = None;
        loop {
            let path = match after {
                Some(a) => format!("/shapes?limit=1000&after={a}"),
                None => "/shapes?limit=1000".to_string(),
            };
            let a = client.call_retrying("GET", &path, None, 10)?;
            anyhow::ensure!(a.status == 200, "listing shapes: {}", error_text(&a).1);
            for s in a.body["results"].as_array().into_iter().flatten() {
                if let Some(h) = s["content_hash"].as_str() {
                    known.insert(h.to_string());
                }
            }
            match a.body["next"].as_u64() {
                Some(n) => after = Some(n),
                None => break,
            }
        }
    }
    let jobs = args.jobs.unwrap_or(2).max(1);
    let queue = Arc::new(Mutex::new(std::collections::VecDeque::from(files.to_vec())));
    let known = Arc::new(Mutex::new(known));
    // (ingested, skipped as byte-identical, failures, duplicates of a
    // stored mesh: name, shape, skipped).
    let report = Arc::new(Mutex::new((
        0usize,
        0usize,
        Vec::<(String, String, String)>::new(),
        Vec::<(String, u64, bool)>::new(),
    )));
    let progress = if json_out {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(files.len() as u64)
    };
    let handles: Vec<_> = (0..jobs)
        .map(|_| {
            let (client, queue, known, report, bar) = (
                client.clone(),
                queue.clone(),
                known.clone(),
                report.clone(),
                progress.clone(),
            );
            let collection = args.collection.clone();
            let from_folder = args.collection_from_folder;
            let on_duplicate = args.on_duplicate.clone();
            std::thread::spawn(move || loop {
                let next = queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front();
                let Some((root, path)) = next else { break };
                bar.inc(1);
                let name = path
                    .strip_prefix(&root)
                    .unwrap_or(&path)
                    .to_string_lossy()
                    .into_owned();
                let bytes = crate::ingest::read_model(&path);
                let mut r = report.lock().unwrap_or_else(|e| e.into_inner());
                let bytes = match bytes {
                    Ok(b) => b,
                    Err(e) => {
                        r.2.push((name, "unreadable".into(), e));
                        continue;
                    }
                };
                if !known
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .insert(content_hash(&bytes))
                {
                    r.1 += 1;
                    if json_out {
                        println!("{}", json!({"event": "skipped", "file": path, "reason": "already in the library"}));
                    }
                    continue;
                }
                drop(r);
                let collection = if from_folder {
                    path.parent()
                        .and_then(|p| p.file_name())
                        .map(|n| n.to_string_lossy().into_owned())
                } else {
                    collection.clone()
                };
                let file_name = path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let mut url = format!(
                    "/shapes?wait=true&name={}&filename={}",
                    encode_query(&name),
                    encode_query(&file_name)
                );
                if let Some(c) = collection {
                    url.push_str(&format!("&collection={}", encode_query(&c)));
                }
                url.push_str(&format!("&on_duplicate={on_duplicate}"));
                let answer = client.call_retrying("POST", &url, Some(&bytes), 20);
                let mut r = report.lock().unwrap_or_else(|e| e.into_inner());
                match answer {
                    Ok(a) if a.status < 300 && a.body["task"]["status"] != "failed" => {
                        let task = &a.body["task"];
                        let skipped = task["skipped"].as_bool().unwrap_or(false);
                        if let Some(of) = task["duplicate_of"].as_u64() {
                            r.3.push((name.clone(), of, skipped));
                        }
                        if !skipped {
                            r.0 += 1;
                        }
                        if json_out {
                            let event = if skipped { "duplicate" } else { "succeeded" };
                            println!("{}", json!({"event": event, "name": name, "shape": a.body["shape"], "task": task["id"], "duplicate_of": task["duplicate_of"]}));
                        }
                    }
                    Ok(a) => {
                        let (code, message) = if a.status < 300 {
                            (
                                a.body["task"]["error"]["code"].as_str().unwrap_or("").to_string(),
                                a.body["task"]["error"]["message"].as_str().unwrap_or("").to_string(),
                            )
                        } else {
                            error_text(&a)
                        };
                        if json_out {
                            println!("{}", json!({"event": "failed", "name": name, "error": {"code": code, "message": message}}));
                        }
                        r.2.push((name, code, message));
                    }
                    Err(e) => {
                        r.2.push((name, "transport".into(), e.to_string()));
                    }
                }
            })
        })
        .collect();
    for h in handles {
        let _ = h.join();
    }
    progress.finish_and_clear();
    let (ok, skipped, failures, duplicates) =
        std::mem::take(&mut *report.lock().unwrap_or_else(|e| e.into_inner()));
    // Train at the end when there is no vocabulary, or when asked.
    if !args.no_train && ok + skipped > 0 {
        let v = client.call_retrying("GET", "/vocabulary", None, 10)?;
        if v.body["current"].is_null() || args.retrain {
            let a = client.call_retrying("POST", "/vocabulary/retrain?wait=true", Some(b""), 10)?;
            if json_out {
                println!("{}", json!({"event": "trained", "task": a.body["task"]}));
            } else if a.status >= 300 {
                eprintln!("retrain: {}", error_text(&a).1);
            }
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    if json_out {
        println!(
            "{}",
            json!({"event": "done", "succeeded": ok, "skipped": skipped, "failed": failures.len(), "seconds": seconds})
        );
    } else {
        println!(
            "{ok} ingested, {} failed, {skipped} skipped in {seconds:.1} s ({:.2} shapes/s) through {base}",
            failures.len(),
            ok as f64 / seconds.max(1e-9)
        );
        for (name, of, skipped) in &duplicates {
            let what = if *skipped { "skipped" } else { "kept" };
            println!("  duplicate ({what}): {name}: the same mesh as shape {of}");
        }
        for (n, c, m) in &failures {
            println!("  failed: {n}: {c}: {m}");
        }
    }
    Ok(if failures.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
