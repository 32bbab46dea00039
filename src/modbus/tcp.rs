//! Modbus TCP transport: a hand-written MBAP front end with connection limit, allow-list, idle and frame timeouts, length cap.
//!
//! Why not `tokio_modbus::server::tcp`: its decoder buffers up to the 64 KiB an MBAP length
//! announces, closes the connection on any PDU it cannot parse, and has no idle timeout or
//! connection limit. Here the 7-byte MBAP header is read exactly, the length is capped before a
//! single PDU byte is read (into a fixed 253-byte buffer), and a malformed PDU is answered with
//! an exception. Only a broken MBAP header (protocol id ≠ 0, length outside 2..=cap) or a
//! timeout closes the connection, since the stream cannot be resynchronised after it.
//! Every unit id is answered on TCP and echoed back: the IP address selects the device, and the
//! unit id only matters behind a gateway, which this is not.

use std::io;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio::task::JoinSet;
use tokio::time::timeout;

use super::pdu::{decode_request, encode_response, MAX_PDU_LEN};
use super::service::{ModbusService, Origin};
use super::TcpConfig;

/// Accept connections forever (until the task is aborted).
pub(crate) async fn serve(listener: TcpListener, svc: Arc<ModbusService>, cfg: TcpConfig) {
    let permits = Arc::new(Semaphore::new(cfg.max_connections));
    // Connection tasks live in this set, so aborting the accept task aborts them all.
    let mut conns = JoinSet::new();
    loop {
        while conns.try_join_next().is_some() {}
        let (stream, peer) = match listener.accept().await {
            Ok(x) => x,
            Err(e) => {
                // EMFILE and friends: back off instead of spinning, keep serving.
                tracing::warn!(error = %e, "modbus tcp accept failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        if !cfg.allow.is_empty() && !cfg.allow.contains(&peer.ip().to_canonical()) {
            tracing::warn!(%peer, "modbus tcp connection refused: not in allow list");
            continue;
        }
        let Ok(permit) = Arc::clone(&permits).try_acquire_owned() else {
            tracing::warn!(%peer, max = cfg.max_connections, "modbus tcp connection refused: limit reached");
            continue;
        };
        let svc = Arc::clone(&svc);
        let cfg = cfg.clone();
        conns.spawn(async move {
            let _permit = permit;
            let _ = stream.set_nodelay(true);
            match connection(stream, peer, &svc, &cfg).await {
                Ok(()) => tracing::debug!(%peer, "modbus tcp connection closed"),
                Err(e) => tracing::debug!(%peer, error = %e, "modbus tcp connection dropped"),
            }
        });
    }
}

fn bad(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, msg)
}

/// Serve one connection: one request at a time, in order (pipelined requests are answered in
/// sequence, none is lost). Generic over the stream so that the fuzz target (`fuzz/`) runs this
/// very loop on in-memory bytes; `peer` is logged and named in the audit lines.
pub async fn connection<S: AsyncRead + AsyncWrite + Unpin>(
    mut s: S,
    peer: SocketAddr,
    svc: &ModbusService,
    cfg: &TcpConfig,
) -> io::Result<()> {
    let idle = Duration::from_secs_f64(cfg.idle_timeout_s);
    let frame = Duration::from_millis(cfg.frame_timeout_ms);
    let cap = usize::from(cfg.max_mbap_length).min(MAX_PDU_LEN + 1);
    let mut hdr = [0u8; 7];
    let mut pdu = [0u8; MAX_PDU_LEN];
    let mut out: Vec<u8> = Vec::with_capacity(7 + MAX_PDU_LEN);
    loop {
        match timeout(idle, s.read(&mut hdr[..1])).await {
            Err(_) => {
                tracing::debug!(%peer, "modbus tcp idle timeout");
                return Ok(());
            }
            Ok(Ok(0)) => return Ok(()),
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Err(e),
        }
        let n = timeout(frame, async {
            s.read_exact(&mut hdr[1..]).await?;
            let proto = u16::from_be_bytes([hdr[2], hdr[3]]);
            let len = usize::from(u16::from_be_bytes([hdr[4], hdr[5]]));
            if proto != 0 {
                return Err(bad(format!("protocol id {proto}")));
            }
            if len < 2 || len > cap {
                return Err(bad(format!("MBAP length {len} outside 2..={cap}")));
            }
            s.read_exact(&mut pdu[..len - 1]).await?;
            Ok(len - 1)
        })
        .await
        .map_err(|_| io::Error::new(io::ErrorKind::TimedOut, "incomplete frame"))??;
        let req = &pdu[..n];
        let result = match decode_request(req) {
            Ok(r) => svc.handle_from(Origin::Tcp(peer), r).await,
            Err(e) => Err(e),
        };
        out.clear();
        out.extend_from_slice(&hdr[..4]); // transaction id, protocol id
        out.extend_from_slice(&[0, 0, hdr[6]]); // length (below), unit id echoed
        encode_response(req[0] & 0x7F, &result, &mut out);
        let len = (out.len() - 6) as u16;
        out[4..6].copy_from_slice(&len.to_be_bytes());
        timeout(frame, s.write_all(&out)).await.map_err(|_| io::Error::new(io::ErrorKind::TimedOut, "write"))??;
    }
}
