//! The running device: the engine on its own thread, the Modbus server and command forwarding on
//! tokio, the systemd watchdog, SIGINT/SIGTERM, and a clean shutdown that saves the settings.

use super::engine::{Cycle, Engine, Report};
use super::workspace::Calibrations;
use super::{system, DeviceConfig, DeviceError};
use crate::capture::FrameSource;
use crate::modbus::map::INPUT_LEN;
use crate::modbus::{Command, RegisterSnapshot, Server, ServerHandles};
use crate::settings::SettingsStore;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// Commands queued for the loop thread (bounded: a full queue drops a repeated coil write).
const LOOP_QUEUE: usize = 16;

/// A message for the loop thread.
#[derive(Debug, Clone, Copy)]
enum LoopMsg {
    Command(Command),
    Stop,
}

/// What the loop thread did, returned at shutdown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    /// Measurements made (camera faults included).
    pub measurements: u32,
    /// Cycles that ended in a camera fault.
    pub camera_faults: u32,
    /// True when a `--once` replay ran out of pairs.
    pub finished: bool,
    /// Peak resident memory of the process (bytes), when known.
    pub peak_rss_bytes: Option<u64>,
}

/// Shared between the loop thread and the tokio side.
struct Shared {
    /// Milliseconds since `epoch` at the loop's last completed cycle or tick (watchdog).
    progress_ms: AtomicU64,
    /// The loop thread has returned.
    done: AtomicBool,
    epoch: Instant,
}

/// A running device. Dropping it without [`Device::shutdown`] stops the loop and the server
/// without saving.
pub struct Device {
    rt: tokio::runtime::Runtime,
    server: Option<Server>,
    loop_tx: SyncSender<LoopMsg>,
    thread: Option<JoinHandle<RunSummary>>,
    store: Arc<SettingsStore>,
    settings_path: Option<std::path::PathBuf>,
    shared: Arc<Shared>,
    done_rx: watch::Receiver<bool>,
}

fn runtime_err(e: impl std::fmt::Display) -> DeviceError {
    DeviceError::Runtime(e.to_string())
}

