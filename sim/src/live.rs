//! Feeding a running daemon live: the sonar's 7k stream on a loopback TCP
//! port (the daemon connects as a client, as to a real sonar), the INS's
//! NMEA on a pseudo-terminal (the daemon opens the slave path as a serial
//! port), paced by the samples' host receive times, in real time or faster.
//!
//! One plain thread does it all with non-blocking I/O, so a daemon that
//! stops reading can never stall the simulator: like a real instrument,
//! the sonar drops pings nobody is connected for and a serial line loses
//! bytes nobody reads; both are counted. A `sonar_disconnect` fault closes
//! the connection and refuses new ones until its end.

use std::io::{ErrorKind, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use crate::samples::StreamEvent;
use crate::scenario::SensorId;
use crate::sim::{Sample, Simulation};
use crate::wire::Wire;

/// How fast simulated time runs against the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Sample host times scaled by this factor (1.0: real time, 10.0: ten times faster).
    Speed(f64),
    /// As fast as the daemon reads.
    Max,
}

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("sonar listener on {addr}: {source}")]
    Listen { addr: SocketAddr, source: std::io::Error },
    #[error("pseudo-terminal for {sensor}: {message}")]
    Pty { sensor: &'static str, message: String },
}

/// Where the daemon should connect.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoints {
    /// Sonar 7k data port (`sensors.sonar.address`).
    pub sonar: SocketAddr,
    /// INS NMEA serial device (`sensors.serial[].path`).
    pub ins: PathBuf,
}

/// What was delivered, and what was lost because nobody was listening.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct LiveReport {
    pub pings_sent: u64,
    /// Pings made while no client was connected (or during a disconnect fault).
    pub pings_unsent: u64,
    pub sonar_bytes: u64,
    pub sonar_connections: u64,
    pub ins_bytes: u64,
    /// Serial bytes the pseudo-terminal would not take.
    pub ins_bytes_lost: u64,
    pub garbage_bytes: u64,
    /// The feed was stopped before the end of the mission.
    pub stopped: bool,
}

/// A running feed.
pub struct LiveFeed {
    pub endpoints: Endpoints,
    stop: Arc<AtomicBool>,
    thread: JoinHandle<LiveReport>,
}

impl LiveFeed {
    /// Asks the feed to stop at the next sample.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Waits for the feed to finish (end of mission or [`LiveFeed::stop`]).
    pub fn join(self) -> LiveReport {
        self.thread.join().unwrap_or_else(|_| LiveReport { stopped: true, ..LiveReport::default() })
    }
}

