//! Serial ports (INS NMEA, DVL PD0/PD6) through `tokio-serial`.

use super::{
    Backoff, Outlet, ShutdownWatch, SourceExit, SourceMessage, SourceStats,
    reconnect::{Opened, run_reconnecting},
    secs,
};
use seafuse_config::{Parity, SerialSensorConfig};
use std::path::PathBuf;
use std::sync::Arc;
use tokio::sync::mpsc;
use tokio_serial::{DataBits, SerialPortBuilderExt, StopBits};

/// Serial settings the port cannot take.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SerialError {
    #[error("serial sensor {name}: data_bits = {value} is not 5, 6, 7 or 8")]
    DataBits { name: String, value: u8 },
    #[error("serial sensor {name}: stop_bits = {value} is not 1 or 2")]
    StopBits { name: String, value: u8 },
}

/// A `tokio-serial` builder with the config's line settings.
pub fn serial_builder(
    config: &SerialSensorConfig,
) -> Result<tokio_serial::SerialPortBuilder, SerialError> {
    let data_bits = match config.data_bits {
        5 => DataBits::Five,
        6 => DataBits::Six,
        7 => DataBits::Seven,
        8 => DataBits::Eight,
        value => return Err(SerialError::DataBits { name: config.name.clone(), value }),
    };
    let stop_bits = match config.stop_bits {
        1 => StopBits::One,
        2 => StopBits::Two,
        value => return Err(SerialError::StopBits { name: config.name.clone(), value }),
    };
    let parity = match config.parity {
        Parity::None => tokio_serial::Parity::None,
        Parity::Odd => tokio_serial::Parity::Odd,
        Parity::Even => tokio_serial::Parity::Even,
    };
    Ok(tokio_serial::new(config.path.to_string_lossy(), config.baud)
        .data_bits(data_bits)
        .stop_bits(stop_bits)
        .parity(parity)
        .flow_control(tokio_serial::FlowControl::None))
}

/// Reads a serial port opened by path, as configured.
///
/// When the device disappears (USB adapter unplugged, pty master closed:
/// reads fail with EIO) the port is closed, a `Disconnected` event sent, and
/// the path reopened on a capped backoff; each successful reopen counts as a
/// reconnect. Opening by path means a udev `/dev/serial/by-id/...` symlink
/// follows the device when it comes back under a new tty name.
///
/// Backpressure: awaits a full consumer (nothing dropped); while it waits the
/// port is not read and the kernel's tty buffer (4 KiB) fills, after which
/// the line overruns and the parser counts the garbage.
#[derive(Debug)]
pub struct SerialSource {
    name: Arc<str>,
    path: PathBuf,
    builder: tokio_serial::SerialPortBuilder,
    backoff: Backoff,
    stats: Arc<SourceStats>,
}

/// Serial reads are small; a few hundred bytes at 115200 baud is ~20 ms.
const SERIAL_READ_SIZE: usize = 4096;

impl SerialSource {
    pub fn new(config: &SerialSensorConfig) -> Result<Self, SerialError> {
        Ok(Self {
            name: config.name.as_str().into(),
            path: config.path.clone(),
            builder: serial_builder(config)?,
            backoff: Backoff::new(secs(config.reopen_initial_s), secs(config.reopen_max_s)),
            stats: SourceStats::new(),
        })
    }

    pub fn stats(&self) -> Arc<SourceStats> {
        self.stats.clone()
    }

    pub async fn run(
        self,
        tx: mpsc::Sender<SourceMessage>,
        mut shutdown: ShutdownWatch,
    ) -> SourceExit {
        let mut outlet = Outlet::new(self.name, tx, self.stats);
        let builder = self.builder;
        let path = self.path;
        let open = || {
            let result = builder
                .clone()
                .open_native_async()
                .map(|stream| Opened { stream, peer: path.display().to_string() })
                .map_err(|e| format!("open {}: {e}", path.display()));
            std::future::ready(result)
        };
        run_reconnecting(&mut outlet, &mut shutdown, self.backoff, open, SERIAL_READ_SIZE).await
    }
}
