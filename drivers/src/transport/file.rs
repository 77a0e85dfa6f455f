//! File readers for replaying recordings (`.s7k`, NMEA logs, PD0 files)
//! through the same [`SourceMessage`] stream a live sensor produces.

use super::{
    Outlet, PumpEnd, ShutdownWatch, SourceEvent, SourceExit, SourceMessage, SourceStats, Stop, pump,
};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncRead;
use tokio::sync::mpsc;

/// How fast a file is fed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// As fast as the consumer takes it.
    Max,
    /// At a steady byte rate, e.g. 11_520 for a 115200-baud 8N1 line, so a
    /// live pipeline sees roughly live timing. Chunk rx times are the host
    /// clock when each chunk was handed over.
    BytesPerSecond(f64),
}

/// Reads one file in chunks, then sends [`SourceEvent::EndOfStream`].
///
/// Backpressure: awaits a full consumer, so a replay runs exactly as fast as
/// the pipeline (or the pacing) allows and drops nothing.
#[derive(Debug)]
pub struct FileSource {
    name: Arc<str>,
    path: PathBuf,
    chunk_size: usize,
    pacing: Pacing,
    stats: Arc<SourceStats>,
}

/// The file could not be read at all (opening it, or a read error midway).
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct FileSourceError {
    pub path: String,
    pub source: std::io::Error,
}

impl FileSource {
    pub fn new(name: &str, path: impl Into<PathBuf>) -> Self {
        Self {
            name: name.into(),
            path: path.into(),
            chunk_size: super::DEFAULT_READ_SIZE,
            pacing: Pacing::Max,
            stats: SourceStats::new(),
        }
    }

    pub fn with_chunk_size(mut self, chunk_size: usize) -> Self {
        self.chunk_size = chunk_size.max(1);
        self
    }

    pub fn with_pacing(mut self, pacing: Pacing) -> Self {
        self.pacing = pacing;
        self
    }

    pub fn stats(&self) -> Arc<SourceStats> {
        self.stats.clone()
    }

    /// Feeds the file; `Err` only when it cannot be opened or read, after
    /// the bytes read so far were delivered.
    pub async fn run(
        self,
        tx: mpsc::Sender<SourceMessage>,
        mut shutdown: ShutdownWatch,
    ) -> Result<SourceExit, FileSourceError> {
        let err = |source| FileSourceError { path: self.path.display().to_string(), source };
        let file = tokio::fs::File::open(&self.path).await.map_err(err)?;
        let mut outlet = Outlet::new(self.name.clone(), tx, self.stats.clone());
        let peer = self.path.display().to_string();
        if let Err(stop) = outlet.event(SourceEvent::Connected { peer }, &mut shutdown).await {
            return Ok(stop.into());
        }
        let end = match self.pacing {
            Pacing::Max => {
                let mut reader = tokio::io::BufReader::with_capacity(self.chunk_size, file);
                pump_exact(&mut reader, &mut outlet, &mut shutdown, self.chunk_size).await
            }
            Pacing::BytesPerSecond(rate) => {
                paced(file, &mut outlet, &mut shutdown, self.chunk_size, rate).await
            }
        };
        match end {
            PumpEnd::Eof => {}
            PumpEnd::Stop(stop) => return Ok(stop.into()),
            PumpEnd::Error(e) => {
                outlet.stats().record_io_error(&e.to_string());
                return Err(err(e));
            }
        }
        match outlet.event(SourceEvent::EndOfStream, &mut shutdown).await {
            Ok(()) => Ok(SourceExit::EndOfStream),
            Err(stop) => Ok(stop.into()),
        }
    }
}

async fn pump_exact<R: AsyncRead + Unpin>(
    reader: &mut R,
    outlet: &mut Outlet,
    shutdown: &mut ShutdownWatch,
    chunk_size: usize,
) -> PumpEnd {
    let mut limited = ChunkLimit { inner: reader, limit: chunk_size };
    pump(&mut limited, outlet, shutdown, chunk_size).await
}

/// Caps each read at `limit` bytes, so chunks have the configured size.
struct ChunkLimit<'a, R> {
    inner: &'a mut R,
    limit: usize,
}

impl<R: AsyncRead + Unpin> AsyncRead for ChunkLimit<'_, R> {
    fn poll_read(
        self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        buf: &mut tokio::io::ReadBuf<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        let this = self.get_mut();
        let room = buf.remaining().min(this.limit);
        let mut sub = buf.take(room);
        let before = sub.filled().len();
        let poll = std::pin::Pin::new(&mut *this.inner).poll_read(cx, &mut sub);
        let n = sub.filled().len() - before;
        // SAFETY: `sub` wrote `n` initialised bytes into `buf`'s unfilled part.
        unsafe { buf.assume_init(n) };
        buf.advance(n);
        poll
    }
}

async fn paced(
    file: tokio::fs::File,
    outlet: &mut Outlet,
    shutdown: &mut ShutdownWatch,
    chunk_size: usize,
    rate: f64,
) -> PumpEnd {
    use tokio::io::AsyncReadExt;
    let rate = if rate.is_finite() && rate > 0.0 { rate } else { f64::MAX };
    let mut reader = tokio::io::BufReader::new(file);
    let start = tokio::time::Instant::now();
    let mut sent: u64 = 0;
    loop {
        let mut buf = bytes::BytesMut::zeroed(chunk_size);
        let n = match reader.read(&mut buf).await {
            Ok(0) => return PumpEnd::Eof,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return PumpEnd::Error(e),
        };
        buf.truncate(n);
        // The chunk is due when the bytes before it have "taken" their time
        // on the line: a schedule from the start, so sleeps do not drift.
        let due = start + Duration::from_secs_f64((sent as f64 / rate).min(1e9));
        tokio::select! {
            _ = tokio::time::sleep_until(due) => {}
            _ = super::shutdown_signalled(shutdown) => return PumpEnd::Stop(Stop::Shutdown),
        }
        sent = sent.saturating_add(n as u64);
        if let Err(stop) = outlet.chunk(crate::RxTime::now(), buf.freeze(), shutdown).await {
            return PumpEnd::Stop(stop);
        }
    }
}
