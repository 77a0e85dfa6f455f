//! The operator socket: a Unix socket that answers line-delimited JSON
//! requests from the latest [`HealthSnapshot`].
//!
//! The service publishes snapshots on a `watch` channel; the server only
//! ever reads the latest one, so no client, however slow, malformed or
//! numerous, can hold up the ping path. Every client is bounded in time
//! (reading, writing and overall) and in number, so a client that
//! misbehaves only ever costs its own slot for a while.

use seafuse_core::health::{HealthSnapshot, answer};
use std::os::unix::fs::{FileTypeExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{Semaphore, watch};

/// Limits that keep clients from affecting anything but themselves.
#[derive(Debug, Clone, Copy)]
pub struct ServerLimits {
    pub max_request_bytes: usize,
    /// Clients served at once; the next one gets a "too many clients" line.
    /// An operator, `seafuse health` and a monitoring agent need a handful;
    /// 16 leaves room for several without letting a script that opens
    /// connections in a loop tie up hundreds of tasks and descriptors.
    pub max_clients: usize,
    /// A client that sends nothing for this long is dropped.
    pub idle_timeout: Duration,
    /// A client that does not take a reply within this long is dropped:
    /// one that sends requests and never reads would otherwise hold its
    /// slot forever, blocked on a full socket buffer.
    pub write_timeout: Duration,
    /// The longest any connection lives. A client that asks just often
    /// enough never goes idle; with few slots it must still hand its slot
    /// back. A minute is far longer than any real exchange (one request,
    /// one answer) and a polling monitor just reconnects.
    pub max_connection: Duration,
}

impl Default for ServerLimits {
    fn default() -> Self {
        Self {
            max_request_bytes: 4096,
            max_clients: 16,
            idle_timeout: Duration::from_secs(30),
            write_timeout: Duration::from_secs(5),
            max_connection: Duration::from_secs(60),
        }
    }
}

/// Errors starting the health socket.
#[derive(Debug, thiserror::Error)]
pub enum HealthError {
    #[error("health socket {path}: {source}")]
    Bind { path: String, source: std::io::Error },
    #[error(
        "health socket {path} is answered by another running service; stop it or give this one \
         another health.socket (--socket)"
    )]
    InUse { path: String },
    #[error("health socket {path} exists and is not a socket ({what}); not removing it")]
    NotASocket { path: String, what: &'static str },
}

/// The socket file this service bound, removed when dropped, but only if
/// the path still names the file we bound (same device and inode): another
/// service that has since taken the path keeps its socket.
#[derive(Debug)]
pub struct SocketFile {
    path: PathBuf,
    dev: u64,
    ino: u64,
}

impl SocketFile {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for SocketFile {
    fn drop(&mut self) {
        let ours = std::fs::symlink_metadata(&self.path)
            .is_ok_and(|m| m.dev() == self.dev && m.ino() == self.ino);
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Binds the socket at `path` with mode 0660, replacing a stale socket
/// left by a service that died, never a live one nor anything else.
pub fn bind(path: &Path) -> Result<(UnixListener, SocketFile), HealthError> {
    let err = |source| HealthError::Bind { path: path.display().to_string(), source };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    remove_stale(path)?;
    let listener = UnixListener::bind(path).map_err(err)?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660)).map_err(err)?;
    let meta = std::fs::symlink_metadata(path).map_err(err)?;
    Ok((listener, SocketFile { path: path.to_path_buf(), dev: meta.dev(), ino: meta.ino() }))
}

/// Removes what is at `path` if it is a socket nobody answers on.
fn remove_stale(path: &Path) -> Result<(), HealthError> {
    let name = || path.display().to_string();
    let err = |source| HealthError::Bind { path: name(), source };
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(err(e)),
    };
    let kind = meta.file_type();
    if !kind.is_socket() {
        let what = if kind.is_dir() {
            "a directory"
        } else if kind.is_symlink() {
            "a symbolic link"
        } else if kind.is_file() {
            "a regular file"
        } else {
            "a special file"
        };
        return Err(HealthError::NotASocket { path: name(), what });
    }
    match std::os::unix::net::UnixStream::connect(path) {
        // Someone accepts there (or will: a full backlog is a busy service).
        Ok(_) => Err(HealthError::InUse { path: name() }),
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
            Err(HealthError::InUse { path: name() })
        }
        // A socket file with no listener: its service is gone.
        Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
            match std::fs::remove_file(path) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
                Err(e) => Err(err(e)),
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        // Permission denied and the like: we cannot tell, so we touch nothing.
        Err(e) => Err(err(e)),
    }
}

