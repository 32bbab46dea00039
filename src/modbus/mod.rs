//! Modbus server for SCADA: the register map (`map`), the shared request handler (`service`), TCP and RTU transports.
//!
//! The device loop publishes a [`RegisterSnapshot`] on a `watch` channel after every measurement
//! (and every tick); the server answers every read from the latest one and never waits for the
//! pipeline. Settings writes are validated, persisted and published through the
//! [`crate::settings::SettingsStore`]; command coils arrive as [`Command`]s on an `mpsc` channel.
#![forbid(unsafe_code)]

pub mod map;
mod pdu;
#[rustfmt::skip] // one line per point, like the table it renders
mod points;
pub mod rtu;
pub mod service;
pub mod snapshot;
mod tcp;

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::task::JoinHandle;

pub use map::{json, markdown};
pub use service::{Command, ModbusService, Origin, ServerHandles, ServicePolicy};
pub use snapshot::{RegisterSnapshot, SnapshotSource};
pub use tcp::connection as serve_tcp_connection;

/// Errors of the Modbus server.
#[derive(Debug, thiserror::Error)]
pub enum ModbusError {
    /// The TCP listener could not bind.
    #[error("modbus tcp: cannot bind {addr}: {source}")]
    Bind {
        /// Address asked for.
        addr: SocketAddr,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A configuration value is unusable.
    #[error("modbus config: {field} = {value}: {why}")]
    InvalidConfig {
        /// Field name in the board file.
        field: &'static str,
        /// The value found, printed.
        value: String,
        /// What is allowed.
        why: &'static str,
    },
    /// The serial line could not be opened.
    #[error("modbus rtu: cannot open {path}: {source}")]
    Serial {
        /// Device path.
        path: String,
        /// Underlying error.
        source: tokio_serial::Error,
    },
    /// The RTU server returned an error (line noise, device gone).
    #[error("modbus rtu server stopped: {source}")]
    RtuStopped {
        /// Underlying error.
        source: std::io::Error,
    },
}

/// Serial parity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Parity {
    /// No parity (two stop bits).
    None,
    /// Even parity (one stop bit): the Modbus serial default.
    Even,
    /// Odd parity (one stop bit).
    Odd,
}

/// `[modbus.tcp]` of the board file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TcpConfig {
    /// Serve Modbus TCP. On by default: it is the SCADA link of the box.
    pub enabled: bool,
    /// Address to bind. 127.0.0.1 by default so nothing is exposed unless a board says so
    /// (a device board sets 0.0.0.0 or its SCADA-side interface).
    pub bind_addr: IpAddr,
    /// Port; 502 is the registered Modbus port, 0 picks a free one (tests).
    pub port: u16,
    /// Simultaneous connections; more are closed at once. 8: a substation has one or two
    /// masters plus an engineering laptop, and each connection costs a task and a socket.
    pub max_connections: usize,
    /// Close a connection silent for this long (s). 60 s: SCADA polls every few seconds, and a
    /// dead peer must not hold a connection slot forever.
    pub idle_timeout_s: f64,
    /// Once a frame has started, its rest must arrive within this (ms); also the write timeout.
    /// 1000 ms: a frame is one TCP segment, so anything slower is a broken or hostile peer.
    pub frame_timeout_ms: u64,
    /// Largest MBAP length accepted (unit id + PDU, bytes), at most 254 (the specification's
    /// maximum); a larger length closes the connection before any PDU byte is buffered.
    pub max_mbap_length: u16,
    /// Client addresses allowed to connect; empty allows any.
    pub allow: Vec<IpAddr>,
}

impl Default for TcpConfig {
    fn default() -> Self {
        TcpConfig {
            enabled: true,
            bind_addr: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: 502,
            max_connections: 8,
            idle_timeout_s: 60.0,
            frame_timeout_ms: 1000,
            max_mbap_length: 254,
            allow: Vec::new(),
        }
    }
}

/// `[modbus.rtu]` of the board file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtuConfig {
    /// Serve Modbus RTU. Off by default: only boards with an RS-485 port turn it on.
    pub enabled: bool,
    /// Serial device path.
    pub path: String,
    /// Baud rate; 19200 is the default of the Modbus serial line specification.
    pub baud: u32,
    /// Parity; even is the Modbus serial default.
    pub parity: Parity,
    /// Default unit id, used for the settings when the settings file is missing
    /// ([`ModbusConfig::default_settings`]); the live value is the `unit_id` holding register.
    pub unit_id: u8,
    /// Wait before reopening the line after an error (ms). 1000 ms keeps a missing adapter from
    /// spinning the CPU.
    pub restart_delay_ms: u64,
}

impl Default for RtuConfig {
    fn default() -> Self {
        RtuConfig {
            enabled: false,
            path: "/dev/ttyS1".into(),
            baud: 19200,
            parity: Parity::Even,
            unit_id: 1,
            restart_delay_ms: 1000,
        }
    }
}

