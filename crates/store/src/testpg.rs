//! A throw-away PostgreSQL cluster for tests (not part of the API).
//!
//! [`cluster`] starts one per test process, the first time a test asks: it
//! finds Debian's server binaries by `pg_config --bindir` (they are not on
//! the PATH), runs `initdb` and `postgres` in a temporary folder on a free
//! loopback port, as the `postgres` system user when the tests run as root
//! (PostgreSQL refuses to run as root), with `fsync` off (the tests kill
//! heatseek, never the database). The server is the child of a thread that
//! lives as long as the process and asks the kernel to stop it when that
//! thread ends, so no cluster outlives its tests. [`database`] creates a
//! fresh database in it for each test.
//!
//! The server also accepts TLS, with a certificate for 127.0.0.1 signed by
//! a throw-away authority ([`Cluster::ca_file`], made with the `openssl`
//! command); clients that do not ask for TLS connect in the clear.
//!
//! [`OwnCluster`] is a cluster of one test's own, durable (fsync on), that
//! the test may restart, crash and freeze while heatseek uses it.
//!
//! A missing PostgreSQL is an error with a clear message, never a skip.

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// A running test cluster.
#[derive(Debug, Clone)]
pub struct Cluster {
    pub port: u16,
    pub dir: PathBuf,
    pub user: String,
    /// The PEM certificate of the authority that signed the server's
    /// certificate; `Err` says why the cluster has no TLS.
    pub ca_file: Result<PathBuf, String>,
}

impl Cluster {
    /// The URL of database `db` in the cluster.
    pub fn url(&self, db: &str) -> String {
        format!("postgres://{}@127.0.0.1:{}/{db}", self.user, self.port)
    }
}

static CLUSTER: OnceLock<Result<Cluster, String>> = OnceLock::new();
static NEXT_DB: AtomicUsize = AtomicUsize::new(0);

/// The process's cluster, started on first use. Panics with what is missing
/// when PostgreSQL is not installed.
pub fn cluster() -> &'static Cluster {
    match CLUSTER.get_or_init(start) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    }
}

/// A fresh, empty database in the process's cluster; returns its URL.
pub fn database() -> String {
    let c = cluster();
    let name = format!(
        "t{}_{}",
        std::process::id(),
        NEXT_DB.fetch_add(1, Ordering::SeqCst)
    );
    create_database(&c.url("postgres"), &name);
    c.url(&name)
}

/// `CREATE DATABASE name` through the maintenance database at `url`.
fn create_database(url: &str, name: &str) {
    let (url, n) = (url.to_string(), name.to_string());
    // The synchronous client must not run on a thread driving async tasks.
    std::thread::spawn(move || -> Result<(), String> {
        let mut client = postgres::Client::connect(&url, postgres::NoTls)
            .map_err(|e| format!("connecting to the test cluster: {e}"))?;
        client
            .batch_execute(&format!("CREATE DATABASE {n}"))
            .map_err(|e| format!("CREATE DATABASE {n}: {e}"))
    })
    .join()
    .expect("create database thread")
    .unwrap_or_else(|e| panic!("{e}"));
}

fn bindir() -> Result<PathBuf, String> {
    let out = Command::new("pg_config")
        .arg("--bindir")
        .output()
        .map_err(|e| {
            format!(
                "PostgreSQL is not installed (pg_config: {e}). The PostgreSQL tests need a \
                 server: install Debian's postgresql-15 (scripts/test does it)"
            )
        })?;
    let dir = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    for tool in ["initdb", "postgres"] {
        if !dir.join(tool).exists() {
            return Err(format!(
                "{} has no {tool}: only the PostgreSQL client is installed. The PostgreSQL \
                 tests need the server: install Debian's postgresql-15 (scripts/test does it)",
                dir.display()
            ));
        }
    }
    Ok(dir)
}

/// The uid and gid to run the server as: the `postgres` user when root.
fn server_user() -> Result<Option<(u32, u32)>, String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Ok(None);
    }
    let id = |flag: &str| -> Result<u32, String> {
        let out = Command::new("id")
            .args([flag, "postgres"])
            .output()
            .map_err(|e| format!("id {flag} postgres: {e}"))?;
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse()
            .map_err(|_| {
                "the tests run as root and there is no `postgres` system user to run the test \
                 cluster as (PostgreSQL refuses to run as root); install Debian's postgresql-15"
                    .to_string()
            })
    };
    Ok(Some((id("-u")?, id("-g")?)))
}