const TOO_MANY: &[u8] = b"{\"ok\":false,\"error\":\"too many clients\"}\n";

/// Serves health requests until `shutdown` turns true.
pub async fn serve(
    listener: UnixListener,
    snapshots: watch::Receiver<HealthSnapshot>,
    limits: ServerLimits,
    mut shutdown: watch::Receiver<bool>,
) {
    let permits = Arc::new(Semaphore::new(limits.max_clients));
    let mut backoff = Duration::from_millis(1);
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = shutdown.changed() => return,
        };
        let stream = match accepted {
            Ok((stream, _)) => {
                backoff = Duration::from_millis(1);
                stream
            }
            Err(e) => {
                // Out of descriptors and the like: back off instead of spinning.
                tracing::warn!("health socket accept: {e}");
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(1));
                continue;
            }
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            // Full: one line into the fresh socket's empty buffer, never a
            // wait (a task per refused client would be the very pile-up the
            // limit is there to stop), then close.
            // The std stream: tokio's `try_write` refuses a socket the
            // reactor has not yet seen writable, as a fresh one may be.
            if let Ok(s) = stream.into_std() {
                let _ = std::io::Write::write(&mut &s, TOO_MANY);
            }
            continue;
        };
        let snapshots = snapshots.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let _ = tokio::time::timeout(limits.max_connection, client(stream, snapshots, limits))
                .await;
        });
    }
}

async fn client(
    stream: UnixStream,
    snapshots: watch::Receiver<HealthSnapshot>,
    limits: ServerLimits,
) -> std::io::Result<()> {
    let (read, mut write) = stream.into_split();
    let mut reader = BufReader::with_capacity(limits.max_request_bytes.max(64), read);
    let mut line = Vec::with_capacity(256);
    loop {
        line.clear();
        let mut limited = (&mut reader).take(limits.max_request_bytes as u64 + 1);
        let n =
            match tokio::time::timeout(limits.idle_timeout, limited.read_until(b'\n', &mut line))
                .await
            {
                Ok(r) => r?,
                Err(_) => return Ok(()),
            };
        if n == 0 {
            return Ok(());
        }
        let oversized = line.len() > limits.max_request_bytes
            || (line.last() != Some(&b'\n') && line.len() >= limits.max_request_bytes);
        if oversized {
            let reply = format!(
                "{{\"ok\":false,\"error\":\"request longer than {} bytes\"}}\n",
                limits.max_request_bytes
            );
            return send(&mut write, reply.as_bytes(), limits.write_timeout).await;
        }
        let trimmed = line.strip_suffix(b"\n").unwrap_or(&line);
        let trimmed = trimmed.strip_suffix(b"\r").unwrap_or(trimmed);
        if trimmed.iter().all(|b| b.is_ascii_whitespace()) {
            continue;
        }
        let reply = {
            let snapshot = snapshots.borrow();
            answer(trimmed, &snapshot)
        };
        let mut bytes = serde_json::to_vec(&reply).unwrap_or_default();
        bytes.push(b'\n');
        send(&mut write, &bytes, limits.write_timeout).await?;
    }
}

