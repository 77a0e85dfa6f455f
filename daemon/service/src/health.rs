//! The operator socket: a Unix socket that answers line-delimited JSON
//! requests from the latest [`HealthSnapshot`].
//!
//! The service publishes snapshots on a `watch` channel; the server only
//! ever reads the latest one, so no client, however slow, malformed or
//! numerous, can hold up the ping path.

use seafuse_core::health::{HealthSnapshot, answer};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{Semaphore, watch};

/// Limits that keep clients from affecting anything but themselves.
#[derive(Debug, Clone, Copy)]
pub struct ServerLimits {
    pub max_request_bytes: usize,
    pub max_clients: usize,
    /// A client that sends nothing for this long is dropped.
    pub idle_timeout: Duration,
}

impl Default for ServerLimits {
    fn default() -> Self {
        Self { max_request_bytes: 4096, max_clients: 512, idle_timeout: Duration::from_secs(30) }
    }
}

/// Errors starting the health socket.
#[derive(Debug, thiserror::Error)]
pub enum HealthError {
    #[error("health socket {path}: {source}")]
    Bind { path: String, source: std::io::Error },
}

/// Binds the socket at `path` (replacing a stale one) with mode 0660.
pub fn bind(path: &Path) -> Result<UnixListener, HealthError> {
    let err = |source| HealthError::Bind { path: path.display().to_string(), source };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(err(e)),
    }
    let listener = UnixListener::bind(path).map_err(err)?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660)).map_err(err)?;
    Ok(listener)
}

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
            // Full: tell the client and move on rather than queueing it.
            tokio::spawn(async move {
                let mut stream = stream;
                let _ = stream.write_all(b"{\"ok\":false,\"error\":\"too many clients\"}\n").await;
            });
            continue;
        };
        let snapshots = snapshots.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let _ = client(stream, snapshots, limits).await;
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
            write.write_all(reply.as_bytes()).await?;
            return Ok(());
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
        write.write_all(&bytes).await?;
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
        let listener = bind(&path).unwrap();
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
}
