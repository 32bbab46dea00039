//! What the process tells the OS and reads from it: systemd notifications (`NOTIFY_SOCKET`
//! datagrams, `sd_notify(3)` protocol), the watchdog period, resident memory from `/proc`, the
//! allocator's mmap threshold.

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

/// The allocator's threshold above which a block gets its own mapping (returned to the OS when
/// freed), pinned at 32 MiB: the most glibc's dynamic threshold grows to on a 64-bit target
/// (`DEFAULT_MMAP_THRESHOLD_MAX`), so every image buffer lives in the heap arenas from the start,
/// as it ends up doing anyway.
pub const MMAP_THRESHOLD_BYTES: i32 = 32 * 1024 * 1024;

/// Pins glibc's mmap threshold (and with it the trim threshold) so the process's resident memory
/// stays flat. Left alone, glibc raises the threshold to the size of the largest mapped block
/// freed so far; each rise moves the image buffers of that size into the heap arenas, so resident
/// memory steps up at moments that depend on thread timing: the 500-measurement soak grew by
/// 0.1–1.6 MB between measurement 100 and 500 when another process shared the CPU (stop 22's CI
/// failed on it). Pinned at 32 MiB: at most 0.53 MB in twelve such soaks (two side by side, six
/// times; eleven under 40 kB), at the speed of the default; at glibc's starting 128 KiB, −0.7…+0.2 MB and
/// about 20 % slower per measurement (every image buffer mapped and faulted in afresh). An explicit
/// `MALLOC_MMAP_THRESHOLD_` in the environment wins. Returns false where not applied.
pub fn pin_allocator() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        if std::env::var_os("MALLOC_MMAP_THRESHOLD_").is_some() {
            return false;
        }
        // SAFETY: mallopt only sets allocator parameters; it takes glibc's own lock.
        unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1 }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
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