/// The `[modbus]` section of the board file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModbusConfig {
    /// Modbus TCP.
    pub tcp: TcpConfig,
    /// Modbus RTU.
    pub rtu: RtuConfig,
    /// Refuse every write with exception 01 (monitoring-only installations). Off by default.
    pub read_only: bool,
    /// How long a write of 1 to the `settings_unlock` coil allows settings writes (s). 300 s is
    /// enough for an engineer to enter a few values; then the settings lock again by themselves.
    pub unlock_timeout_s: f64,
}

impl Default for ModbusConfig {
    fn default() -> Self {
        ModbusConfig { tcp: TcpConfig::default(), rtu: RtuConfig::default(), read_only: false, unlock_timeout_s: 300.0 }
    }
}

fn invalid(field: &'static str, value: impl ToString, why: &'static str) -> ModbusError {
    ModbusError::InvalidConfig { field, value: value.to_string(), why }
}

impl ModbusConfig {
    fn unlock_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.unlock_timeout_s)
    }

    /// Check the values a board may get wrong.
    pub fn validate(&self) -> Result<(), ModbusError> {
        let t = &self.tcp;
        if t.max_connections == 0 || t.max_connections > 1024 {
            return Err(invalid("tcp.max_connections", t.max_connections, "1..=1024"));
        }
        if !(t.idle_timeout_s.is_finite() && t.idle_timeout_s > 0.0 && t.idle_timeout_s <= 86_400.0) {
            return Err(invalid("tcp.idle_timeout_s", t.idle_timeout_s, "0 < s <= 86400"));
        }
        if t.frame_timeout_ms == 0 || t.frame_timeout_ms > 60_000 {
            return Err(invalid("tcp.frame_timeout_ms", t.frame_timeout_ms, "1..=60000"));
        }
        if !(6..=254).contains(&t.max_mbap_length) {
            return Err(invalid("tcp.max_mbap_length", t.max_mbap_length, "6..=254"));
        }
        if !(1..=247).contains(&self.rtu.unit_id) {
            return Err(invalid("rtu.unit_id", self.rtu.unit_id, "1..=247"));
        }
        if self.rtu.baud == 0 {
            return Err(invalid("rtu.baud", self.rtu.baud, "> 0"));
        }
        let u = self.unlock_timeout_s;
        if !(u.is_finite() && u > 0.0 && u <= 86_400.0) {
            return Err(invalid("unlock_timeout_s", u, "0 < s <= 86400"));
        }
        Ok(())
    }

    /// Settings defaults for this board: thresholds from the alarm section, unit id from RTU.
    pub fn default_settings(&self, alarm: &crate::alarm::AlarmConfig) -> crate::settings::Settings {
        crate::settings::Settings { unit_id: self.rtu.unit_id, ..crate::settings::Settings::from_alarm_config(alarm) }
    }
}

/// A running server: its tasks stop when this is dropped (or [`Server::shutdown`] is called).
#[derive(Debug)]
pub struct Server {
    tcp_addr: Option<SocketAddr>,
    service: Arc<ModbusService>,
    tasks: Vec<JoinHandle<()>>,
}

impl Server {
    /// Validate `cfg`, bind TCP (port 0 works: see [`Server::tcp_addr`]) and start the TCP
    /// accept loop and the RTU restart loop as configured. Call inside a tokio runtime.
    pub async fn spawn(cfg: &ModbusConfig, handles: ServerHandles) -> Result<Server, ModbusError> {
        cfg.validate()?;
        let policy = ServicePolicy { read_only: cfg.read_only, unlock_timeout: cfg.unlock_timeout() };
        let service = Arc::new(ModbusService::new(handles, policy));
        let mut tasks = Vec::new();
        let mut tcp_addr = None;
        if cfg.tcp.enabled {
            let addr = SocketAddr::new(cfg.tcp.bind_addr, cfg.tcp.port);
            let listener =
                tokio::net::TcpListener::bind(addr).await.map_err(|source| ModbusError::Bind { addr, source })?;
            tcp_addr = Some(listener.local_addr().map_err(|source| ModbusError::Bind { addr, source })?);
            let mut tcp_cfg = cfg.tcp.clone();
            tcp_cfg.allow = tcp_cfg.allow.iter().map(IpAddr::to_canonical).collect();
            tasks.push(tokio::spawn(tcp::serve(listener, Arc::clone(&service), tcp_cfg)));
            tracing::info!(addr = ?tcp_addr, "modbus tcp listening");
        }
        if cfg.rtu.enabled {
            tasks.push(tokio::spawn(rtu::run(cfg.rtu.clone(), Arc::clone(&service))));
            tracing::info!(path = %cfg.rtu.path, baud = cfg.rtu.baud, "modbus rtu started");
        }
        Ok(Server { tcp_addr, service, tasks })
    }

    /// The bound TCP address (the real port when the config asked for 0).
    pub fn tcp_addr(&self) -> Option<SocketAddr> {
        self.tcp_addr
    }

    /// The request handler (for in-process use and tests).
    pub fn service(&self) -> &Arc<ModbusService> {
        &self.service
    }

    /// Stop the listener, the RTU loop and every connection.
    pub fn shutdown(mut self) {
        self.abort_all();
    }

    fn abort_all(&mut self) {
        for t in self.tasks.drain(..) {
            t.abort();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.abort_all();
    }
}