/// Writes `bytes`, or fails with `TimedOut` when the client does not take them.
async fn send(
    write: &mut tokio::net::unix::OwnedWriteHalf,
    bytes: &[u8],
    within: Duration,
) -> std::io::Result<()> {
    match tokio::time::timeout(within, write.write_all(bytes)).await {
        Ok(r) => r,
        Err(_) => Err(std::io::ErrorKind::TimedOut.into()),
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use seafuse_core::health::{LogHealth, LogStatus};

    /// A snapshot the service answers as failed (the document's own rules
    /// are tested in `seafuse_core::health`).
    fn failed() -> HealthSnapshot {
        HealthSnapshot {
            log: LogHealth { state: LogStatus::Failed, ..Default::default() },
            ..Default::default()
        }
    }

    #[tokio::test]
    async fn socket_answers_and_survives_bad_clients() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.sock");
        let (listener, _file) = bind(&path).unwrap();
        let (_tx, rx) = watch::channel(failed());
        let (stop_tx, stop_rx) = watch::channel(false);
        let limits = ServerLimits { max_request_bytes: 128, ..Default::default() };
        let server = tokio::spawn(serve(listener, rx, limits, stop_rx));

        // Oversized request: error reply, connection closed.
        let mut big = UnixStream::connect(&path).await.unwrap();
        big.write_all(&[b'x'; 1000]).await.unwrap();
        let mut reply = String::new();
        BufReader::new(&mut big).read_line(&mut reply).await.unwrap();
        assert!(reply.contains("\"ok\":false") && reply.contains("longer than"), "{reply}");

        // A hung client holds nothing up for others.
        let _hung = UnixStream::connect(&path).await.unwrap();
        let mut good = UnixStream::connect(&path).await.unwrap();
        good.write_all(b"{\"request\":\"status\"}\n{\"request\":\"log\"}\n").await.unwrap();
        let mut lines = BufReader::new(&mut good).lines();
        let first: serde_json::Value =
            serde_json::from_str(&lines.next_line().await.unwrap().unwrap()).unwrap();
        assert_eq!(first["ok"], true);
        assert_eq!(first["state"], "failed");
        let second: serde_json::Value =
            serde_json::from_str(&lines.next_line().await.unwrap().unwrap()).unwrap();
        assert_eq!(second["request"], "log");

        stop_tx.send(true).unwrap();
        server.await.unwrap();
    }

    /// A server with `limits` on a fresh socket in `dir`.
    struct Server {
        path: PathBuf,
        _file: SocketFile,
        _snapshots: watch::Sender<HealthSnapshot>,
        stop: watch::Sender<bool>,
        task: tokio::task::JoinHandle<()>,
    }

    fn start(dir: &Path, limits: ServerLimits) -> Server {
        let path = dir.join("h.sock");
        let (listener, file) = bind(&path).unwrap();
        let (tx, rx) = watch::channel(failed());
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(serve(listener, rx, limits, stop_rx));
        Server { path, _file: file, _snapshots: tx, stop, task }
    }

    impl Server {
        async fn stop(self) {
            self.stop.send(true).unwrap();
            self.task.await.unwrap();
        }
    }

    async fn status(path: &Path) -> String {
        let mut s = UnixStream::connect(path).await.unwrap();
        s.write_all(b"{\"request\":\"status\"}\n").await.unwrap();
        let mut reply = String::new();
        BufReader::new(&mut s).read_line(&mut reply).await.unwrap();
        reply
    }

    #[test]
    fn a_socket_left_by_a_dead_service_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.sock");
        drop(std::os::unix::net::UnixListener::bind(&path).unwrap());
        assert!(std::fs::symlink_metadata(&path).unwrap().file_type().is_socket());
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async {
            let (_listener, file) = bind(&path).unwrap();
            assert_eq!(file.path(), path);
            assert!(std::os::unix::net::UnixStream::connect(&path).is_ok());
        });
    }

    #[test]
    fn anything_but_a_socket_at_the_path_is_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("h.sock");
        std::fs::write(&file, b"survey notes").unwrap();
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let e = rt.block_on(async { bind(&file).unwrap_err() });
        assert!(matches!(e, HealthError::NotASocket { what: "a regular file", .. }), "{e}");
        assert!(e.to_string().contains(&file.display().to_string()), "{e}");
        assert_eq!(std::fs::read(&file).unwrap(), b"survey notes");

        let sub = dir.path().join("d.sock");
        std::fs::create_dir(&sub).unwrap();
        let e = rt.block_on(async { bind(&sub).unwrap_err() });
        assert!(matches!(e, HealthError::NotASocket { what: "a directory", .. }), "{e}");
        assert!(sub.is_dir());
    }

    #[tokio::test]
    async fn a_live_service_keeps_its_socket() {
        let dir = tempfile::tempdir().unwrap();
        let server = start(dir.path(), ServerLimits::default());
        let path = server.path.clone();
        let e = bind(&path).unwrap_err();
        assert!(matches!(e, HealthError::InUse { .. }), "{e}");
        assert!(e.to_string().contains(&path.display().to_string()), "{e}");
        assert!(status(&path).await.contains("\"ok\":true"));
        server.stop().await;
    }

    #[tokio::test]
    async fn the_socket_goes_with_its_service_but_not_anothers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.sock");
        let (listener, file) = bind(&path).unwrap();
        drop(listener);
        drop(file);
        assert!(std::fs::symlink_metadata(&path).is_err(), "ours is removed");

        let (first, first_file) = bind(&path).unwrap();
        // Another service took the path over after someone moved ours away
        // (moved, not deleted: a deleted inode's number may come straight
        // back for the new socket, which would look like ours).
        drop(first);
        std::fs::rename(&path, dir.path().join("moved.sock")).unwrap();
        let (_second, _second_file) = bind(&path).unwrap();
        drop(first_file);
        assert!(std::os::unix::net::UnixStream::connect(&path).is_ok(), "theirs stays");
    }

    #[tokio::test]
    async fn a_client_that_never_reads_is_dropped_and_others_answered() {
        let dir = tempfile::tempdir().unwrap();
        let limits =
            ServerLimits { write_timeout: Duration::from_millis(300), ..Default::default() };
        let server = start(dir.path(), limits);
        let path = server.path.clone();
        let mut hog = UnixStream::connect(&path).await.unwrap();
        let writer = tokio::spawn(async move {
            let request = b"{\"request\":\"status\"}\n".repeat(64);
            let mut sent = 0u64;
            // Until the server hangs up on us; the watchdog below catches a hang.
            while hog.write_all(&request).await.is_ok() {
                sent += 64;
            }
            sent
        });
        // Others are answered while the hog's replies pile up.
        for _ in 0..5 {
            assert!(status(&path).await.contains("\"ok\":true"));
        }
        let sent = tokio::time::timeout(Duration::from_secs(20), writer)
            .await
            .expect("the server never dropped a client that does not read")
            .unwrap();
        assert!(sent > 0);
        assert!(status(&path).await.contains("\"ok\":true"));
        server.stop().await;
    }

    #[tokio::test]
    async fn clients_past_the_limit_are_told_and_a_long_one_is_cut_off() {
        let dir = tempfile::tempdir().unwrap();
        let limits = ServerLimits {
            max_clients: 2,
            max_connection: Duration::from_millis(500),
            ..Default::default()
        };
        let server = start(dir.path(), limits);
        let path = server.path.clone();
        let mut held = Vec::new();
        for _ in 0..2 {
            let mut s = UnixStream::connect(&path).await.unwrap();
            // Answered, so surely holding a slot.
            s.write_all(b"{\"request\":\"status\"}\n").await.unwrap();
            let mut reader = BufReader::new(s);
            let mut reply = String::new();
            reader.read_line(&mut reply).await.unwrap();
            assert!(reply.contains("\"ok\":true"), "{reply}");
            held.push(reader);
        }
        assert!(status(&path).await.contains("too many clients"));

        // A client that keeps asking is still closed at the lifetime cap.
        let mut busy = held.remove(0);
        let closed = tokio::time::timeout(Duration::from_secs(20), async {
            loop {
                let mut reply = String::new();
                if busy.get_mut().write_all(b"{\"request\":\"status\"}\n").await.is_err()
                    || busy.read_line(&mut reply).await.map_or(true, |n| n == 0)
                {
                    return;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
        assert!(closed.is_ok(), "a busy client outlived its connection cap");
        // Its slot is free again.
        assert!(status(&path).await.contains("\"ok\":true"));
        server.stop().await;
    }
}