fn as_user(cmd: &mut Command, user: Option<(u32, u32)>) -> &mut Command {
    if let Some((uid, gid)) = user {
        cmd.uid(uid).gid(gid);
    }
    cmd
}

fn free_port() -> Result<u16, String> {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("no free loopback port: {e}"))
}

/// A new cluster's folder (owned by the server's user), initialized.
fn init_cluster(dir: &Path, bin: &Path, user: Option<(u32, u32)>) -> Result<PathBuf, String> {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    if let Some((uid, gid)) = user {
        std::os::unix::fs::chown(dir, Some(uid), Some(gid))
            .map_err(|e| format!("chown {}: {e}", dir.display()))?;
    }
    let data = dir.join("data");
    let out = as_user(&mut Command::new(bin.join("initdb")), user)
        .args([
            "-A",
            "trust",
            "-U",
            "heatseek",
            "-E",
            "UTF8",
            "--no-sync",
            "-D",
        ])
        .arg(&data)
        .output()
        .map_err(|e| format!("initdb: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "initdb failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(data)
}

/// A running `postgres`: its pid, and a message when it has exited.
struct ServerProcess {
    pid: u32,
    exited: mpsc::Receiver<()>,
}

/// Starts `postgres` on `data` and `port`, its log appended to `log`, with
/// `settings` (`-c` pairs). The server is the child of a thread that never
/// ends, so the parent-death signal (which follows the thread, not the
/// process) fires only when the test process exits.
fn spawn_postgres(
    bin: &Path,
    data: &Path,
    port: u16,
    user: Option<(u32, u32)>,
    tls: Option<(PathBuf, PathBuf)>,
    log: &Path,
    settings: &[&str],
) -> Result<ServerProcess, String> {
    let (tx, rx) = mpsc::channel::<Result<u32, String>>();
    let (exit_tx, exited) = mpsc::channel::<()>();
    let postgres = bin.join("postgres");
    let (data, log) = (data.to_path_buf(), log.to_path_buf());
    let settings: Vec<String> = settings.iter().map(|s| s.to_string()).collect();
    std::thread::Builder::new()
        .name("heatseek-test-postgres".into())
        .spawn(move || {
            let log = match std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log)
            {
                Ok(f) => f,
                Err(e) => {
                    let _ = tx.send(Err(format!("{}: {e}", log.display())));
                    return;
                }
            };
            let mut cmd = Command::new(postgres);
            if let Some((cert, key)) = &tls {
                cmd.args(["-c", "ssl=on"])
                    .arg("-c")
                    .arg(format!("ssl_cert_file={}", cert.display()))
                    .arg("-c")
                    .arg(format!("ssl_key_file={}", key.display()));
            }
            for s in &settings {
                cmd.arg("-c").arg(s);
            }
            as_user(&mut cmd, user)
                .arg("-D")
                .arg(&data)
                .args(["-p", &port.to_string()])
                .args(["-c", "listen_addresses=127.0.0.1"])
                .args(["-c", "unix_socket_directories="])
                .args(["-c", "max_connections=200"])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(log);
            // SAFETY: prctl is async-signal-safe; it runs in the child before exec.
            unsafe {
                cmd.pre_exec(|| {
                    libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGQUIT);
                    Ok(())
                });
            }
            match cmd.spawn() {
                Ok(mut child) => {
                    let _ = tx.send(Ok(child.id()));
                    let _ = child.wait();
                    let _ = exit_tx.send(());
                    // Keep the thread (the server's parent) alive.
                    loop {
                        std::thread::park();
                    }
                }
                Err(e) => {
                    let _ = tx.send(Err(format!("starting postgres: {e}")));
                }
            }
        })
        .map_err(|e| format!("spawn: {e}"))?;
    let pid = rx
        .recv()
        .map_err(|_| "the postgres thread died".to_string())??;
    Ok(ServerProcess { pid, exited })
}

