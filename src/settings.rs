//! Operator settings written from SCADA: validation, postcard + CRC encoding, atomic persistence, the shared store.
//!
//! File layout: `[version: u8][postcard(Settings)][CRC-32/ISO-HDLC of the preceding bytes, LE]`.
//! Saving writes `<file>.tmp`, fsyncs it, renames it over the file and fsyncs the folder, so a
//! power cut leaves either the old or the new file. Loading never fails: a missing, truncated or
//! corrupt file gives the defaults and `defaulted = true`, which the register map shows.
#![forbid(unsafe_code)]

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};
use tokio::sync::{watch, Mutex};

use crate::alarm::{AlarmConfig, Thresholds};

/// Version byte at the start of the settings file; bump when [`Settings`] changes shape.
pub const SETTINGS_VERSION: u8 = 1;

const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Errors of settings validation, encoding and persistence.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// A field is outside its allowed range.
    #[error("setting {field} = {value} is outside {min}..={max}")]
    OutOfRange {
        /// Field name (as in the register map).
        field: &'static str,
        /// The value given.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// The warning threshold is not strictly below the alarm threshold.
    #[error("warning threshold {warning_mm} mm must be below alarm threshold {alarm_mm} mm")]
    WarningNotBelowAlarm {
        /// Warning threshold (mm).
        warning_mm: f64,
        /// Alarm threshold (mm).
        alarm_mm: f64,
    },
    /// The hysteresis is so large the warning could never clear.
    #[error("hysteresis {hysteresis_mm} mm must be below the warning threshold {warning_mm} mm")]
    HysteresisTooLarge {
        /// Hysteresis (mm).
        hysteresis_mm: f64,
        /// Warning threshold (mm).
        warning_mm: f64,
    },
    /// The file is shorter than a version byte plus a CRC.
    #[error("settings file too short: {len} bytes")]
    TooShort {
        /// Bytes found.
        len: usize,
    },
    /// The version byte is not [`SETTINGS_VERSION`].
    #[error("settings file version {found}, expected {expected}")]
    BadVersion {
        /// Version found.
        found: u8,
        /// Version this build reads.
        expected: u8,
    },
    /// The CRC does not match the content.
    #[error("settings file CRC {stored:#010x} does not match computed {computed:#010x}")]
    BadCrc {
        /// CRC stored in the file.
        stored: u32,
        /// CRC computed over the content.
        computed: u32,
    },
    /// The payload is not a valid postcard encoding of [`Settings`].
    #[error("settings payload does not decode: {0}")]
    Decode(#[from] postcard::Error),
    /// Reading or writing the file failed.
    #[error("settings file {path}: {source}")]
    Io {
        /// The file or folder concerned.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The blocking persistence task did not complete.
    #[error("settings persistence task failed: {0}")]
    Task(String),
}

/// Settings SCADA may change; the defaults come from the board ([`Settings::from_alarm_config`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Warning threshold on radial ice thickness (mm), 0.1–100.
    pub warning_threshold_mm: f32,
    /// Alarm threshold (mm), 0.1–100, above the warning threshold.
    pub alarm_threshold_mm: f32,
    /// A level clears only below threshold − hysteresis (mm), 0–50, below the warning threshold.
    pub hysteresis_mm: f32,
    /// Consecutive valid measurements to raise a level, 1–100.
    pub debounce_raise: u16,
    /// Consecutive valid measurements to clear a level, 1–100.
    pub debounce_clear: u16,
    /// Bare conductor diameter d (mm), 1–100; default 28.1 mm (ACSR "Drake", a common HV conductor).
    pub bare_diameter_mm: f32,
    /// Ice density ρ (kg/m³), 100–1000; default 900 (glaze, ASCE 7 minimum).
    pub ice_density_kg_per_m3: f32,
    /// Time between measurements (s), 1–3600; default 60.
    pub measurement_interval_s: u16,
    /// Modbus unit id (RTU address), 1–247; default 1.
    pub unit_id: u8,
}

impl Default for Settings {
    fn default() -> Self {
        Settings::from_alarm_config(&AlarmConfig::default())
    }
}

fn check(field: &'static str, value: f64, min: f64, max: f64) -> Result<(), SettingsError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(SettingsError::OutOfRange { field, value, min, max })
    }
}

