//! Logging set-up shared by every binary: `tracing` to standard error, filtered by
//! `RUST_LOG` (default `info`), in colour only when standard error is a terminal (a node's
//! log file holds plain text). The ROS 2 bridge's DDS libraries (`rustdds`, `ros2_client`)
//! log every discovery at `info`: they stay at `warn` unless `RUST_LOG` names them.

/// Installs the subscriber; call once at the top of `main`.
pub fn init() {
    let env = std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into());
    let mut filter = tracing_subscriber::EnvFilter::new(&env);
    for lib in ["rustdds", "ros2_client"] {
        if !env.contains(lib) {
            if let Ok(quiet) = format!("{lib}=warn").parse() {
                filter = filter.add_directive(quiet);
            }
        }
    }
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}