fn start() -> Result<Cluster, String> {
    let bin = bindir()?;
    let user = server_user()?;
    remove_stale_clusters();
    let dir = std::env::temp_dir().join(format!("heatseek-pg-{}", std::process::id()));
    let data = init_cluster(&dir, &bin, user)?;
    let tls = make_certificates(&dir, user);
    let port = free_port()?;
    let ca_file = tls.as_ref().map(|t| t.2.clone()).map_err(|e| e.clone());
    let server = spawn_postgres(
        &bin,
        &data,
        port,
        user,
        tls.ok().map(|(cert, key, _)| (cert, key)),
        &dir.join("server.log"),
        // The tests kill heatseek, never this database.
        &[
            "fsync=off",
            "synchronous_commit=off",
            "full_page_writes=off",
        ],
    )?;
    std::mem::forget(server);
    let cluster = Cluster {
        port,
        dir: dir.clone(),
        user: "heatseek".into(),
        ca_file,
    };
    wait_ready(&cluster.url("postgres"), &dir.join("server.log"))?;
    Ok(cluster)
}

/// A cluster of one test's own, durable as in production (fsync and
/// synchronous commit on), which the test may restart, crash and freeze
/// while heatseek uses it. It is stopped when dropped.
pub struct OwnCluster {
    pub port: u16,
    pub dir: PathBuf,
    bin: PathBuf,
    data: PathBuf,
    user: Option<(u32, u32)>,
    server: Mutex<Option<ServerProcess>>,
}

static NEXT_OWN: AtomicUsize = AtomicUsize::new(0);

impl OwnCluster {
    /// Initializes and starts a cluster on a free loopback port.
    pub fn start() -> OwnCluster {
        let go = || -> Result<OwnCluster, String> {
            let bin = bindir()?;
            let user = server_user()?;
            remove_stale_clusters();
            let dir = std::env::temp_dir().join(format!(
                "heatseek-pg-{}-own{}",
                std::process::id(),
                NEXT_OWN.fetch_add(1, Ordering::SeqCst)
            ));
            let data = init_cluster(&dir, &bin, user)?;
            let c = OwnCluster {
                port: free_port()?,
                dir,
                bin,
                data,
                user,
                server: Mutex::new(None),
            };
            c.start_server()?;
            Ok(c)
        };
        go().unwrap_or_else(|e| panic!("{e}"))
    }

    /// The URL of database `db`.
    pub fn url(&self, db: &str) -> String {
        format!("postgres://heatseek@127.0.0.1:{}/{db}", self.port)
    }

    /// The server's log.
    pub fn log(&self) -> PathBuf {
        self.dir.join("server.log")
    }

    /// A fresh database; returns its URL.
    pub fn database(&self, name: &str) -> String {
        create_database(&self.url("postgres"), name);
        self.url(name)
    }

    fn start_server(&self) -> Result<(), String> {
        let server = spawn_postgres(
            &self.bin,
            &self.data,
            self.port,
            self.user,
            None,
            &self.log(),
            &[],
        )?;
        *self.server.lock().unwrap_or_else(|e| e.into_inner()) = Some(server);
        wait_ready(&self.url("postgres"), &self.log())
    }

    /// Stops the server with `signal` (SIGINT: a fast shutdown, as
    /// `pg_ctl stop -m fast`; SIGQUIT: an immediate one, a crash that the
    /// next start recovers from the WAL) and waits until it has exited.
    fn stop_with(&self, signal: i32) {
        let server = self.server.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(s) = server {
            self.thaw();
            // SAFETY: kill has no memory-safety preconditions.
            unsafe { libc::kill(s.pid as i32, signal) };
            let _ = s.exited.recv_timeout(Duration::from_secs(60));
        }
    }

    /// `pg_ctl stop -m fast`: sessions are ended, the server exits cleanly.
    pub fn stop_fast(&self) {
        self.stop_with(libc::SIGINT);
    }

    /// `pg_ctl stop -m immediate`: every process quits at once, without a
    /// checkpoint; the next start recovers from the WAL.
    pub fn crash(&self) {
        self.stop_with(libc::SIGQUIT);
    }

