//! Modbus RTU transport on a serial line (RS-485): our own framing, our unit id only, silent on broadcast, restarted on errors.
//!
//! Framing is done here, not by tokio-modbus: its 0.17 RTU request decoder panics on FC 15 with a
//! quantity beyond the data bytes (it indexes `bytes[i / 8]` unchecked), stops the server on any
//! malformed PDU, and gives up after 20 undecodable bytes of line noise. Here a frame is
//! delimited by its function code (and byte count), checked by its CRC, and decoded by the same
//! [`decode_request`] as TCP, so a malformed PDU is answered with an exception; a byte that
//! starts no valid frame is skipped (resynchronisation), and a partial frame followed by
//! [`FRAME_GAP`] of silence is discarded (the specification's 3.5-character gap, generously).
//! Requests for another unit id get no answer; broadcast (unit 0) writes are executed and never
//! answered, broadcast reads ignored. The unit id is read from the settings at every request, so
//! a new `unit_id` applies at once. The line is reopened after `restart_delay_ms` on an I/O error.
//! Limitation: a frame with a function code that has no known length cannot be delimited on RTU,
//! so it is skipped rather than answered with exception 01 (TCP does answer 01).

use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio_serial::{DataBits, SerialPortBuilderExt, SerialStream, StopBits};

use super::pdu::{decode_request, encode_response, MAX_PDU_LEN};
use super::service::{is_write, ModbusService, Origin};
use super::{ModbusError, Parity, RtuConfig};

/// CRC of Modbus over serial line §2.5.1.2 (CRC-16/MODBUS, low byte sent first).
const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_MODBUS);
/// Largest RTU frame: unit id, a 253-byte PDU, CRC (§2.5.1.1).
pub const MAX_ADU_LEN: usize = 1 + MAX_PDU_LEN + 2;
/// Silence after which a partial frame is dropped. 3.5 characters are 2 ms at 19200 baud, but USB
/// serial adapters deliver in bursts up to their 16 ms latency timer; a master sends a frame in
/// one go, so 50 ms only ever cuts off noise.
pub const FRAME_GAP: Duration = Duration::from_millis(50);

/// What the front of the receive buffer holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// A frame may start here but is not complete yet.
    Incomplete,
    /// No valid frame starts at the first byte: drop it and look again.
    Skip,
    /// A complete frame with a good CRC, this many bytes long (unit id to CRC).
    Complete(usize),
}

/// PDU length of the request whose function code is `adu[1]`: `Ok(None)` until the byte count is
/// in, `Err(())` for a function code without a known length.
fn request_pdu_len(adu: &[u8]) -> Result<Option<usize>, ()> {
    let Some(&fc) = adu.get(1) else { return Ok(None) };
    Ok(match fc {
        0x01..=0x06 => Some(5),
        0x07 | 0x0B | 0x0C | 0x11 => Some(1),
        0x0F | 0x10 => adu.get(6).map(|&n| 6 + usize::from(n)),
        0x16 => Some(7),
        0x17 => adu.get(10).map(|&n| 10 + usize::from(n)),
        0x18 => Some(3),
        0x2B => Some(4),
        _ => return Err(()),
    })
}

/// Delimit the frame at the front of `buf` (pure: the fuzz target and the line loop share it).
pub fn next_frame(buf: &[u8]) -> Frame {
    match request_pdu_len(buf) {
        Err(()) => Frame::Skip,
        Ok(None) => Frame::Incomplete,
        Ok(Some(n)) if n > MAX_PDU_LEN => Frame::Skip,
        Ok(Some(n)) => {
            let total = 1 + n + 2;
            match buf.get(..total) {
                None => Frame::Incomplete,
                Some(f) if CRC16.checksum(&f[..total - 2]).to_le_bytes() == f[total - 2..] => Frame::Complete(total),
                Some(_) => Frame::Skip,
            }
        }
    }
}

/// Answer one complete frame into `out` (left empty when no answer is due: another unit id,
/// broadcast).
async fn answer(adu: &[u8], svc: &ModbusService, out: &mut Vec<u8>) {
    out.clear();
    let unit = adu[0];
    let pdu = &adu[1..adu.len() - 2];
    if unit != 0 && unit != svc.unit_id() {
        return;
    }
    let result = match decode_request(pdu) {
        Ok(req) if unit == 0 => {
            if is_write(&req) {
                let _ = svc.handle_from(Origin::Rtu, req).await;
            }
            return;
        }
        Ok(req) => svc.handle_from(Origin::Rtu, req).await,
        Err(_) if unit == 0 => return,
        Err(e) => Err(e),
    };
    out.push(unit);
    encode_response(pdu[0] & 0x7F, &result, out);
    let crc = CRC16.checksum(out);
    out.extend_from_slice(&crc.to_le_bytes());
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

/// Serve one opened line until it ends (`Ok`) or fails (returns why). Generic over the stream
/// so that the fuzz target (`fuzz/`) runs this very loop on in-memory bytes.
pub async fn serve_stream<S: AsyncRead + AsyncWrite + Unpin>(mut stream: S, svc: Arc<ModbusService>) -> Result<(), ModbusError> {
    let mut buf = [0u8; 2 * MAX_ADU_LEN];
    let mut len = 0;
    let mut out = Vec::with_capacity(MAX_ADU_LEN);
    let stopped = |source| ModbusError::RtuStopped { source };
    loop {
        loop {
            match next_frame(&buf[..len]) {
                Frame::Incomplete => break,
                Frame::Skip => {
                    buf.copy_within(1..len, 0);
                    len -= 1;
                }
                Frame::Complete(n) => {
                    answer(&buf[..n], &svc, &mut out).await;
                    if !out.is_empty() {
                        stream.write_all(&out).await.map_err(stopped)?;
                    }
                    buf.copy_within(n..len, 0);
                    len -= n;
                }
            }
        }
        // An incomplete frame is shorter than MAX_ADU_LEN, so there is always room to read.
        let read = if len == 0 {
            stream.read(&mut buf).await
        } else {
            match tokio::time::timeout(FRAME_GAP, stream.read(&mut buf[len..])).await {
                Ok(r) => r,
                Err(_) => {
                    len = 0; // silence after a partial frame: it was noise
                    continue;
                }
            }
        };
        match read {
            Ok(0) => return Ok(()),
            Ok(n) => len += n,
            Err(e) => return Err(stopped(e)),
        }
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
