//! The Modbus application layer shared by TCP and RTU: requests → responses or exceptions, from the latest snapshot.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, watch};
use tokio_modbus::bytes::Bytes;
use tokio_modbus::prelude::{
    ConformityLevel, DeviceIdObject, ExceptionCode, ReadCode, ReadDeviceIdentificationResponse, Request, Response,
};

use super::map::*;
use super::snapshot::{discrete_inputs, holding_to_settings, settings_to_holding, LiveState, RegisterSnapshot};
use crate::settings::{Settings, SettingsError, SettingsStore};

/// Most registers one read may return (Modbus application protocol 1.1b3, §6.3/6.4).
pub const MAX_READ_REGISTERS: u16 = 125;
/// Most registers one FC 16 write may carry (§6.12).
pub const MAX_WRITE_REGISTERS: u16 = 123;
/// Most bits one read may return (§6.1/6.2).
pub const MAX_READ_BITS: u16 = 2000;
/// Most coils one FC 15 write may carry (§6.11).
pub const MAX_WRITE_BITS: u16 = 1968;

/// Vendor name answered to FC 43/14.
pub const VENDOR: &str = "icesight";
/// Product code answered to FC 43/14.
pub const PRODUCT_CODE: &str = "icesight";
/// Product name answered to FC 43/14.
pub const PRODUCT_NAME: &str = "icesight stereo ice monitor";

/// A command for the device loop, sent when SCADA writes a command coil.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Acknowledge the latched alarm (`AlarmMachine::acknowledge`).
    AcknowledgeAlarm,
    /// Take a measurement now instead of waiting for the interval.
    MeasureNow,
}

/// What the server needs from the rest of the device.
#[derive(Debug, Clone)]
pub struct ServerHandles {
    /// The latest snapshot; the loop publishes with `watch::Sender::send_replace`.
    pub snapshot: watch::Receiver<RegisterSnapshot>,
    /// The settings in force; writes go through it (validated, persisted, then published to
    /// the loop's `SettingsStore::subscribe` receiver).
    pub settings: Arc<SettingsStore>,
    /// Commands for the loop (acknowledge, measure now); a full queue answers exception 06.
    pub commands: mpsc::Sender<Command>,
}

/// Behaviour switches of the application layer.
#[derive(Debug, Clone, Copy)]
pub struct ServicePolicy {
    /// Refuse every write (coils and registers) with exception 01.
    pub read_only: bool,
    /// How long a write of 1 to `settings_unlock` allows settings writes.
    pub unlock_timeout: Duration,
}

/// The request handler. One per server, shared by every connection and the RTU line.
#[derive(Debug)]
pub struct ModbusService {
    handles: ServerHandles,
    policy: ServicePolicy,
    started: Instant,
    unlocked_until: Mutex<Option<Instant>>,
}

fn check_read(address: u16, quantity: u16, max: u16, len: u16) -> Result<(), ExceptionCode> {
    if quantity == 0 || quantity > max {
        return Err(ExceptionCode::IllegalDataValue);
    }
    range(address, quantity, len)
}

fn range(address: u16, quantity: u16, len: u16) -> Result<(), ExceptionCode> {
    match address.checked_add(quantity) {
        Some(end) if end <= len => Ok(()),
        _ => Err(ExceptionCode::IllegalDataAddress),
    }
}

/// Exception 02 for a register range that would take one half of a 32-bit value: the map's
/// convention is that `u32`/`f32` values are read (and written) whole, in one request, so a
/// client can never combine halves from two different snapshots.
fn whole_values(table: Table, address: u16, quantity: u16) -> Result<(), ExceptionCode> {
    let (start, end) = (u32::from(address), u32::from(address) + u32::from(quantity));
    let inside = |x: u32, p: &Point| x > u32::from(p.address) && x < u32::from(p.address) + u32::from(p.kind.width());
    let split = points().iter().filter(|p| p.table == table && p.kind.width() > 1).any(|p| inside(start, p) || inside(end, p));
    if split {
        Err(ExceptionCode::IllegalDataAddress)
    } else {
        Ok(())
    }
}

fn slice<T: Copy>(table: &[T], address: u16, quantity: u16) -> Vec<T> {
    let a = usize::from(address);
    table.get(a..a + usize::from(quantity)).map(<[T]>::to_vec).unwrap_or_default()
}

impl ModbusService {
    /// A service answering from `handles` under `policy`.
    pub fn new(handles: ServerHandles, policy: ServicePolicy) -> Self {
        ModbusService { handles, policy, started: Instant::now(), unlocked_until: Mutex::new(None) }
    }

    /// The unit id currently in force (RTU answers only this one).
    pub fn unit_id(&self) -> u8 {
        self.handles.settings.current().unit_id
    }

    fn unlocked(&self, now: Instant) -> bool {
        match self.unlocked_until.lock() {
            Ok(g) => g.is_some_and(|t| now < t),
            Err(_) => false,
        }
    }

    fn set_unlocked(&self, on: bool) {
        if let Ok(mut g) = self.unlocked_until.lock() {
            *g = on.then(|| Instant::now() + self.policy.unlock_timeout);
        }
    }