impl Device {
    /// Starts the server and the loop. `observer` sees every cycle's report on the loop thread.
    pub fn start(cfg: DeviceConfig, source: Box<dyn FrameSource>, calibs: Calibrations, once: bool, mut observer: Box<dyn FnMut(&Report) + Send>) -> Result<Device, DeviceError> {
        cfg.validate()?;
        opencv::core::set_num_threads(cfg.opencv_threads)?;
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).thread_name("icesight-io").enable_all().build().map_err(runtime_err)?;
        let defaults = cfg.default_settings();
        let store = match &cfg.settings_path {
            Some(p) => {
                if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|source| DeviceError::Io { path: dir.to_path_buf(), source })?;
                }
                let (store, err) = SettingsStore::open(p, defaults);
                if let Some(e) = err {
                    tracing::warn!("settings: {e}; board defaults apply");
                }
                store
            }
            None => SettingsStore::in_memory(defaults),
        };
        let store = Arc::new(store);
        let mut cfg = cfg;
        if cfg.interval_from_settings && !store.defaulted() && cfg.settings_path.is_some() {
            // Settings a SCADA wrote before a restart win over the board's interval.
            cfg.interval_s = f64::from(store.current().measurement_interval_s);
        }
        let (snap_tx, snap_rx) = watch::channel(RegisterSnapshot::empty());
        let (cmd_tx, mut cmd_rx) = mpsc::channel::<Command>(8);
        let handles = ServerHandles { snapshot: snap_rx, settings: Arc::clone(&store), commands: cmd_tx };
        let modbus = cfg.modbus.clone();
        let server = rt.block_on(Server::spawn(&modbus, handles))?;
        let tick = Duration::from_secs_f64(cfg.tick_s);
        let settings_path = cfg.settings_path.clone();
        let mut engine = Engine::new(cfg, source, calibs, snap_tx, store.subscribe())?;
        let (loop_tx, loop_rx) = sync_channel::<LoopMsg>(LOOP_QUEUE);
        let fwd = loop_tx.clone();
        rt.spawn(async move {
            while let Some(c) = cmd_rx.recv().await {
                if fwd.try_send(LoopMsg::Command(c)).is_err() {
                    tracing::warn!(command = ?c, "loop busy; command dropped");
                }
            }
        });
        let shared = Arc::new(Shared { progress_ms: AtomicU64::new(0), done: AtomicBool::new(false), epoch: Instant::now() });
        let (done_tx, done_rx) = watch::channel(false);
        let sh = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("icesight-loop".into())
            .spawn(move || {
                let mut next_measure = Instant::now();
                let mut next_tick = Instant::now() + tick;
                let mut finished = false;
                let stamp = |sh: &Shared| sh.progress_ms.store(sh.epoch.elapsed().as_millis() as u64, Ordering::Relaxed);
                loop {
                    let now = Instant::now();
                    if now >= next_measure {
                        if engine.measure_once(&mut *observer) == Cycle::EndOfStream && once {
                            finished = true;
                            break;
                        }
                        stamp(&sh);
                        if !engine.is_virtual() {
                            next_measure = engine.next_due(now).max(Instant::now());
                            continue;
                        }
                        // Simulated time: the next cycle is due at once; only the commands wait.
                        match loop_rx.try_recv() {
                            Ok(LoopMsg::Command(Command::AcknowledgeAlarm)) => engine.acknowledge(),
                            Ok(LoopMsg::Command(Command::MeasureNow)) | Err(std::sync::mpsc::TryRecvError::Empty) => {}
                            Ok(LoopMsg::Stop) | Err(std::sync::mpsc::TryRecvError::Disconnected) => break,
                        }
                        continue;
                    }
                    if now >= next_tick {
                        engine.tick();
                        next_tick = now + tick;
                        stamp(&sh);
                    }
                    let wait = next_measure.min(next_tick).saturating_duration_since(Instant::now());
                    match loop_rx.recv_timeout(wait) {
                        Ok(LoopMsg::Command(Command::MeasureNow)) => next_measure = Instant::now(),
                        Ok(LoopMsg::Command(Command::AcknowledgeAlarm)) => engine.acknowledge(),
                        Ok(LoopMsg::Stop) | Err(RecvTimeoutError::Disconnected) => break,
                        Err(RecvTimeoutError::Timeout) => {}
                    }
                }
                sh.done.store(true, Ordering::Release);
                let _ = done_tx.send(true);
                RunSummary { measurements: engine.count(), camera_faults: engine.camera_faults(), finished, peak_rss_bytes: None }
            })
            .map_err(runtime_err)?;
        if let Some(wd) = system::watchdog_timeout() {
            let sh = Arc::clone(&shared);
            rt.spawn(async move {
                let mut every = tokio::time::interval(wd / 2);
                loop {
                    every.tick().await;
                    let age_ms = sh.epoch.elapsed().as_millis() as u64 - sh.progress_ms.load(Ordering::Relaxed);
                    // Only a loop that made progress within the watchdog period keeps the process alive.
                    if !sh.done.load(Ordering::Acquire) && u128::from(age_ms) < wd.as_millis() {
                        system::notify("WATCHDOG=1");
                    }
                }
            });
        }
        system::notify("READY=1");
        Ok(Device { rt, server: Some(server), loop_tx, thread: Some(thread), store, settings_path, shared, done_rx })
    }

    /// The bound Modbus TCP address (the real port when the board asked for 0).
    pub fn tcp_addr(&self) -> Option<SocketAddr> {
        self.server.as_ref().and_then(Server::tcp_addr)
    }

    /// True once the loop has returned (a `--once` replay ran out of pairs).
    pub fn finished(&self) -> bool {
        self.shared.done.load(Ordering::Acquire)
    }

    /// Blocks until SIGINT or SIGTERM, or until the loop returns by itself.
    pub fn wait(&mut self) -> Result<(), DeviceError> {
        let mut done = self.done_rx.clone();
        self.rt.block_on(async move {
            let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).map_err(runtime_err)?;
            tokio::select! {
                r = tokio::signal::ctrl_c() => { r.map_err(runtime_err)?; tracing::info!("SIGINT: shutting down"); }
                _ = term.recv() => tracing::info!("SIGTERM: shutting down"),
                _ = done.wait_for(|d| *d) => {}
            }
            Ok(())
        })
    }

    /// Reads the whole input table over Modbus TCP with a real client, as SCADA would.
    pub fn read_input_registers(&self) -> Result<Vec<u16>, DeviceError> {
        let addr = self.tcp_addr().ok_or_else(|| runtime_err("Modbus TCP is disabled on this board"))?;
        self.rt.block_on(async move {
            use tokio_modbus::prelude::*;
            let mut ctx = tokio::time::timeout(Duration::from_secs(5), tcp::connect(addr)).await.map_err(runtime_err)?.map_err(runtime_err)?;
            let regs = ctx.read_input_registers(0, INPUT_LEN).await.map_err(runtime_err)?.map_err(|e| runtime_err(format!("exception {e:?}")))?;
            let _ = ctx.disconnect().await;
            Ok(regs)
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &Arc<SettingsStore> {
        &self.store
    }

    /// Stops the loop (waiting for the cycle in progress), saves the settings, stops the server.
    pub fn shutdown(mut self) -> Result<RunSummary, DeviceError> {
        system::notify("STOPPING=1");
        let _ = self.loop_tx.send(LoopMsg::Stop);
        let summary = match self.thread.take() {
            Some(t) => t.join().map_err(|_| runtime_err("the loop thread panicked"))?,
            None => RunSummary { measurements: 0, camera_faults: 0, finished: false, peak_rss_bytes: None },
        };
        if let Some(s) = self.server.take() {
            s.shutdown();
        }
        if let Some(p) = self.settings_path.take() {
            self.store.current().save(&p)?;
            tracing::info!(path = %p.display(), "settings saved");
        }
        Ok(RunSummary { peak_rss_bytes: system::peak_rss_bytes(), ..summary })
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        let _ = self.loop_tx.send(LoopMsg::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(s) = self.server.take() {
            s.shutdown();
        }
    }
}