impl Settings {
    /// Defaults: thresholds from the board's alarm section, the rest as documented per field.
    pub fn from_alarm_config(cfg: &AlarmConfig) -> Self {
        Settings {
            warning_threshold_mm: cfg.warning_threshold_mm,
            alarm_threshold_mm: cfg.alarm_threshold_mm,
            hysteresis_mm: cfg.hysteresis_mm,
            debounce_raise: cfg.debounce_raise,
            debounce_clear: cfg.debounce_clear,
            bare_diameter_mm: 28.1,
            ice_density_kg_per_m3: 900.0,
            measurement_interval_s: 60,
            unit_id: 1,
        }
    }

    /// Check ranges and the relations between fields.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let (w, a, h) =
            (f64::from(self.warning_threshold_mm), f64::from(self.alarm_threshold_mm), f64::from(self.hysteresis_mm));
        check("warning_threshold_mm", w, 0.1, 100.0)?;
        check("alarm_threshold_mm", a, 0.1, 100.0)?;
        check("hysteresis_mm", h, 0.0, 50.0)?;
        check("debounce_raise", self.debounce_raise.into(), 1.0, 100.0)?;
        check("debounce_clear", self.debounce_clear.into(), 1.0, 100.0)?;
        check("bare_diameter_mm", self.bare_diameter_mm.into(), 1.0, 100.0)?;
        check("ice_density_kg_per_m3", self.ice_density_kg_per_m3.into(), 100.0, 1000.0)?;
        check("measurement_interval_s", self.measurement_interval_s.into(), 1.0, 3600.0)?;
        check("unit_id", self.unit_id.into(), 1.0, 247.0)?;
        if w >= a {
            return Err(SettingsError::WarningNotBelowAlarm { warning_mm: w, alarm_mm: a });
        }
        if h >= w {
            return Err(SettingsError::HysteresisTooLarge { hysteresis_mm: h, warning_mm: w });
        }
        Ok(())
    }

    /// The thresholds the alarm machine uses.
    pub fn thresholds(&self) -> Thresholds {
        Thresholds {
            warning_mm: self.warning_threshold_mm.into(),
            alarm_mm: self.alarm_threshold_mm.into(),
            hysteresis_mm: self.hysteresis_mm.into(),
            debounce_raise: self.debounce_raise,
            debounce_clear: self.debounce_clear,
        }
    }

    /// File bytes: version, postcard payload, CRC-32 (little endian).
    pub fn encode(&self) -> Result<Vec<u8>, SettingsError> {
        let mut out = vec![SETTINGS_VERSION];
        out.extend_from_slice(&postcard::to_stdvec(self)?);
        let crc = CRC32.checksum(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }

    /// Parse file bytes; checks length, CRC, version, payload and ranges.
    pub fn decode(bytes: &[u8]) -> Result<Settings, SettingsError> {
        let len = bytes.len();
        let (body, crc_bytes) = match len.checked_sub(4) {
            Some(n) if n >= 1 => bytes.split_at(n),
            _ => return Err(SettingsError::TooShort { len }),
        };
        let mut crc4 = [0u8; 4];
        crc4.copy_from_slice(crc_bytes);
        let stored = u32::from_le_bytes(crc4);
        let computed = CRC32.checksum(body);
        if stored != computed {
            return Err(SettingsError::BadCrc { stored, computed });
        }
        if body[0] != SETTINGS_VERSION {
            return Err(SettingsError::BadVersion { found: body[0], expected: SETTINGS_VERSION });
        }
        let (s, rest): (Settings, &[u8]) = postcard::take_from_bytes(&body[1..])?;
        if !rest.is_empty() {
            return Err(SettingsError::Decode(postcard::Error::DeserializeBadEncoding));
        }
        s.validate()?;
        Ok(s)
    }

    /// Write atomically: `<path>.tmp`, fsync, rename over `path`, fsync the folder.
    pub fn save(&self, path: &Path) -> Result<(), SettingsError> {
        self.validate()?;
        let bytes = self.encode()?;
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| SettingsError::Io { path: p, source }
        };
        let mut tmp_name = path.file_name().unwrap_or_default().to_os_string();
        tmp_name.push(".tmp");
        let tmp = path.with_file_name(tmp_name);
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(&bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
        drop(f);
        fs::rename(&tmp, path).map_err(io(path))?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))?;
        Ok(())
    }

    /// Load `path`; on any problem return `defaults` with `defaulted` set and the error kept.
    pub fn load_or(path: &Path, defaults: Settings) -> Loaded {
        let result = fs::read(path)
            .map_err(|source| SettingsError::Io { path: path.to_path_buf(), source })
            .and_then(|b| Settings::decode(&b));
        match result {
            Ok(settings) => Loaded { settings, defaulted: false, error: None },
            Err(e) => Loaded { settings: defaults, defaulted: true, error: Some(e) },
        }
    }
}

