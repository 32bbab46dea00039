//! What the process tells the OS and reads from it: systemd notifications (`NOTIFY_SOCKET`
//! datagrams, `sd_notify(3)` protocol), the watchdog period, resident memory from `/proc`.

use std::time::Duration;

/// Sends one `sd_notify` message (`READY=1`, `WATCHDOG=1`, `STOPPING=1`, `STATUS=...`) to the
/// socket systemd named in `NOTIFY_SOCKET`. Returns false when not run by systemd or on error
/// (notification is best effort by design of the protocol).
pub fn notify(state: &str) -> bool {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::net::{SocketAddr, UnixDatagram};
        let Some(path) = std::env::var_os("NOTIFY_SOCKET") else { return false };
        let bytes = path.as_encoded_bytes();
        let addr = match bytes.first() {
            // An abstract socket: `@name`.
            Some(b'@') => {
                use std::os::linux::net::SocketAddrExt;
                SocketAddr::from_abstract_name(&bytes[1..])
            }
            Some(b'/') => SocketAddr::from_pathname(&path),
            _ => return false,
        };
        let Ok(addr) = addr else { return false };
        let Ok(sock) = UnixDatagram::unbound() else { return false };
        sock.send_to_addr(state.as_bytes(), &addr).is_ok()
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = state;
        false
    }
}

/// The watchdog timeout systemd expects pings within (`WATCHDOG_USEC`, for this process when
/// `WATCHDOG_PID` is set), or `None` without a watchdog. Ping at half of it.
pub fn watchdog_timeout() -> Option<Duration> {
    if let Some(pid) = std::env::var_os("WATCHDOG_PID") {
        if pid.to_str().and_then(|p| p.parse::<u32>().ok()) != Some(std::process::id()) {
            return None;
        }
    }
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.trim().parse().ok()?;
    (usec > 0).then(|| Duration::from_micros(usec))
}

/// Resident set size now (bytes), `VmRSS` of `/proc/self/status` (in kB there, so independent of
/// the page size, which is 16 KiB on some aarch64 kernels).
pub fn rss_bytes() -> Option<u64> {
    status_kb("VmRSS:").map(|kb| kb * 1024)
}

/// Peak resident set size (bytes), `VmHWM` of `/proc/self/status`.
pub fn peak_rss_bytes() -> Option<u64> {
    status_kb("VmHWM:").map(|kb| kb * 1024)
}

fn status_kb(key: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
