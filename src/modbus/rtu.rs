//! Modbus RTU transport on a serial line (RS-485): tokio-modbus framing, our unit id only, silent on broadcast, restarted on errors.
//!
//! Framing (CRC, resynchronisation) is tokio-modbus's. Requests for another unit id get no
//! answer; broadcast (unit 0) writes are executed and never answered, broadcast reads ignored.
//! The unit id is read from the settings at every request, so a new `unit_id` applies at once.
//! The server gives up after repeated resync failures on line noise and can panic on some
//! malformed frames in debug builds: it runs in its own task, restarted after `restart_delay_ms`.
//! Limitation: a frame with a function code tokio-modbus does not know cannot be delimited on
//! RTU, so it is skipped rather than answered with exception 01 (TCP does answer 01).

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use tokio_modbus::prelude::{ExceptionCode, Response, SlaveRequest};
use tokio_serial::{DataBits, SerialPortBuilderExt, SerialStream, StopBits};

use super::service::{is_write, ModbusService};
use super::{ModbusError, Parity, RtuConfig};

/// Adapter from the shared service to tokio-modbus's server trait, with unit-id filtering.
#[derive(Debug, Clone)]
pub struct RtuService {
    svc: Arc<ModbusService>,
}

impl RtuService {
    /// Wrap the shared service.
    pub fn new(svc: Arc<ModbusService>) -> Self {
        RtuService { svc }
    }
}

type Reply = Pin<Box<dyn Future<Output = Result<Option<Response>, ExceptionCode>> + Send>>;

impl tokio_modbus::server::Service for RtuService {
    type Request = SlaveRequest<'static>;
    type Response = Option<Response>;
    type Exception = ExceptionCode;
    type Future = Reply;

    fn call(&self, req: Self::Request) -> Self::Future {
        let svc = Arc::clone(&self.svc);
        Box::pin(async move {
            let SlaveRequest { slave, request } = req;
            if slave == 0 {
                if is_write(&request) {
                    let _ = svc.handle(request).await;
                }
                return Ok(None);
            }
            if slave != svc.unit_id() {
                return Ok(None);
            }
            svc.handle(request).await.map(Some)
        })
    }
}

/// Open the serial line described by `cfg` (8 data bits; 1 stop bit with parity, 2 without, as
/// the Modbus serial line specification §2.5.1 requires).
pub fn open(cfg: &RtuConfig) -> Result<SerialStream, ModbusError> {
    let (parity, stop) = match cfg.parity {
        Parity::None => (tokio_serial::Parity::None, StopBits::Two),
        Parity::Even => (tokio_serial::Parity::Even, StopBits::One),
        Parity::Odd => (tokio_serial::Parity::Odd, StopBits::One),
    };
    tokio_serial::new(&cfg.path, cfg.baud)
        .data_bits(DataBits::Eight)
        .parity(parity)
        .stop_bits(stop)
        .open_native_async()
        .map_err(|source| ModbusError::Serial { path: cfg.path.clone(), source })
}

/// Serve one opened line until it fails (returns why).
pub async fn serve_stream(stream: SerialStream, svc: Arc<ModbusService>) -> Result<(), ModbusError> {
    let server = tokio_modbus::server::rtu::Server::new(stream);
    // A task of its own so a panic inside tokio-modbus is caught; the guard aborts it when this
    // future is dropped (server shutdown).
    let mut task = AbortOnDrop(tokio::spawn(server.serve_forever(RtuService::new(svc))));
    match (&mut task.0).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(source)) => Err(ModbusError::RtuStopped { source }),
        Err(e) => Err(ModbusError::RtuPanicked { message: e.to_string() }),
    }
}

struct AbortOnDrop<T>(tokio::task::JoinHandle<T>);

impl<T> Drop for AbortOnDrop<T> {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Open, serve, and on any error log, wait and start again, forever (until aborted).
pub(crate) async fn run(cfg: RtuConfig, svc: Arc<ModbusService>) {
    let delay = Duration::from_millis(cfg.restart_delay_ms);
    loop {
        let result = match open(&cfg) {
            Ok(stream) => serve_stream(stream, Arc::clone(&svc)).await,
            Err(e) => Err(e),
        };
        match result {
            Ok(()) => tracing::info!(path = %cfg.path, "modbus rtu line closed, reopening"),
            Err(e) => tracing::warn!(error = %e, "modbus rtu server stopped, restarting"),
        }
        tokio::time::sleep(delay).await;
    }
}