    /// Starts the server again (after [`Self::stop_fast`] or
    /// [`Self::crash`]) on the same port, and waits until it accepts
    /// connections.
    pub fn start_again(&self) {
        self.start_server().unwrap_or_else(|e| panic!("{e}"));
    }

    /// The server's processes: the postmaster and its children.
    fn processes(&self) -> Vec<i32> {
        let Some(root) = self
            .server
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .map(|s| s.pid as i32)
        else {
            return Vec::new();
        };
        let mut pids = vec![root];
        if let Ok(entries) = std::fs::read_dir("/proc") {
            for e in entries.flatten() {
                let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
                    continue;
                };
                let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
                // pid (comm) state ppid …; comm may hold spaces.
                let ppid = stat
                    .rsplit_once(')')
                    .and_then(|(_, rest)| rest.split_whitespace().nth(1))
                    .and_then(|p| p.parse::<i32>().ok());
                if ppid == Some(root) {
                    pids.push(pid);
                }
            }
        }
        pids
    }

    /// SIGSTOP to every server process: connections stay open and nothing
    /// answers (a hung database).
    pub fn freeze(&self) {
        for pid in self.processes() {
            // SAFETY: kill has no memory-safety preconditions.
            unsafe { libc::kill(pid, libc::SIGSTOP) };
        }
    }

    /// SIGCONT to every server process.
    pub fn thaw(&self) {
        for pid in self.processes() {
            // SAFETY: kill has no memory-safety preconditions.
            unsafe { libc::kill(pid, libc::SIGCONT) };
        }
    }
}

impl Drop for OwnCluster {
    fn drop(&mut self) {
        self.crash();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A certificate authority and a server certificate for 127.0.0.1 signed
/// by it (the server's key readable by the server only): (cert, key, ca).
fn make_certificates(
    dir: &Path,
    user: Option<(u32, u32)>,
) -> Result<(PathBuf, PathBuf, PathBuf), String> {
    let tls = dir.join("tls");
    std::fs::create_dir_all(&tls).map_err(|e| format!("{}: {e}", tls.display()))?;
    let run = |args: &[&str]| -> Result<(), String> {
        let out = Command::new("openssl")
            .args(args)
            .current_dir(&tls)
            .output()
            .map_err(|e| format!("the TLS test needs the `openssl` command: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "openssl {}: {}",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr)
            ))
        }
    };
    std::fs::write(tls.join("san.ext"), "subjectAltName=IP:127.0.0.1\n")
        .map_err(|e| e.to_string())?;
    run(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.crt",
        "-days",
        "2",
        "-subj",
        "/CN=heatseek test CA",
    ])?;
    run(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=127.0.0.1",
    ])?;
    run(&[
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.crt",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.crt",
        "-days",
        "2",
        "-extfile",
        "san.ext",
    ])?;
    let key = tls.join("server.key");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600))
        .map_err(|e| e.to_string())?;
    if let Some((uid, gid)) = user {
        for f in ["server.key", "server.crt"] {
            std::os::unix::fs::chown(tls.join(f), Some(uid), Some(gid))
                .map_err(|e| format!("chown {f}: {e}"))?;
        }
        std::os::unix::fs::chown(&tls, Some(uid), Some(gid)).map_err(|e| e.to_string())?;
    }
    Ok((tls.join("server.crt"), key, tls.join("ca.crt")))
}

/// Folders of clusters whose test process is gone (about 40 MB each).
fn remove_stale_clusters() {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(rest) = name.strip_prefix("heatseek-pg-") {
            let pid = rest.split('-').next().unwrap_or("");
            if pid.parse::<u32>().is_ok() && !Path::new("/proc").join(pid).exists() {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

fn wait_ready(url: &str, log: &Path) -> Result<(), String> {
    let started = Instant::now();
    loop {
        let u = url.to_string();
        let ok = std::thread::spawn(move || postgres::Client::connect(&u, postgres::NoTls).is_ok())
            .join()
            .unwrap_or(false);
        if ok {
            return Ok(());
        }
        if started.elapsed() > Duration::from_secs(60) {
            return Err(format!(
                "the test PostgreSQL did not accept connections in 60 s; its log:\n{}",
                std::fs::read_to_string(log).unwrap_or_default()
            ));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
