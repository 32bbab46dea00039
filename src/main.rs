//! The `icesight` binary: parse, set up logging, run, report the error and exit status.

#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use clap::Parser;

fn main() {
    // Like any Unix filter, end quietly when the reader of stdout goes away
    // (`icesight measure --json | head`) instead of panicking on the write.
    #[cfg(unix)]
    // SAFETY: called first thing, before any thread exists; restoring the default disposition of
    // SIGPIPE touches no Rust state.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    icesight::device::system::pin_allocator();
    let cli = icesight::cli::Cli::parse();
    let subscriber = tracing_subscriber::fmt().with_env_filter(
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
    );
    if cli.log_json {
        subscriber.json().init();
    } else {
        subscriber.with_writer(std::io::stderr).init();
    }
    std::panic::set_hook(Box::new(|info| {
        tracing::error!("panic: {info}");
        eprintln!("icesight: internal error: {info}");
    }));
    if let Err(e) = icesight::cli::run(cli) {
        eprintln!("icesight: {e}");
        std::process::exit(e.exit_code());
    }
}
