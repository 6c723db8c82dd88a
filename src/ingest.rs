//! `heatseek ingest PATH… [--data DIR]`: bulk ingest of files and folders
//! into the store, through the same persisted task queue and worker as the
//! server; trains the vocabulary at its end. `heatseek retrain`: trains a new
//! vocabulary from the stored summaries and switches to it.
//!
//! With `--json`, one event per line on stdout: `enqueued` (the upload is on
//! disk: acknowledged), `skipped` (bytes already stored), `duplicate` (a mesh
//! already stored, skipped by `--on-duplicate skip`), `succeeded` (with
//! `duplicate_of` when its mesh was already stored), `failed`, `trained`,
//! `done`.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use heatseek_ingest::{Library, Retrained, Worker};
use heatseek_store::{content_hash, NewUpload, RetrainTask, Task, TaskKind, TaskStatus};
use serde_json::json;

use crate::config::Config;

/// Options every command that opens the store shares.
#[derive(clap::Args, Debug, Clone)]
pub struct StoreArgs {
    /// Configuration file (TOML) overriding config/default.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The store's directory (default: `data` of the configuration,
    /// `heatseek-data` in the working folder).
    #[arg(long)]
    pub data: Option<PathBuf>,
}

impl StoreArgs {
    pub fn config(&self) -> anyhow::Result<Config> {
        let mut c = Config::load(self.config.as_deref())?;
        if let Some(d) = &self.data {
            c.data = d.clone();
        }
        Ok(c)
    }
}

/// Opens the store and loads the library from it.
pub fn open_library(config: &Config) -> anyhow::Result<Arc<Library>> {
    Ok(Arc::new(Library::open_with(
        open_configured_store(config)?,
        config.pipeline.clone(),
        config.vocabulary.clone(),
        config.ranking.clone(),
    )?))
}

/// [`open_library`] for `heatseek serve`: the neighbourhood radii are
/// computed by a thread of their own after it returns (searches answer
/// meanwhile, saying that they are not scaled yet).
pub fn open_library_serving(config: &Config) -> anyhow::Result<Arc<Library>> {
    let library = Arc::new(Library::open_serving(
        open_configured_store(config)?,
        config.pipeline.clone(),
        config.vocabulary.clone(),
        config.ranking.clone(),
    )?);
    heatseek_ingest::spawn_radii_builder(&library)?;
    Ok(library)
}

/// [`open_library`] without the search indexes (`heatseek worker`).
pub fn open_library_for_ingest(config: &Config) -> anyhow::Result<Arc<Library>> {
    Ok(Arc::new(Library::open_for_ingest(
        open_configured_store(config)?,
        config.pipeline.clone(),
        config.vocabulary.clone(),
        config.ranking.clone(),
    )?))
}

fn open_configured_store(config: &Config) -> anyhow::Result<Arc<dyn heatseek_store::Store>> {
    heatseek_store::open_store(&config.data, &config.store).with_context(|| {
        if config.store.url.trim().is_empty() {
            format!("opening the store at {}", config.data.display())
        } else {
            "opening the PostgreSQL store of [store] url".to_string()
        }
    })
}

#[derive(clap::Args)]
pub struct Args {
    /// Mesh files and folders (searched recursively for .obj .gltf .glb .off
    /// .ply .stl). With none, only the tasks already queued are run.
    pub(crate) paths: Vec<PathBuf>,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    /// Put every shape in this collection.
    #[arg(long)]
    pub(crate) collection: Option<String>,
    /// Put each shape in the collection named by its file's folder.
    #[arg(long, conflicts_with = "collection")]
    pub(crate) collection_from_folder: bool,
    /// Ingest files whose bytes are already in the library again.
    #[arg(long)]
    pub(crate) allow_duplicates: bool,
    /// What to do with a file whose mesh (after repair: the same vertices
    /// and faces, in any order or format) is already stored: `keep` stores
    /// it again and reports it, `skip` stores nothing and reports it.
    #[arg(long, default_value = "keep", value_parser = ["keep", "skip"])]
    pub(crate) on_duplicate: String,
    /// Uploads acknowledged per transaction.
    #[arg(long, default_value_t = 32)]
    pub(crate) batch: usize,
    /// Models processed at once (default: one per core; each eigen solve
    /// then gets cores / jobs threads). With --server: uploads in flight.
    #[arg(long, visible_alias = "workers")]
    pub(crate) jobs: Option<usize>,
    /// Ingest through a running server's API instead of opening the store
    /// (e.g. http://127.0.0.1:7878).
    #[arg(long, conflicts_with = "data")]
    pub(crate) server: Option<String>,
    /// The server's admin key (also HEATSEEK_KEY).
    #[arg(long, env = "HEATSEEK_KEY", hide_env_values = true)]
    pub(crate) key: Option<String>,
    /// Do not train a vocabulary at the end.
    #[arg(long)]
    pub(crate) no_train: bool,
    /// Train a new vocabulary at the end even if the current one is fresh.
    #[arg(long, conflicts_with = "no_train")]
    pub(crate) retrain: bool,
    /// One JSON event per line on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

pub const EXTENSIONS: [&str; 6] = ["obj", "gltf", "glb", "off", "ply", "stl"];

/// A model file's bytes as they will be stored: a `.gltf`'s external
/// buffers are embedded now, while its folder is at hand (the queue keeps
/// only the file's bytes).
pub fn read_model(path: &Path) -> Result<Vec<u8>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let gltf = path
        .extension()
        .is_some_and(|x| x.eq_ignore_ascii_case("gltf"));
    match (gltf, path.parent()) {
        (true, Some(folder)) => {
            heatseek_mesh::embed_external_buffers(&bytes, folder).map_err(|e| e.to_string())
        }
        _ => Ok(bytes),
    }
}

