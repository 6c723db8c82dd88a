//! Connection threads, each owning one client, and what a call may wait for.
//!
//! The synchronous `postgres` client drives a private tokio runtime and
//! panics when called from a thread that is already running asynchronous
//! tasks, so every connection lives on a thread of its own and callers hand
//! it a closure over a channel ([`Pool::run`]).
//!
//! A bad day for the database is three things to a caller:
//!
//! - **refused or closed** (a restart, a crash): the call fails at once
//!   with [`StoreError::Unavailable`] and the connection is made again by
//!   the next call;
//! - **slow** (a lock held, a huge query): PostgreSQL cancels the statement
//!   after `statement_timeout_ms` (set on each connection), and the call
//!   fails `Unavailable`;
//! - **frozen** (the server stopped, a network partition): nothing answers,
//!   and PostgreSQL's own timeout cannot fire. The caller waits at most
//!   [`crate::StoreOptions::call_wait`] for its answer, then fails
//!   `Unavailable`; the connection thread stays blocked until the socket
//!   answers or breaks (TCP keepalives), and a job whose caller has given
//!   up is dropped unrun when a thread gets to it.
//!
//! Every outcome feeds [`Health`], which the server's `/health` reads.

use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use postgres::config::SslMode;
use postgres::error::SqlState;
use postgres::{Client, Config};
use tokio_postgres_rustls::MakeRustlsConnect;

use crate::record::now_ms;
use crate::{Availability, Result, StoreError, StoreOptions};

impl From<postgres::Error> for StoreError {
    /// A database error with its message and detail; an error of the
    /// connection (refused, closed, reset, timed out) or a statement the
    /// server gave up on is [`StoreError::Unavailable`].
    fn from(e: postgres::Error) -> Self {
        if let Some(d) = e.as_db_error() {
            let message = format!(
                "postgres: {}: {}{}",
                d.severity(),
                d.message(),
                d.detail().map(|s| format!(" ({s})")).unwrap_or_default()
            );
            let code = d.code();
            let transient = code.code().starts_with("08")
                || [
                    SqlState::ADMIN_SHUTDOWN,
                    SqlState::CRASH_SHUTDOWN,
                    SqlState::CANNOT_CONNECT_NOW,
                    SqlState::QUERY_CANCELED,
                    SqlState::TOO_MANY_CONNECTIONS,
                    SqlState::T_R_SERIALIZATION_FAILURE,
                    SqlState::T_R_DEADLOCK_DETECTED,
                    SqlState::IDLE_IN_TRANSACTION_SESSION_TIMEOUT,
                ]
                .contains(code);
            return if transient {
                StoreError::Unavailable(message)
            } else {
                StoreError::Engine(message)
            };
        }
        let chain = error_chain(&e);
        if e.is_closed() || connection_failure(&e) || chain.contains("timeout waiting") {
            StoreError::Unavailable(format!("postgres: {chain}"))
        } else {
            StoreError::Engine(format!("postgres: {chain}"))
        }
    }
}

/// Whether an I/O error in `e`'s causes is one of the network going away
/// (refused, reset, timed out, a name not resolving yet), as opposed to,
/// say, a TLS certificate that does not verify.
fn connection_failure(e: &dyn std::error::Error) -> bool {
    use std::io::ErrorKind::*;
    let mut cause = e.source();
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            return match io.kind() {
                ConnectionRefused | ConnectionReset | ConnectionAborted | NotConnected
                | BrokenPipe | TimedOut | UnexpectedEof | AddrNotAvailable | HostUnreachable
                | NetworkUnreachable | NetworkDown | Interrupted => true,
                _ => io.to_string().contains("lookup"),
            };
        }
        cause = c.source();
    }
    false
}

/// An error with its causes (a TLS failure is the source of the source).
pub(super) fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(&format!(": {c}"));
        cause = c.source();
    }
    s
}