fn set_nonblocking(fd: i32) -> std::io::Result<()> {
    // SAFETY: fcntl on a descriptor we own, with flags read from it.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: as above.
    if unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Bytes waiting to be read on a terminal.
fn pending(fd: i32) -> i32 {
    let mut n: libc::c_int = 0;
    // SAFETY: FIONREAD writes one c_int through the pointer we pass.
    let r = unsafe { libc::ioctl(fd, libc::FIONREAD, &mut n) };
    if r < 0 { 0 } else { n }
}

/// Opens the endpoints and starts feeding `sim` on its own thread.
/// `sonar_bind` may use port 0 (the chosen port is in the endpoints). With
/// `wait_for_sonar`, the mission starts once a sonar client has connected
/// (or that long has passed), so a daemon started after the feed misses nothing.
pub fn start(
    sim: Arc<Simulation>,
    sonar_bind: SocketAddr,
    pace: Pace,
    wait_for_sonar: Option<Duration>,
) -> Result<LiveFeed, LiveError> {
    let listener = TcpListener::bind(sonar_bind)
        .map_err(|source| LiveError::Listen { addr: sonar_bind, source })?;
    let sonar =
        listener.local_addr().map_err(|source| LiveError::Listen { addr: sonar_bind, source })?;
    listener.set_nonblocking(true).map_err(|source| LiveError::Listen { addr: sonar, source })?;
    let pty_err = |message: String| LiveError::Pty { sensor: "ins", message };
    let (master, slave) = TTYPort::pair().map_err(|e| pty_err(e.to_string()))?;
    let ins = slave.name().map(PathBuf::from).ok_or_else(|| pty_err("slave has no path".into()))?;
    set_nonblocking(master.as_raw_fd()).map_err(|e| pty_err(e.to_string()))?;
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = Arc::clone(&stop);
    let thread = std::thread::Builder::new()
        .name("sim-live".into())
        .spawn(move || {
            // The slave stays open here so the line exists before the daemon opens it.
            let slave_fd = slave.as_raw_fd();
            let mut feeder = Feeder {
                listener,
                client: None,
                refusing: false,
                master,
                report: LiveReport::default(),
            };
            if let Some(limit) = wait_for_sonar {
                let until = Instant::now() + limit;
                while feeder.client.is_none()
                    && Instant::now() < until
                    && !stop2.load(Ordering::Relaxed)
                {
                    feeder.accept();
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
            let report = feeder.run(&sim, pace, &stop2);
            // Closing the line discards what the reader has not read yet:
            // give it a moment to drain, as a cable would.
            // The kernel moves written bytes to the reader's queue
            // asynchronously, so wait a little even when it looks empty.
            let until = Instant::now() + Duration::from_secs(2);
            std::thread::sleep(Duration::from_millis(100));
            while pending(slave_fd) > 0 && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(5));
            }
            std::thread::sleep(Duration::from_millis(50));
            drop(feeder);
            drop(slave);
            report
        })
        .map_err(|e| pty_err(e.to_string()))?;
    Ok(LiveFeed { endpoints: Endpoints { sonar, ins }, stop, thread })
}

struct Feeder {
    listener: TcpListener,
    client: Option<TcpStream>,
    refusing: bool,
    master: TTYPort,
    report: LiveReport,
}

impl Feeder {
    fn run(&mut self, sim: &Simulation, pace: Pace, stop: &AtomicBool) -> LiveReport {
        let mut wire = Wire::new();
        let wall0 = Instant::now();
        let mut host0 = None;
        for sample in sim.samples() {
            if stop.load(Ordering::Relaxed) {
                self.report.stopped = true;
                break;
            }
            let h = sample.host_ns();
            let h0 = *host0.get_or_insert(h);
            if let Pace::Speed(speed) = pace {
                let due =
                    wall0 + Duration::from_secs_f64(((h - h0) as f64 * 1e-9 / speed).max(0.0));
                while let Some(wait) = due.checked_duration_since(Instant::now()) {
                    self.accept();
                    std::thread::sleep(wait.min(Duration::from_millis(5)));
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                }
            }
            self.accept();
            match &sample {
                Sample::Event(StreamEvent::SonarDisconnect { .. }) => {
                    self.client = None;
                    self.refusing = true;
                }
                Sample::Event(StreamEvent::SonarReconnect { .. }) => self.refusing = false,
                _ => {}
            }
            let Some(chunk) = wire.encode(&sample) else { continue };
            let garbage = matches!(sample, Sample::Event(_));
            if garbage {
                self.report.garbage_bytes += chunk.bytes.len() as u64;
            }
            match chunk.sensor {
                SensorId::Sonar => self.send_sonar(&chunk.bytes, garbage, pace),
                SensorId::Ins => self.send_serial(&chunk.bytes),
                SensorId::Dvl | SensorId::Pps => {}
            }
        }
        if let Some(c) = &mut self.client {
            let _ = c.flush();
        }
        self.report.clone()
    }

    fn accept(&mut self) {
        loop {
            match self.listener.accept() {
                Ok((stream, _)) => {
                    if self.refusing {
                        drop(stream);
                        continue;
                    }
                    // The newest client wins, as a sonar serves one data client.
                    let _ = stream.set_nodelay(true);
                    self.client = Some(stream);
                    self.report.sonar_connections += 1;
                }
                Err(_) => return,
            }
        }
    }

    fn send_sonar(&mut self, bytes: &[u8], garbage: bool, pace: Pace) {
        let Some(c) = &mut self.client else {
            if !garbage {
                self.report.pings_unsent += 1;
            }
            return;
        };
        // Blocking write with a timeout: TCP has flow control, and at Max
        // pace this is what keeps the feed at the daemon's speed.
        let _ = c.set_write_timeout(Some(match pace {
            Pace::Max => Duration::from_secs(10),
            Pace::Speed(_) => Duration::from_secs(2),
        }));
        match c.write_all(bytes) {
            Ok(()) => {
                self.report.sonar_bytes += bytes.len() as u64;
                if !garbage {
                    self.report.pings_sent += 1;
                }
            }
            Err(e) => {
                if !garbage {
                    self.report.pings_unsent += 1;
                }
                if e.kind() != ErrorKind::Interrupted {
                    self.client = None;
                }
            }
        }
    }

    fn send_serial(&mut self, bytes: &[u8]) {
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.master.write(rest) {
                Ok(0) => break,
                Ok(n) => {
                    self.report.ins_bytes += n as u64;
                    rest = rest.get(n..).unwrap_or_default();
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        self.report.ins_bytes_lost += rest.len() as u64;
        let _ = self.master.flush();
    }
}
