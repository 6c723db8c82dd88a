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
//! A missing PostgreSQL is an error with a clear message, never a skip.

use std::net::TcpListener;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, OnceLock};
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
    let url = c.url("postgres");
    let n = name.clone();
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
    c.url(&name)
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

fn start() -> Result<Cluster, String> {
    let bin = bindir()?;
    let user = server_user()?;
    remove_stale_clusters();
    let dir = std::env::temp_dir().join(format!("heatseek-pg-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    if let Some((uid, gid)) = user {
        std::os::unix::fs::chown(&dir, Some(uid), Some(gid))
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
    let tls = make_certificates(&dir, user);
    let port = free_port()?;
    let (tx, rx) = mpsc::channel::<Result<(), String>>();
    let (postgres, log) = (bin.join("postgres"), dir.join("server.log"));
    let ca_file = tls.as_ref().map(|t| t.2.clone()).map_err(|e| e.clone());
    let data2 = data.clone();
    // The thread that starts the server never ends, so the parent-death
    // signal (which follows the thread, not the process) fires only when
    // the test process exits.
    std::thread::Builder::new()
        .name("heatseek-test-postgres".into())
        .spawn(move || {
            let log = match std::fs::File::create(&log) {
                Ok(f) => f,
                Err(e) => {
                    let _ = tx.send(Err(format!("{}: {e}", log.display())));
                    return;
                }
            };
            let mut cmd = Command::new(postgres);
            if let Ok((cert, key, _)) = &tls {
                cmd.args(["-c", "ssl=on"])
                    .arg("-c")
                    .arg(format!("ssl_cert_file={}", cert.display()))
                    .arg("-c")
                    .arg(format!("ssl_key_file={}", key.display()));
            }
            as_user(&mut cmd, user)
                .arg("-D")
                .arg(&data2)
                .args(["-p", &port.to_string()])
                .args(["-c", "listen_addresses=127.0.0.1"])
                .args(["-c", "unix_socket_directories="])
                .args(["-c", "fsync=off", "-c", "synchronous_commit=off"])
                .args(["-c", "full_page_writes=off", "-c", "max_connections=200"])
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
                    let _ = tx.send(Ok(()));
                    let _ = child.wait();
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
    rx.recv()
        .map_err(|_| "the postgres thread died".to_string())??;
    let cluster = Cluster {
        port,
        dir: dir.clone(),
        user: "heatseek".into(),
        ca_file,
    };
    wait_ready(&cluster, &dir.join("server.log"))?;
    Ok(cluster)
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
        if let Some(pid) = name.strip_prefix("heatseek-pg-") {
            if pid.parse::<u32>().is_ok() && !Path::new("/proc").join(pid).exists() {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

fn wait_ready(c: &Cluster, log: &Path) -> Result<(), String> {
    let url = c.url("postgres");
    let started = Instant::now();
    loop {
        let u = url.clone();
        let ok = std::thread::spawn(move || postgres::Client::connect(&u, postgres::NoTls).is_ok())
            .join()
            .unwrap_or(false);
        if ok {
            return Ok(());
        }
        if started.elapsed() > Duration::from_secs(30) {
            return Err(format!(
                "the test PostgreSQL did not accept connections in 30 s; its log:\n{}",
                std::fs::read_to_string(log).unwrap_or_default()
            ));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}