    /// The input table as a client would read it now.
    pub fn input_now(&self) -> [u16; INPUT_LEN as usize] {
        let now = Instant::now();
        let interval = f64::from(self.handles.settings.current().measurement_interval_s);
        let live = LiveState {
            started: self.started,
            settings_defaulted: self.handles.settings.defaulted(),
            unlocked: self.unlocked(now),
            loop_stale: Duration::from_secs_f64(super::snapshot::loop_stale_after_s(interval)),
        };
        let snap = *self.handles.snapshot.borrow();
        snap.live(now, &live)
    }

    /// Answer one request made in-process (tests, fuzzing): [`ModbusService::handle_from`].
    pub async fn handle(&self, req: Request<'_>) -> Result<Response, ExceptionCode> {
        self.handle_from(Origin::InProcess, req).await
    }

    /// Answer one request from `who`. Checks, in the specification's order: function (01),
    /// quantity (03), address (02), then executes (03 invalid value, 01 locked or read-only, 04
    /// failure). Every unlock-coil write and every settings write is logged with `who` (target
    /// `icesight::audit`), accepted or not.
    pub async fn handle_from(&self, who: Origin, req: Request<'_>) -> Result<Response, ExceptionCode> {
        use Request::*;
        match req {
            ReadCoils(a, q) => {
                check_read(a, q, MAX_READ_BITS, COIL_LEN)?;
                let coils = [false, false, self.unlocked(Instant::now())];
                Ok(Response::ReadCoils(slice(&coils, a, q)))
            }
            ReadDiscreteInputs(a, q) => {
                check_read(a, q, MAX_READ_BITS, DISCRETE_LEN)?;
                Ok(Response::ReadDiscreteInputs(slice(&discrete_inputs(&self.input_now()), a, q)))
            }
            ReadHoldingRegisters(a, q) => {
                check_read(a, q, MAX_READ_REGISTERS, HOLDING_LEN)?;
                whole_values(Table::Holding, a, q)?;
                let regs = settings_to_holding(&self.handles.settings.current());
                Ok(Response::ReadHoldingRegisters(slice(&regs, a, q)))
            }
            ReadInputRegisters(a, q) => {
                check_read(a, q, MAX_READ_REGISTERS, INPUT_LEN)?;
                whole_values(Table::Input, a, q)?;
                Ok(Response::ReadInputRegisters(slice(&self.input_now(), a, q)))
            }
            WriteSingleCoil(a, v) => {
                range(a, 1, COIL_LEN)?;
                self.writable().inspect_err(|&e| audit_coil_refused(who, a, v, e))?;
                self.write_coil(who, a, v)?;
                Ok(Response::WriteSingleCoil(a, v))
            }
            WriteMultipleCoils(a, coils) => {
                let q = u16::try_from(coils.len()).map_err(|_| ExceptionCode::IllegalDataValue)?;
                check_read(a, q, MAX_WRITE_BITS, COIL_LEN)?;
                self.writable().inspect_err(|&e| audit_coil_refused(who, a, coils.first().copied().unwrap_or(false), e))?;
                for (i, &v) in coils.iter().enumerate() {
                    self.write_coil(who, a + i as u16, v)?;
                }
                Ok(Response::WriteMultipleCoils(a, q))
            }
            WriteSingleRegister(a, v) => {
                range(a, 1, HOLDING_LEN)?;
                whole_values(Table::Holding, a, 1)?;
                self.write_registers(who, a, &[v]).await?;
                Ok(Response::WriteSingleRegister(a, v))
            }
            WriteMultipleRegisters(a, words) => {
                let q = u16::try_from(words.len()).map_err(|_| ExceptionCode::IllegalDataValue)?;
                check_read(a, q, MAX_WRITE_REGISTERS, HOLDING_LEN)?;
                whole_values(Table::Holding, a, q)?;
                self.write_registers(who, a, &words).await?;
                Ok(Response::WriteMultipleRegisters(a, q))
            }
            ReadDeviceIdentification(code, object) => device_identification(code, object),
            _ => Err(ExceptionCode::IllegalFunction),
        }
    }

    fn writable(&self) -> Result<(), ExceptionCode> {
        if self.policy.read_only {
            Err(ExceptionCode::IllegalFunction)
        } else {
            Ok(())
        }
    }

