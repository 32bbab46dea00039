//! The register map, defined once as data: every point's table, address, type, scale and meaning, and its renderings.
//!
//! Conventions (also printed with the table): addresses are 0-based protocol addresses; 32-bit
//! values (`u32`, `f32`) take two registers, **high word first**, and must be read in one
//! request; scaled integers hold `value / scale`; "not available" is `0xFFFF` (u16),
//! `0x7FFF` (i16), `0xFFFFFFFF` (u32) and NaN (f32). The whole input table fits one read
//! (52 registers), and every read is answered from one snapshot, so values are consistent.

use serde_json::{json, Value};

/// Which Modbus table a point lives in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Table {
    /// Input registers (FC 4), read only.
    Input,
    /// Holding registers (FC 3, 6, 16): the settings.
    Holding,
    /// Coils (FC 1, 5, 15): commands.
    Coil,
    /// Discrete inputs (FC 2): status bits.
    Discrete,
}

impl Table {
    /// Name used in the JSON and Markdown renderings.
    pub fn name(self) -> &'static str {
        match self {
            Table::Input => "input",
            Table::Holding => "holding",
            Table::Coil => "coil",
            Table::Discrete => "discrete",
        }
    }
}

/// Encoding of a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Unsigned 16 bit, not available = 0xFFFF.
    U16,
    /// Signed 16 bit, not available = 0x7FFF.
    I16,
    /// Unsigned 32 bit, high word first, not available = 0xFFFFFFFF.
    U32,
    /// IEEE-754 float, high word first, not available = NaN.
    F32,
    /// One bit (coils, discrete inputs).
    Bool,
}

impl Kind {
    /// Name used in the renderings.
    pub fn name(self) -> &'static str {
        match self {
            Kind::U16 => "u16",
            Kind::I16 => "i16",
            Kind::U32 => "u32",
            Kind::F32 => "f32",
            Kind::Bool => "bool",
        }
    }

    /// Registers (or bits) the point occupies.
    pub const fn width(self) -> u16 {
        match self {
            Kind::U32 | Kind::F32 => 2,
            _ => 1,
        }
    }
}

/// Whether SCADA may write a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    Read,
    /// Read and write.
    ReadWrite,
}

impl Access {
    /// Name used in the renderings.
    pub fn name(self) -> &'static str {
        match self {
            Access::Read => "r",
            Access::ReadWrite => "rw",
        }
    }
}

/// One point of the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Stable name (snake_case, unit suffix).
    pub name: &'static str,
    /// Table.
    pub table: Table,
    /// 0-based protocol address of the first register or bit.
    pub address: u16,
    /// Encoding.
    pub kind: Kind,
    /// Engineering value = raw × scale (1 for unscaled, floats and bits).
    pub scale: f64,
    /// Unit of the engineering value ("" when none).
    pub unit: &'static str,
    /// Access.
    pub access: Access,
    /// What it means.
    pub description: &'static str,
}

/// u16 "not available".
pub const NA_U16: u16 = 0xFFFF;
/// i16 "not available".
pub const NA_I16: i16 = 0x7FFF;
/// u32 "not available".
pub const NA_U32: u32 = 0xFFFF_FFFF;

impl Point {
    /// Write `value` (engineering units) at this point's address in `regs`; non-finite or
    /// out-of-range values become "not available". Does nothing if the slice is too short.
    pub fn encode(&self, value: f64, regs: &mut [u16]) {
        let a = usize::from(self.address);
        let Some(slot) = regs.get_mut(a..a + usize::from(self.kind.width())) else {
            return;
        };
        let raw = if self.scale > 0.0 { (value / self.scale).round() } else { f64::NAN };
        match self.kind {
            Kind::U16 | Kind::Bool => {
                slot[0] = if raw.is_finite() && (0.0..f64::from(NA_U16)).contains(&raw) { raw as u16 } else { NA_U16 };
            }
            Kind::I16 => {
                let ok = raw.is_finite() && raw >= f64::from(i16::MIN) && raw < f64::from(NA_I16);
                slot[0] = (if ok { raw as i16 } else { NA_I16 }) as u16;
            }
            Kind::U32 => {
                let v = if raw.is_finite() && (0.0..f64::from(NA_U32)).contains(&raw) { raw as u32 } else { NA_U32 };
                slot[0] = (v >> 16) as u16;
                slot[1] = v as u16;
            }
            Kind::F32 => {
                let bits = (value as f32).to_bits();
                slot[0] = (bits >> 16) as u16;
                slot[1] = bits as u16;
            }
        }
    }

    /// Read this point from `regs` in engineering units; `None` when "not available" or absent.
    pub fn decode(&self, regs: &[u16]) -> Option<f64> {
        let a = usize::from(self.address);
        let slot = regs.get(a..a + usize::from(self.kind.width()))?;
        let raw = match self.kind {
            Kind::U16 | Kind::Bool => (slot[0] != NA_U16).then_some(f64::from(slot[0]))?,
            Kind::I16 => {
                let v = slot[0] as i16;
                (v != NA_I16).then_some(f64::from(v))?
            }
            Kind::U32 => {
                let v = (u32::from(slot[0]) << 16) | u32::from(slot[1]);
                (v != NA_U32).then_some(f64::from(v))?
            }
            Kind::F32 => {
                let v = f32::from_bits((u32::from(slot[0]) << 16) | u32::from(slot[1]));
                return (!v.is_nan()).then_some(f64::from(v));
            }
        };
        Some(raw * self.scale)
    }
}

pub use super::points::*;

/// Every point of the map, in table then address order.
pub fn points() -> &'static [Point] {
    ALL_POINTS
}

