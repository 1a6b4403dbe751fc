//! Logging set-up shared by every binary: `tracing` to standard error, filtered by
//! `RUST_LOG` (default `info`), in colour only when standard error is a terminal (a node's
//! log file holds plain text).

/// Installs the subscriber; call once at the top of `main`.
pub fn init() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}