/// `postgres://user:secret@host/db` without the password, for messages.
pub(super) fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s + 3 => {
            let user = &url[s + 3..at];
            match user.find(':') {
                Some(c) => format!("{}{}:***{}", &url[..s + 3], &user[..c], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

/// Whether the database answered lately: every call reports here.
#[derive(Default)]
pub(super) struct Health {
    state: Mutex<Availability>,
}

impl Health {
    fn observe<T>(&self, result: &Result<T>) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        match result {
            Err(StoreError::Unavailable(m)) => {
                if s.reachable || s.down_since_ms.is_none() {
                    tracing::warn!(error = %m, "the PostgreSQL store is unreachable");
                    s.down_since_ms = Some(now_ms());
                }
                s.reachable = false;
                s.error = Some(m.clone());
            }
            _ => {
                if !s.reachable && s.down_since_ms.is_some() {
                    let down_ms = now_ms().saturating_sub(s.down_since_ms.unwrap_or(0));
                    tracing::info!(down_ms, "the PostgreSQL store is reachable again");
                }
                *s = Availability::up();
            }
        }
    }

    pub(super) fn get(&self) -> Availability {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// How to connect: the parsed URL with this process's timeouts, and TLS.
#[derive(Clone)]
pub(super) struct Connector {
    url: String,
    config: Config,
    tls: Option<MakeRustlsConnect>,
    /// How long an idle connection's check may take.
    check_timeout: Duration,
}

impl Connector {
    /// `url` with the options' connect timeout, keepalives, statement and
    /// idle-in-transaction timeouts and `application_name` (unless the URL
    /// sets its own).
    pub(super) fn new(url: &str, options: &StoreOptions, name: &str) -> Result<Connector> {
        let mut config: Config = url.parse().map_err(|e| {
            StoreError::Engine(format!(
                "[store] url `{}` is not a PostgreSQL URL: {e}",
                redact(url)
            ))
        })?;
        let statement_ms = options.statement_timeout_ms.max(1);
        config
            .connect_timeout(Duration::from_millis(options.connect_timeout_ms.max(1)))
            .keepalives(true)
            .keepalives_idle(Duration::from_secs(10))
            .keepalives_interval(Duration::from_secs(2))
            .keepalives_retries(3)
            .tcp_user_timeout(Duration::from_millis(statement_ms.max(10_000)));
        // A session that stops in the middle of a transaction (its process
        // frozen) must not hold row locks for ever.
        let mut server_options = config.get_options().unwrap_or("").to_string();
        server_options.push_str(&format!(
            " -c statement_timeout={statement_ms} -c idle_in_transaction_session_timeout={}",
            statement_ms.max(5_000)
        ));
        config.options(server_options.trim());
        if config.get_application_name().is_none() {
            config.application_name(&format!("heatseek {name}"));
        }
        let tls = tls_for(&config, &options.ca_file)?;
        Ok(Connector {
            url: url.to_string(),
            config,
            tls,
            check_timeout: Duration::from_millis(options.connect_timeout_ms.max(1)),
        })
    }

    fn connect(&self) -> Result<Client> {
        let connected = match &self.tls {
            Some(tls) => self.config.connect(tls.clone()),
            None => self.config.connect(postgres::NoTls),
        };
        connected.map_err(|e| match StoreError::from(e) {
            StoreError::Unavailable(m) => {
                StoreError::Unavailable(format!("cannot connect to {}: {m}", redact(&self.url)))
            }
            StoreError::Engine(m) => {
                StoreError::Engine(format!("cannot connect to {}: {m}", redact(&self.url)))
            }
            other => other,
        })
    }
}

/// The TLS connector `config` asks for: rustls for `sslmode=require`, with
/// the roots of `ca_file` (PEM) or the system's; none otherwise.
fn tls_for(config: &Config, ca_file: &str) -> Result<Option<MakeRustlsConnect>> {
    if !matches!(config.get_ssl_mode(), SslMode::Require) {
        return Ok(None);
    }
    let mut roots = rustls::RootCertStore::empty();
    if ca_file.trim().is_empty() {
        let found = rustls_native_certs::load_native_certs();
        for cert in found.certs {
            let _ = roots.add(cert);
        }
        if roots.is_empty() {
            return Err(StoreError::Engine(
                "sslmode=require, but the system has no root certificates and [store] ca_file \
                 is empty: name the PEM file of the server's certificate authority"
                    .into(),
            ));
        }
    } else {
        use rustls::pki_types::pem::PemObject;
        let certs = rustls::pki_types::CertificateDer::pem_file_iter(ca_file.trim())
            .map_err(|e| StoreError::Engine(format!("[store] ca_file {ca_file}: {e}")))?;
        for cert in certs {
            let cert =
                cert.map_err(|e| StoreError::Engine(format!("[store] ca_file {ca_file}: {e}")))?;
            roots
                .add(cert)
                .map_err(|e| StoreError::Engine(format!("[store] ca_file {ca_file}: {e}")))?;
        }
        if roots.is_empty() {
            return Err(StoreError::Engine(format!(
                "[store] ca_file {ca_file} holds no certificate"
            )));
        }
    }
    // ring: no system library or C build system needed. rustls marks it
    // deprecated for lacking post-quantum key exchange (aws-lc-rs has it).
    #[allow(deprecated)]
    let provider = rustls::crypto::ring::default_provider();
    let config = rustls::ClientConfig::builder_with_provider(Arc::new(provider))
        .with_safe_default_protocol_versions()
        .map_err(|e| StoreError::Engine(format!("TLS: {e}")))?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(Some(MakeRustlsConnect::new(config)))
}

/// A connection idle this long is checked (one empty query) before it is
/// used, and so is every connection of a pool after one of them met the
/// database away: after a restart, every idle session of the pool was
/// ended by the server, and finding that out on the caller's statement
/// would fail it.
const IDLE_CHECK: Duration = Duration::from_millis(250);

/// One thread's connection, made again after it broke.
struct Connection {
    connector: Connector,
    client: Option<Client>,
    last_used: Instant,
    /// The pool's count of calls that found the database away, and the
    /// value this connection last saw.
    outages: Arc<AtomicU64>,
    seen_outages: u64,
}

impl Connection {
    fn client(&mut self) -> Result<&mut Client> {
        let outages = self.outages.load(Ordering::SeqCst);
        let suspect = self.last_used.elapsed() >= IDLE_CHECK || outages != self.seen_outages;
        self.seen_outages = outages;
        let check = self.connector.check_timeout;
        if let Some(c) = &mut self.client {
            if c.is_closed() || (suspect && c.is_valid(check).is_err()) {
                self.client = None;
            }
        }
        if self.client.is_none() {
            self.client = Some(self.connector.connect()?);
        }
        self.last_used = Instant::now();
        Ok(self.client.as_mut().expect("connected"))
    }
}

thread_local! {
    /// On a connection thread: when the caller of the job running now stops
    /// waiting for its answer.
    static DEADLINE: std::cell::Cell<Option<Instant>> = const { std::cell::Cell::new(None) };
}

/// Time a commit is given to answer before the caller gives up.
const COMMIT_MARGIN: Duration = Duration::from_millis(500);

/// Commits `tx`, unless its caller is about to stop waiting (less than
/// [`COMMIT_MARGIN`] left, after a database that froze meanwhile): then it
/// is rolled back and the call fails `Unavailable`, so that a write its
/// caller reported as failed (503) is not made behind its back. Only a
/// freeze during the commit itself leaves the outcome unknown.
pub(super) fn commit(tx: postgres::Transaction<'_>) -> Result<()> {
    if DEADLINE
        .get()
        .is_some_and(|d| Instant::now() + COMMIT_MARGIN > d)
    {
        drop(tx);
        return Err(StoreError::Unavailable(
            "the database answered too late for the caller: the transaction was rolled back".into(),
        ));
    }
    tx.commit()?;
    Ok(())
}

struct Job {
    /// The caller stops waiting then: a job found after it is not run.
    deadline: Instant,
    run: Box<dyn FnOnce(&mut Connection) + Send>,
}

/// Connection threads, each owning one client.
pub(super) struct Pool {
    jobs: Mutex<Option<mpsc::Sender<Job>>>,
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
    /// One message from each thread as it ends.
    ended: Mutex<mpsc::Receiver<()>>,
    /// Longest a caller waits for an answer.
    wait: Duration,
    health: Arc<Health>,
}

impl Pool {
    /// `size` connection threads named `heatseek-pg-{name}-{i}`; callers
    /// wait at most `wait` for an answer.
    pub(super) fn start(
        connector: &Connector,
        size: usize,
        name: &str,
        wait: Duration,
        health: Arc<Health>,
    ) -> Pool {
        let (tx, rx) = mpsc::channel::<Job>();
        let rx = Arc::new(Mutex::new(rx));
        let (ended_tx, ended) = mpsc::channel::<()>();
        let outages = Arc::new(AtomicU64::new(0));
        let threads = (0..size.max(1))
            .map(|i| {
                let rx = rx.clone();
                let ended = ended_tx.clone();
                let mut conn = Connection {
                    connector: connector.clone(),
                    client: None,
                    last_used: Instant::now(),
                    outages: outages.clone(),
                    seen_outages: 0,
                };
                std::thread::Builder::new()
                    .name(format!("heatseek-pg-{name}-{i}"))
                    .spawn(move || {
                        loop {
                            let job = match rx.lock().unwrap_or_else(|e| e.into_inner()).recv() {
                                Ok(job) => job,
                                Err(_) => break,
                            };
                            if Instant::now() < job.deadline {
                                DEADLINE.set(Some(job.deadline));
                                (job.run)(&mut conn);
                                DEADLINE.set(None);
                            }
                        }
                        drop(conn);
                        let _ = ended.send(());
                    })
                    .expect("spawn a connection thread")
            })
            .collect();
        Pool {
            jobs: Mutex::new(Some(tx)),
            threads: Mutex::new(threads),
            ended: Mutex::new(ended),
            wait,
            health,
        }
    }

    /// Runs `f` on a connection thread and waits for its answer, at most
    /// the pool's wait.
    pub(super) fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Client) -> Result<T> + Send + 'static,
    ) -> Result<T> {
        self.run_within(self.wait, f)
    }

    /// [`Pool::run`] waiting at most `wait` (migrations, which may build
    /// an index on a large table).
    pub(super) fn run_within<T: Send + 'static>(
        &self,
        wait: Duration,
        f: impl FnOnce(&mut Client) -> Result<T> + Send + 'static,
    ) -> Result<T> {
        let result = self.call(wait, f);
        self.health.observe(&result);
        result
    }

    fn call<T: Send + 'static>(
        &self,
        wait: Duration,
        f: impl FnOnce(&mut Client) -> Result<T> + Send + 'static,
    ) -> Result<T> {
        let (tx, rx) = mpsc::sync_channel(1);
        let run = Box::new(move |conn: &mut Connection| {
            let answer = match conn.client() {
                Ok(client) => std::panic::catch_unwind(AssertUnwindSafe(|| f(client)))
                    .unwrap_or_else(|_| {
                        Err(StoreError::Engine(
                            "internal error: a database call panicked".into(),
                        ))
                    }),
                Err(e) => Err(e),
            };
            if matches!(answer, Err(StoreError::Unavailable(_))) {
                // Whatever state the session was left in, start afresh;
                // the other connections check theirs before their next use.
                conn.client = None;
                conn.outages.fetch_add(1, Ordering::SeqCst);
                conn.seen_outages = conn.outages.load(Ordering::SeqCst);
            }
            let _ = tx.send(answer);
        });
        let deadline = Instant::now() + wait;
        self.jobs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .ok_or_else(|| StoreError::Engine("the store is closed".into()))?
            .send(Job { deadline, run })
            .map_err(|_| StoreError::Engine("the connection threads are gone".into()))?;
        match rx.recv_timeout(wait) {
            Ok(answer) => answer,
            Err(mpsc::RecvTimeoutError::Timeout) => Err(StoreError::Unavailable(format!(
                "the database did not answer within {:.1} s",
                wait.as_secs_f64()
            ))),
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                Err(StoreError::Engine("a connection thread stopped".into()))
            }
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.jobs.lock().unwrap_or_else(|e| e.into_inner()).take();
        // Idle threads end at once and close their connections; one blocked
        // on a frozen database is left behind after a few seconds rather
        // than holding up the drop.
        let threads = std::mem::take(&mut *self.threads.lock().unwrap_or_else(|e| e.into_inner()));
        let ended = self.ended.lock().unwrap_or_else(|e| e.into_inner());
        let deadline = Instant::now() + Duration::from_secs(3);
        for _ in 0..threads.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            if ended.recv_timeout(left).is_err() {
                break;
            }
        }
        for t in threads {
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}