    fn write_coil(&self, who: Origin, address: u16, on: bool) -> Result<(), ExceptionCode> {
        let cmd = match address {
            a if a == ACKNOWLEDGE_ALARM.address && on => Command::AcknowledgeAlarm,
            a if a == MEASURE_NOW.address && on => Command::MeasureNow,
            a if a == SETTINGS_UNLOCK.address => {
                let old = self.unlocked(Instant::now());
                self.set_unlocked(on);
                tracing::info!(target: "icesight::audit", who = %who, what = "settings_unlock", old, new = on, "settings unlock coil written");
                return Ok(());
            }
            _ => return Ok(()), // writing 0 to a momentary command coil does nothing
        };
        self.handles.commands.try_send(cmd).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => ExceptionCode::ServerDeviceBusy,
            mpsc::error::TrySendError::Closed(_) => ExceptionCode::ServerDeviceFailure,
        })
    }

    async fn write_registers(&self, who: Origin, address: u16, values: &[u16]) -> Result<(), ExceptionCode> {
        let refused = |e: ExceptionCode, why: &str| {
            tracing::warn!(target: "icesight::audit", who = %who, what = "settings", address, registers = values.len(), exception = ?e, why, "settings write refused");
            e
        };
        self.writable().map_err(|e| refused(e, "read-only"))?;
        if !self.unlocked(Instant::now()) {
            return Err(refused(ExceptionCode::IllegalFunction, "locked"));
        }
        let base = self.handles.settings.current();
        let new = holding_to_settings(&base, address, values).ok_or_else(|| refused(ExceptionCode::IllegalDataValue, "not a value"))?;
        match self.handles.settings.apply(new).await {
            Ok(()) => {
                audit_settings(who, &base, &new);
                Ok(())
            }
            Err(SettingsError::Io { .. } | SettingsError::Task(_) | SettingsError::Decode(_)) => {
                Err(refused(ExceptionCode::ServerDeviceFailure, "not persisted"))
            }
            Err(e) => Err(refused(ExceptionCode::IllegalDataValue, &e.to_string())),
        }
    }
}

/// Who sent a request, for the audit log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// A Modbus TCP client, by its address.
    Tcp(std::net::SocketAddr),
    /// The RS-485 line (RTU carries no sender address).
    Rtu,
    /// A caller inside this process (tests, fuzzing).
    InProcess,
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Origin::Tcp(a) => write!(f, "{a}"),
            Origin::Rtu => f.write_str("rtu"),
            Origin::InProcess => f.write_str("in-process"),
        }
    }
}

/// A coil write refused before it was looked at (read-only server): logged when it is the unlock.
fn audit_coil_refused(who: Origin, address: u16, on: bool, e: ExceptionCode) {
    if address == SETTINGS_UNLOCK.address {
        tracing::warn!(target: "icesight::audit", who = %who, what = "settings_unlock", new = on, exception = ?e, "settings unlock refused (read-only)");
    }
}

/// One line per setting an accepted write changed, with its old and new value (one line saying
/// so when it changed none).
fn audit_settings(who: Origin, old: &Settings, new: &Settings) {
    let mut changed = 0;
    macro_rules! each {
        ($($field:ident),*) => {$(
            if old.$field != new.$field {
                changed += 1;
                tracing::info!(target: "icesight::audit", who = %who, what = stringify!($field), old = %old.$field, new = %new.$field, "setting written");
            }
        )*};
    }
    each!(warning_threshold_mm, alarm_threshold_mm, hysteresis_mm, debounce_raise, debounce_clear, bare_diameter_mm, ice_density_kg_per_m3, measurement_interval_s, unit_id);
    // A field added to Settings stops this compiling until it is listed above.
    let Settings { warning_threshold_mm: _, alarm_threshold_mm: _, hysteresis_mm: _, debounce_raise: _, debounce_clear: _, bare_diameter_mm: _, ice_density_kg_per_m3: _, measurement_interval_s: _, unit_id: _ } = *new;
    if changed == 0 {
        tracing::info!(target: "icesight::audit", who = %who, what = "settings", "settings written, none changed");
    }
}

/// FC 43 / MEI 14: basic objects 0–2 (vendor, product code, version) and regular 4 (product name).
pub fn device_identification(code: ReadCode, object: u8) -> Result<Response, ExceptionCode> {
    let objects: [(u8, &str); 4] = [(0, VENDOR), (1, PRODUCT_CODE), (2, env!("CARGO_PKG_VERSION")), (4, PRODUCT_NAME)];
    let obj = |id: u8, v: &str| DeviceIdObject { id, value: Bytes::copy_from_slice(v.as_bytes()) };
    let device_id_objects: Vec<DeviceIdObject> = match code {
        ReadCode::Specific => {
            let (id, v) = objects.iter().find(|(id, _)| *id == object).ok_or(ExceptionCode::IllegalDataAddress)?;
            vec![obj(*id, v)]
        }
        _ => {
            let last = if code == ReadCode::Basic { 2 } else { 0x7F };
            // An object id we do not have restarts the stream at 0 (§6.21).
            let start = if objects.iter().any(|(id, _)| *id == object && *id <= last) { object } else { 0 };
            objects.iter().filter(|(id, _)| *id >= start && *id <= last).map(|(id, v)| obj(*id, v)).collect()
        }
    };
    Ok(Response::ReadDeviceIdentification(ReadDeviceIdentificationResponse {
        read_code: code,
        conformity_level: ConformityLevel::RegularIdentification,
        more_follows: false,
        next_object_id: 0,
        device_id_objects,
    }))
}

/// True for the requests that change something (executed but never answered on broadcast).
pub fn is_write(req: &Request<'_>) -> bool {
    matches!(
        req,
        Request::WriteSingleCoil(..)
            | Request::WriteMultipleCoils(..)
            | Request::WriteSingleRegister(..)
            | Request::WriteMultipleRegisters(..)
    )
}