/// Number of addresses (registers or bits) a table spans.
pub fn table_len(table: Table) -> u16 {
    match table {
        Table::Input => INPUT_LEN,
        Table::Holding => HOLDING_LEN,
        Table::Coil => COIL_LEN,
        Table::Discrete => DISCRETE_LEN,
    }
}

/// The point with this name, if any.
pub fn find(name: &str) -> Option<&'static Point> {
    ALL_POINTS.iter().find(|p| p.name == name)
}

/// The map as JSON: an array of `{name, table, address, type, scale, unit, access, description}`.
pub fn json_value() -> Value {
    Value::Array(
        ALL_POINTS
            .iter()
            .map(|p| {
                json!({
                    "name": p.name,
                    "table": p.table.name(),
                    "address": p.address,
                    "type": p.kind.name(),
                    "scale": p.scale,
                    "unit": p.unit,
                    "access": p.access.name(),
                    "description": p.description,
                })
            })
            .collect(),
    )
}

/// The map as pretty-printed JSON text (for `icesight registers --json`).
pub fn json() -> String {
    serde_json::to_string_pretty(&json_value()).unwrap_or_default()
}

/// The map as a Markdown table with its conventions (for the README).
pub fn markdown() -> String {
    let mut s = String::from(
        "Addresses are 0-based. 32-bit values (`u32`, `f32`) use two registers, high word first, \
         read in one request. Engineering value = raw × scale. Not available: `0xFFFF` (u16), \
         `0x7FFF` (i16), `0xFFFFFFFF` (u32), NaN (f32). Holding registers accept writes only while \
         the `settings_unlock` coil is on (else exception 01); an invalid value is refused with 03 and \
         nothing changes; a write is persisted before it is answered.\n\n\
         | name | table | address | type | scale | unit | access | description |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for p in ALL_POINTS {
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} | {} | {} |\n",
            p.name,
            p.table.name(),
            p.address,
            p.kind.name(),
            p.scale,
            p.unit,
            p.access.name(),
            p.description.replace('|', "\\|"),
        ));
    }
    s
}

/// One line per point, `table address type name`: the golden form checked in as `map.golden`.
pub fn golden_listing() -> String {
    ALL_POINTS.iter().map(|p| format!("{} {} {} {}\n", p.table.name(), p.address, p.kind.name(), p.name)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_contiguous_and_names_unique() {
        for table in [Table::Input, Table::Holding, Table::Coil, Table::Discrete] {
            let mut next = 0u16;
            for p in ALL_POINTS.iter().filter(|p| p.table == table) {
                assert_eq!(p.address, next, "{} in {}", p.name, table.name());
                assert_eq!(p.kind == Kind::Bool, matches!(table, Table::Coil | Table::Discrete), "{}", p.name);
                next += p.kind.width();
            }
            assert_eq!(next, table_len(table), "{}", table.name());
        }
        let mut names: Vec<_> = ALL_POINTS.iter().map(|p| p.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), ALL_POINTS.len());
        assert!(usize::from(INPUT_LEN) <= 125, "one read must return the whole input table");
    }

    #[test]
    fn required_names_exist() {
        for (name, table) in [
            ("diameter_mm", Table::Input),
            ("radial_thickness_mm", Table::Input),
            ("ice_load_kg_per_m", Table::Input),
            ("alarm_level", Table::Input),
            ("quality", Table::Input),
            ("measurement_count", Table::Input),
            ("last_measurement_age_s", Table::Input),
            ("heartbeat", Table::Input),
            ("warning_threshold_mm", Table::Holding),
            ("alarm_threshold_mm", Table::Holding),
        ] {
            assert_eq!(find(name).map(|p| p.table), Some(table), "{name}");
        }
    }

    #[test]
    fn layout_matches_golden() {
        // Addresses are a contract with SCADA: a change must be deliberate (update map.golden
        // and bump MAP_VERSION).
        assert_eq!(golden_listing(), include_str!("map.golden"));
    }

    #[test]
    fn encode_decode_and_not_available() {
        let mut r = [0u16; INPUT_LEN as usize];
        DIAMETER_MM.encode(31.26, &mut r);
        assert_eq!(r[6], 313);
        RADIAL_THICKNESS_MM.encode(-0.4, &mut r);
        assert_eq!(r[8] as i16, -4);
        RADIAL_THICKNESS_MM.encode(f64::NAN, &mut r);
        assert_eq!(r[8], 0x7FFF);
        DIAMETER_MM.encode(-1.0, &mut r);
        assert_eq!(r[6], 0xFFFF);
        assert_eq!(DIAMETER_MM.decode(&r), None);
        DIAMETER_MM_F32.encode(1.5, &mut r);
        assert_eq!((r[20], r[21]), (0x3FC0, 0x0000)); // high word first
        MEASUREMENT_COUNT.encode(70_000.0, &mut r);
        assert_eq!((r[16], r[17]), (1, (70_000 - 65_536) as u16));
        assert_eq!(MEASUREMENT_COUNT.decode(&r), Some(70_000.0));
        DIAMETER_MM_F32.encode(f64::NAN, &mut r);
        assert_eq!(DIAMETER_MM_F32.decode(&r), None);
    }

    #[test]
    fn renderings_list_every_point() {
        let v: serde_json::Value = serde_json::from_str(&json()).unwrap_or_default();
        let arr = v.as_array().cloned().unwrap_or_default();
        assert_eq!(arr.len(), ALL_POINTS.len());
        for key in ["name", "table", "address", "type", "scale", "unit", "access", "description"] {
            assert!(arr.iter().all(|o| o.get(key).is_some()), "{key}");
        }
        let md = markdown();
        assert!(ALL_POINTS.iter().all(|p| md.contains(&format!("| `{}` |", p.name))));
    }
}
