//! Modbus TCP: raw bytes as a client would send them, through the real connection loop
//! (`icesight::modbus::serve_tcp_connection`: MBAP header, length cap, PDU decoding, the shared
//! service, response encoding) on an in-memory stream.
//!
//! Byte 0 picks the policy (bit 0: read-only). Checks: no panic; every response is a well-formed
//! MBAP frame (protocol 0, length = bytes that follow, PDU ≤ 253 bytes, exception codes from the
//! specification); responses never outnumber requests; in read-only mode nothing changes
//! (settings, commands).
#![no_main]

use std::net::{Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

use icesight::modbus::{serve_tcp_connection, ModbusConfig, ModbusService, RegisterSnapshot, ServerHandles, ServicePolicy};
use icesight::settings::{Settings, SettingsStore};
use libfuzzer_sys::fuzz_target;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{mpsc, watch};

thread_local! {
    static RT: tokio::runtime::Runtime =
        tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
}

fn check_responses(out: &[u8], max_frames: usize) {
    let mut rest = out;
    let mut n = 0;
    while !rest.is_empty() {
        assert!(rest.len() >= 9, "truncated response frame {rest:02x?}");
        assert_eq!(&rest[2..4], &[0, 0], "protocol id");
        let len = usize::from(u16::from_be_bytes([rest[4], rest[5]]));
        assert!((3..=254).contains(&len), "MBAP length {len}");
        assert!(rest.len() >= 6 + len, "MBAP length {len} beyond the bytes sent");
        let pdu = &rest[7..6 + len];
        if pdu[0] & 0x80 != 0 {
            assert_eq!(pdu.len(), 2, "exception PDU length");
            assert!(matches!(pdu[1], 1 | 2 | 3 | 4 | 6), "exception code {}", pdu[1]);
        }
        rest = &rest[6 + len..];
        n += 1;
    }
    assert!(n <= max_frames, "{n} responses to at most {max_frames} requests");
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, input)) = data.split_first() else { return };
    let read_only = mode & 1 == 1;
    let initial = Settings::default();
    let store = Arc::new(SettingsStore::in_memory(initial));
    let (_snap_tx, snap_rx) = watch::channel(RegisterSnapshot::empty());
    let (cmd_tx, mut cmd_rx) = mpsc::channel(4);
    let handles = ServerHandles { snapshot: snap_rx, settings: Arc::clone(&store), commands: cmd_tx };
    let svc = ModbusService::new(handles, ServicePolicy { read_only, unlock_timeout: Duration::from_secs(300) });
    let cfg = ModbusConfig::default().tcp;
    let peer = SocketAddr::from((Ipv4Addr::LOCALHOST, 50200));
    let out = RT.with(|rt| {
        rt.block_on(async {
            let (client, server) = tokio::io::duplex(1024);
            let (mut rd, mut wr) = tokio::io::split(client);
            let mut out = Vec::new();
            let serve = async {
                let _ = serve_tcp_connection(server, peer, &svc, &cfg).await;
            };
            let send = async {
                let _ = wr.write_all(input).await;
                let _ = wr.shutdown().await;
            };
            let recv = async {
                let _ = rd.read_to_end(&mut out).await;
            };
            let all = async { tokio::join!(serve, send, recv) };
            tokio::time::timeout(Duration::from_secs(5), all).await.expect("connection loop hangs on in-memory input");
            out
        })
    });
    // A request is at least 8 bytes (7 header + function code).
    check_responses(&out, input.len() / 8);
    if read_only {
        assert_eq!(store.current(), initial, "read-only mode changed the settings");
        assert!(cmd_rx.try_recv().is_err(), "read-only mode sent a command");
    }
});