/// Mesh files under `paths`, each with the root it was found under.
pub fn collect(paths: &[PathBuf]) -> anyhow::Result<Vec<(PathBuf, PathBuf)>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(PathBuf, PathBuf)>) -> anyhow::Result<()> {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .collect::<Result<_, _>>()?;
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out)?;
            } else if p
                .extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| EXTENSIONS.contains(&x.to_ascii_lowercase().as_str()))
            {
                out.push((root.to_path_buf(), p));
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            walk(p, p, &mut out)?;
        } else if p.is_file() {
            out.push((p.parent().unwrap_or(Path::new("")).to_path_buf(), p.clone()));
        } else {
            anyhow::bail!("{} is neither a file nor a folder", p.display());
        }
    }
    Ok(out)
}

struct Counts {
    succeeded: usize,
    failed: usize,
    /// (name, code, message) of each failure.
    failures: Vec<(String, String, String)>,
    /// (name, the shape it repeats, whether it was skipped) of each upload
    /// whose mesh was already stored.
    duplicates: Vec<(String, u64, bool)>,
}

fn emit(json: bool, value: serde_json::Value) {
    if json {
        println!("{value}");
    }
}

/// A local bulk ingest (`--server` goes to `remote::ingest` instead).
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let start = Instant::now();
    let mut config = args.store.config()?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = args.jobs.unwrap_or(cores).max(1);
    config.worker.threads = jobs;
    config.pipeline.threads = (cores / jobs).max(1);
    // The end of a bulk ingest trains; no vocabulary half-way.
    config.worker.auto_train_after = 0;
    let library = open_library(&config)?;
    let store = library.store().clone();
    let files = collect(&args.paths)?;

    let progress = if args.json {
        indicatif::ProgressBar::hidden()
    } else {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} shapes ({per_sec}, eta {eta}) {msg}",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        bar
    };
    let counts = Arc::new(Mutex::new(Counts {
        succeeded: 0,
        failed: 0,
        failures: Vec::new(),
        duplicates: Vec::new(),
    }));
    let on_duplicate: heatseek_store::DuplicatePolicy = args
        .on_duplicate
        .parse()
        .map_err(|e: String| anyhow::anyhow!(e))?;
    let listener = {
        let (counts, bar, json) = (counts.clone(), progress.clone(), args.json);
        Arc::new(move |task: &Task| {
            let mut c = counts.lock().unwrap_or_else(|e| e.into_inner());
            let TaskKind::Ingest(t) = &task.kind else {
                return;
            };
            bar.inc(1);
            match task.status {
                TaskStatus::Succeeded => {
                    if let Some(of) = task.duplicate_of {
                        c.duplicates.push((t.name.clone(), of, task.skipped()));
                    }
                    if task.skipped() {
                        emit(
                            json,
                            json!({"event": "duplicate", "task": task.id, "name": t.name,
                                   "duplicate_of": task.duplicate_of, "skipped": true}),
                        );
                        return;
                    }
                    c.succeeded += 1;
                    emit(
                        json,
                        json!({"event": "succeeded", "task": task.id, "shape": t.shape,
                               "name": t.name, "stages": task.stages,
                               "duplicate_of": task.duplicate_of}),
                    );
                }
                _ => {
                    c.failed += 1;
                    let e = task.error.clone();
                    c.failures.push((
                        t.name.clone(),
                        e.as_ref().map_or_else(String::new, |e| e.code.clone()),
                        e.as_ref().map_or_else(String::new, |e| e.message.clone()),
                    ));
                    if !json {
                        bar.println(format!(
                            "failed: {}: {}",
                            t.name,
                            e.as_ref().map_or("", |e| e.message.as_str())
                        ));
                    }
                    emit(
                        json,
                        json!({"event": "failed", "task": task.id, "shape": t.shape,
                               "name": t.name, "error": e}),
                    );
                }
            }
        }) as heatseek_ingest::Listener
    };
    let pending = store.unfinished_tasks()?;
    progress.set_length(pending.len() as u64);
    let worker = Worker::start(
        library.clone(),
        config.mesh.clone(),
        config.worker.clone(),
        Some(listener),
    )?;

    // Off a terminal (and without --json), a plain line every 10 s.
    let ticker = (!args.json && !std::io::IsTerminal::is_terminal(&std::io::stderr())).then(|| {
        let (bar, stop) = (
            progress.clone(),
            Arc::new(std::sync::atomic::AtomicBool::new(false)),
        );
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let begin = Instant::now();
            while !flag.load(std::sync::atomic::Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(250));
                if begin.elapsed().as_millis() % 10_000 < 250 {
                    let (done, total) = (bar.position(), bar.length().unwrap_or(0));
                    let rate = done as f64 / begin.elapsed().as_secs_f64().max(1e-9);
                    let eta = (total.saturating_sub(done)) as f64 / rate.max(1e-9);
                    eprintln!(
                        "ingest: {done}/{total} shapes, {rate:.2} shapes/s, eta {:.0} s",
                        eta
                    );
                }
            }
        });
        (stop, handle)
    });
    // Content already in the library, or already queued, is skipped.
    let mut known: HashSet<String> = HashSet::new();
    if !args.allow_duplicates {
        store.scan_shapes(&mut |r| {
            known.insert(r.content_hash);
            Ok(())
        })?;
        for t in &pending {
            if let TaskKind::Ingest(i) = &t.kind {
                known.insert(i.upload.clone());
            }
        }
    }
    let mut skipped = 0usize;
    let mut enqueued = 0usize;
    let mut ours: Vec<heatseek_store::TaskId> = Vec::new();
    for chunk in files.chunks(args.batch.max(1)) {
        // Back-pressure: keep at most two batches waiting in memory.
        while worker.queue_len() > 2 * args.batch.max(1) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut uploads = Vec::new();
        for (root, path) in chunk {
            let read = read_model(path);
            let bytes = match read {
                Ok(b) => b,
                Err(e) => {
                    let mut c = counts.lock().unwrap_or_else(|e| e.into_inner());
                    c.failed += 1;
                    c.failures
                        .push((path.display().to_string(), "unreadable".into(), e.clone()));
                    drop(c);
                    emit(
                        args.json,
                        json!({"event": "failed", "file": path, "error": {"code": "unreadable", "message": e}}),
                    );
                    continue;
                }
            };
            if !args.allow_duplicates && !known.insert(content_hash(&bytes)) {
                skipped += 1;
                emit(
                    args.json,
                    json!({"event": "skipped", "file": path, "reason": "already in the library"}),
                );
                continue;
            }
            let name = path
                .strip_prefix(root)
                .unwrap_or(path)
                .to_string_lossy()
                .into_owned();
            let collection = if args.collection_from_folder {
                path.parent()
                    .and_then(|p| p.file_name())
                    .map(|n| n.to_string_lossy().into_owned())
            } else {
                args.collection.clone()
            };
            uploads.push(NewUpload {
                bytes,
                name,
                file_name: path.file_name().map(|n| n.to_string_lossy().into_owned()),
                format: None,
                collection,
                on_duplicate,
            });
        }
        if uploads.is_empty() {
            continue;
        }
        let tasks = store.enqueue_ingest(uploads)?;
        progress.inc_length(tasks.len() as u64);
        for t in &tasks {
            if let TaskKind::Ingest(i) = &t.kind {
                emit(
                    args.json,
                    json!({"event": "enqueued", "task": t.id, "shape": i.shape, "name": i.name,
                           "hash": i.upload}),
                );
            }
        }
        enqueued += tasks.len();
        ours.extend(tasks.iter().map(|t| t.id));
        worker.submit(&tasks.iter().map(|t| t.id).collect::<Vec<_>>());
    }
    if store.shared() {
        // Other processes' tasks count in the shared queue: wait for ours
        // (those found unfinished, and those enqueued now), whoever runs them.
        for id in pending.iter().map(|t| t.id).chain(ours) {
            worker.wait_for(id, Duration::from_secs(7 * 86_400))?;
        }
    } else {
        worker.wait_idle();
    }
    worker.shutdown();
    progress.finish_and_clear();
    if let Some((stop, handle)) = ticker {
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        let _ = handle.join();
    }

    // Train at the end when there is no vocabulary yet, when the library has
    // more than doubled since the current one, or when asked.
    let mut trained = None;
    if !args.no_train && !library.is_empty() {
        let stale = library
            .vocabulary()
            .is_none_or(|v| library.len() as u64 > 2 * v.trained_on);
        if stale || args.retrain {
            if !args.json {
                eprintln!("training a vocabulary on {} shapes…", library.len());
            }
            let lease = Duration::from_secs(config.worker.lease_s.max(1));
            let v = retrain_as_task(&library, RetrainTask::default(), args.json, lease)?;
            trained = Some(v);
        }
    }
    let c = counts.lock().unwrap_or_else(|e| e.into_inner());
    let seconds = start.elapsed().as_secs_f64();
    emit(
        args.json,
        json!({"event": "done", "enqueued": enqueued, "succeeded": c.succeeded,
               "failed": c.failed, "skipped": skipped,
               "duplicates": c.duplicates.len(),
               "duplicates_skipped": c.duplicates.iter().filter(|d| d.2).count(),
               "shapes": library.len(),
               "vocabulary": trained.or(library.vocabulary().map(|v| v.version)),
               "seconds": seconds}),
    );
    if !args.json {
        println!(
            "{} enqueued, {} ingested, {} failed, {} skipped in {:.1} s ({:.2} shapes/s); library: {} shapes, vocabulary {}",
            enqueued,
            c.succeeded,
            c.failed,
            skipped,
            seconds,
            c.succeeded as f64 / seconds.max(1e-9),
            library.len(),
            library
                .vocabulary()
                .map_or("none".to_string(), |v| format!("v{} ({} words)", v.version, v.vocabulary.words()))
        );
    }
    if !args.json {
        if !c.duplicates.is_empty() {
            let skipped = c.duplicates.iter().filter(|d| d.2).count();
            println!(
                "{} with a mesh already stored ({} kept, {} skipped; --on-duplicate):",
                c.duplicates.len(),
                c.duplicates.len() - skipped,
                skipped
            );
            for (name, of, skipped) in &c.duplicates {
                let what = if *skipped { "skipped" } else { "kept" };
                println!("  duplicate ({what}): {name}: the same mesh as shape {of}");
            }
        }
        for (name, code, message) in &c.failures {
            println!("  failed: {name}: {code}: {message}");
        }
    }
    Ok(if c.failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// Runs a retrain as a recorded task ([`heatseek_ingest::retrain_as_task`]),
/// reporting its steps; returns the vocabulary version now current.
fn retrain_as_task(
    library: &Library,
    request: RetrainTask,
    json: bool,
    lease: Duration,
) -> anyhow::Result<u32> {
    let done = heatseek_ingest::retrain_as_task(library, request, lease, &mut |task, step| {
        emit(
            json,
            json!({"event": "retrain", "step": step, "task": task}),
        );
    })?;
    Ok(match done {
        Retrained::ByAnother { task, vocabulary } => {
            emit(
                json,
                json!({"event": "trained", "task": task, "vocabulary": vocabulary, "by": "another process"}),
            );
            vocabulary
        }
        Retrained::Here { task, record: v } => {
            emit(
                json,
                json!({"event": "trained", "task": task, "vocabulary": v.version,
                       "words": v.vocabulary.words(), "sigma": v.vocabulary.sigma,
                       "shapes": v.trained_on, "ms": v.train_ms}),
            );
            v.version
        }
    })
}

#[derive(clap::Args)]
pub struct RetrainArgs {
    #[command(flatten)]
    store: StoreArgs,
    /// V, the number of words (default: vocabulary.words).
    #[arg(long)]
    words: Option<usize>,
    /// Training points drawn from the summaries (default: vocabulary.max_samples).
    #[arg(long)]
    samples: Option<usize>,
    #[arg(long)]
    seed: Option<u64>,
    /// One JSON event per line on stdout.
    #[arg(long)]
    json: bool,
}

pub fn retrain(args: &RetrainArgs) -> anyhow::Result<ExitCode> {
    let config = args.store.config()?;
    let library = open_library(&config)?;
    let v = retrain_as_task(
        &library,
        RetrainTask {
            words: args.words,
            samples: args.samples,
            seed: args.seed,
        },
        args.json,
        Duration::from_secs(config.worker.lease_s.max(1)),
    )?;
    if !args.json {
        let r = library.vocabulary().expect("just trained");
        println!(
            "vocabulary v{v}: {} words, σ = {:.4}, trained on {} shapes in {:.1} s",
            r.vocabulary.words(),
            r.vocabulary.sigma,
            r.trained_on,
            r.train_ms / 1e3
        );
    }
    Ok(ExitCode::SUCCESS)
}
