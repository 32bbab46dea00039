//! The compact device form of a calibration: version byte, postcard body, CRC-32 (little endian).

use super::{CalibError, StereoCalib};

/// Version of the compact layout; bump when `StereoCalib` changes shape.
pub const COMPACT_VERSION: u8 = 1;
/// Largest compact file accepted (bytes): a calibration with rectification is under 700 bytes.
const MAX_LEN: usize = 4096;
const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Encodes: `[version][postcard(StereoCalib)][crc32 of the previous bytes, LE]`.
pub fn encode(c: &StereoCalib) -> Result<Vec<u8>, CalibError> {
    let mut out = vec![COMPACT_VERSION];
    let body = postcard::to_allocvec(c).map_err(|e| CalibError::Compact(e.to_string()))?;
    out.extend_from_slice(&body);
    let crc = CRC.checksum(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// Decodes and validates; any damage gives an error, never a panic.
pub fn decode(bytes: &[u8]) -> Result<StereoCalib, CalibError> {
    if bytes.len() < 6 || bytes.len() > MAX_LEN {
        return Err(CalibError::Compact(format!("length {} out of range", bytes.len())));
    }
    let (payload, crc) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if CRC.checksum(payload) != stored {
        return Err(CalibError::Compact("CRC mismatch".into()));
    }
    if payload[0] != COMPACT_VERSION {
        return Err(CalibError::Compact(format!("version {} (expected {COMPACT_VERSION})", payload[0])));
    }
    let (c, rest): (StereoCalib, &[u8]) = postcard::take_from_bytes(&payload[1..]).map_err(|e| CalibError::Compact(e.to_string()))?;
    if !rest.is_empty() {
        return Err(CalibError::Compact(format!("{} trailing bytes", rest.len())));
    }
    c.validate()?;
    Ok(c)
}
