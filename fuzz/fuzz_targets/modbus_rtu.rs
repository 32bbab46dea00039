//! Modbus RTU: raw line bytes through the real serial loop (`icesight::modbus::rtu::serve_stream`:
//! framing by function code and byte count, CRC, resynchronisation, unit-id filtering, the shared
//! PDU decoder and service) on an in-memory line.
//!
//! Byte 0: bit 0 read-only; bits 4..8 the read chunk size (1..=15 bytes, 0 = everything at
//! once), so frames also arrive split. Checks: no panic; every answer is one well-formed frame
//! (≤ 256 bytes, good CRC, a unit id 1..=247, exception codes from the specification); answers
//! never outnumber the frames that could fit the input; in read-only mode nothing changes.
#![no_main]

use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use icesight::modbus::rtu::{next_frame, serve_stream, Frame, MAX_ADU_LEN};
use icesight::modbus::{ModbusService, RegisterSnapshot, ServerHandles, ServicePolicy};
use icesight::settings::{Settings, SettingsStore};
use libfuzzer_sys::fuzz_target;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::{mpsc, watch};

const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_MODBUS);

thread_local! {
    static RT: tokio::runtime::Runtime =
        tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
}

/// A serial line that delivers `input` in chunks, then end of file, and keeps every write.
struct Line<'a> {
    input: &'a [u8],
    chunk: usize,
    writes: Vec<Vec<u8>>,
}

impl AsyncRead for Line<'_> {
    fn poll_read(mut self: Pin<&mut Self>, _: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        let n = self.input.len().min(buf.remaining()).min(self.chunk);
        let (head, tail) = self.input.split_at(n);
        buf.put_slice(head);
        self.input = tail;
        Poll::Ready(Ok(()))
    }
}

impl AsyncWrite for Line<'_> {
    fn poll_write(mut self: Pin<&mut Self>, _: &mut Context<'_>, buf: &[u8]) -> Poll<std::io::Result<usize>> {
        self.writes.push(buf.to_vec());
        Poll::Ready(Ok(buf.len()))
    }
    fn poll_flush(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Poll::Ready(Ok(()))
    }
    fn poll_shutdown(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}

fn check_answer(a: &[u8]) {
    assert!((5..=MAX_ADU_LEN).contains(&a.len()), "answer length {}", a.len());
    let (body, crc) = a.split_at(a.len() - 2);
    assert_eq!(CRC16.checksum(body).to_le_bytes(), crc, "answer CRC");
    assert!((1..=247).contains(&a[0]), "answer unit id {}", a[0]);
    if a[1] & 0x80 != 0 {
        assert_eq!(a.len(), 5, "exception frame length");
        assert!(matches!(a[2], 1 | 2 | 3 | 4 | 6), "exception code {}", a[2]);
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, input)) = data.split_first() else { return };
    let read_only = mode & 1 == 1;
    let chunk = match usize::from(mode >> 4) {
        0 => usize::MAX,
        n => n,
    };
    // The pure framing step: a complete frame never claims more than is there or than 256 bytes.
    if let Frame::Complete(n) = next_frame(input) {
        assert!(n <= input.len() && n <= MAX_ADU_LEN);
    }
    let initial = Settings::default();
    let store = Arc::new(SettingsStore::in_memory(initial));
    let (_snap_tx, snap_rx) = watch::channel(RegisterSnapshot::empty());
    let (cmd_tx, mut cmd_rx) = mpsc::channel(4);
    let handles = ServerHandles { snapshot: snap_rx, settings: Arc::clone(&store), commands: cmd_tx };
    let svc = Arc::new(ModbusService::new(handles, ServicePolicy { read_only, unlock_timeout: Duration::from_secs(300) }));
    let mut line = Line { input, chunk, writes: Vec::new() };
    RT.with(|rt| {
        rt.block_on(async {
            let serve = serve_stream(&mut line, svc);
            let r = tokio::time::timeout(Duration::from_secs(5), serve).await;
            assert!(matches!(r, Ok(Ok(()))), "the line loop must end cleanly at end of input: {r:?}");
        })
    });
    // The smallest request frame is 4 bytes (unit, function code, CRC).
    assert!(line.writes.len() <= input.len() / 4, "{} answers to {} bytes", line.writes.len(), input.len());
    line.writes.iter().for_each(|a| check_answer(a));
    if read_only {
        assert_eq!(store.current(), initial, "read-only mode changed the settings");
        assert!(cmd_rx.try_recv().is_err(), "read-only mode sent a command");
    }
});