/// Outcome of [`Settings::load_or`].
#[derive(Debug)]
pub struct Loaded {
    /// The settings in force.
    pub settings: Settings,
    /// True when the file was missing or unreadable and the defaults apply.
    pub defaulted: bool,
    /// Why the defaults apply (log it once at start-up).
    pub error: Option<SettingsError>,
}

/// The settings in force, shared by the Modbus server (writer) and the device loop (reader).
/// Writes are serialised, validated, persisted and only then published.
#[derive(Debug)]
pub struct SettingsStore {
    path: Option<PathBuf>,
    tx: watch::Sender<Settings>,
    defaulted: AtomicBool,
    write: Mutex<()>,
}

impl SettingsStore {
    /// Load from `path` (falling back to `defaults`) and keep persisting there.
    pub fn open(path: &Path, defaults: Settings) -> (SettingsStore, Option<SettingsError>) {
        let loaded = Settings::load_or(path, defaults);
        let store = SettingsStore {
            path: Some(path.to_path_buf()),
            tx: watch::Sender::new(loaded.settings),
            defaulted: AtomicBool::new(loaded.defaulted),
            write: Mutex::new(()),
        };
        (store, loaded.error)
    }

    /// A store that never touches a file (simulation, tests).
    pub fn in_memory(settings: Settings) -> SettingsStore {
        SettingsStore {
            path: None,
            tx: watch::Sender::new(settings),
            defaulted: AtomicBool::new(false),
            write: Mutex::new(()),
        }
    }

    /// The settings in force now.
    pub fn current(&self) -> Settings {
        *self.tx.borrow()
    }

    /// A receiver the device loop watches for new settings.
    pub fn subscribe(&self) -> watch::Receiver<Settings> {
        self.tx.subscribe()
    }

    /// True while the defaults apply because the file could not be loaded (cleared by a save).
    pub fn defaulted(&self) -> bool {
        self.defaulted.load(Ordering::Relaxed)
    }

    /// Replace the settings as a whole: validate, persist (fsync'd), then publish. On error
    /// nothing changes.
    pub async fn apply(&self, new: Settings) -> Result<(), SettingsError> {
        let _guard = self.write.lock().await;
        new.validate()?;
        if let Some(path) = self.path.clone() {
            tokio::task::spawn_blocking(move || new.save(&path))
                .await
                .map_err(|e| SettingsError::Task(e.to_string()))??;
        }
        self.defaulted.store(false, Ordering::Relaxed);
        self.tx.send_replace(new);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_roundtrips() {
        let s = Settings::default();
        assert!(s.validate().is_ok());
        let bytes = s.encode().unwrap_or_default();
        assert_eq!(Settings::decode(&bytes).ok(), Some(s));
    }

    #[test]
    fn golden_bytes() {
        // version 1 | f32 LE 6.4, 10.2, 1.0 | varint 3, 5 | f32 LE 28.1, 900.0 | varint 60 | u8 1 | CRC-32 LE.
        // An intended change of this encoding bumps SETTINGS_VERSION and this vector together.
        let golden: [u8; 29] = [
            0x01, 0xcd, 0xcc, 0xcc, 0x40, 0x33, 0x33, 0x23, 0x41, 0x00, 0x00, 0x80, 0x3f, 0x03, 0x05, 0xcd, 0xcc, 0xe0,
            0x41, 0x00, 0x00, 0x61, 0x44, 0x3c, 0x01, 0x8a, 0xc8, 0x67, 0xce,
        ];
        assert_eq!(Settings::default().encode().unwrap_or_default(), golden);
        assert_eq!(Settings::decode(&golden).ok(), Some(Settings::default()));
    }

    #[test]
    fn validation_rejects() {
        let d = Settings::default();
        let bad = [
            Settings { warning_threshold_mm: 11.0, ..d },
            Settings { alarm_threshold_mm: f32::NAN, ..d },
            Settings { hysteresis_mm: 7.0, ..d },
            Settings { debounce_raise: 0, ..d },
            Settings { unit_id: 0, ..d },
            Settings { unit_id: 248, ..d },
            Settings { ice_density_kg_per_m3: 50.0, ..d },
            Settings { measurement_interval_s: 0, ..d },
        ];
        for s in bad {
            assert!(s.validate().is_err(), "{s:?}");
        }
    }
}
