//! Process logging set-up shared by the three binaries.
//!
//! Every process writes JSON lines to its own file in the run's `logs/` folder (DESIGN §8)
//! and warnings and errors, human-readable, to stderr. iceoryx2's own log target is kept at
//! warnings.

use std::path::{Path, PathBuf};

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{fmt, EnvFilter, Layer};

/// Why logging could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LogInitError {
    #[error("{path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("tracing was already set up in this process: {0}")]
    AlreadySet(#[from] tracing_subscriber::util::TryInitError),
}

/// Initialises tracing. `log_file`: JSON-lines destination (appended to, so a restarted
/// agent keeps its predecessor's lines). `SEAL_LOG` overrides the file filter (default
/// `info`).
pub fn init(log_file: Option<&Path>) -> Result<(), LogInitError> {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    let file_filter = || {
        EnvFilter::try_from_env("SEAL_LOG")
            .unwrap_or_else(|_| EnvFilter::new("info,iceoryx2_bb_loggers::tracing=warn"))
    };
    let stderr_layer = fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_filter(EnvFilter::new("warn,iceoryx2_bb_loggers::tracing=error"));
    let registry = tracing_subscriber::registry().with(stderr_layer);
    match log_file {
        Some(path) => {
            let open = || -> std::io::Result<std::fs::File> {
                if let Some(dir) = path.parent() {
                    std::fs::create_dir_all(dir)?;
                }
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(path)
            };
            let file = open().map_err(|source| LogInitError::Open {
                path: path.to_path_buf(),
                source,
            })?;
            let json = fmt::layer()
                .json()
                .with_writer(std::sync::Mutex::new(file))
                .with_filter(file_filter());
            registry.with(json).try_init()?;
        }
        None => registry.try_init()?,
    }
    Ok(())
}
