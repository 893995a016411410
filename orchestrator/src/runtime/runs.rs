//! Active runs: how `status`, `kill`, `restart` and `down` in another terminal find the
//! running `up`, and cleanup of a run's iceoryx2 resources.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// Registry entry of a running `up`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ActiveRun {
    pub run_id: String,
    pub pid: u32,
    pub prefix: String,
    pub root_path: String,
    pub run_dir: PathBuf,
    pub robots: usize,
}

/// Folder of the registry (`SEAL_STATE_DIR`, default `/tmp/seal-swarm/active`).
pub fn registry_dir() -> PathBuf {
    std::env::var_os("SEAL_STATE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/seal-swarm/active"))
}

fn entry_path(run_id: &str) -> PathBuf {
    registry_dir().join(format!("{run_id}.json"))
}

pub fn register(run: &ActiveRun) -> Result<()> {
    let dir = registry_dir();
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let tmp = dir.join(format!(".{}.tmp", run.run_id));
    std::fs::write(&tmp, serde_json::to_vec_pretty(run)?)?;
    std::fs::rename(&tmp, entry_path(&run.run_id))?;
    Ok(())
}

/// Removes the run's registry entry.
pub fn unregister(run_id: &str) {
    remove_entry(&entry_path(run_id));
}

/// Removes a registry entry; one already gone is fine, any other failure is logged (a
/// stale entry is removed by the next [`list`] anyway).
fn remove_entry(path: &Path) {
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => tracing::warn!("cannot remove the registry entry {}: {e}", path.display()),
    }
}

fn pid_alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Live registered runs (entries of dead orchestrators are removed on the way).
pub fn list() -> Vec<ActiveRun> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(registry_dir()) else {
        return out;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.extension().and_then(|s| s.to_str()) != Some("json") {
            continue;
        }
        let Ok(bytes) = std::fs::read(&p) else {
            continue;
        };
        let Ok(run) = serde_json::from_slice::<ActiveRun>(&bytes) else {
            continue;
        };
        if pid_alive(run.pid) {
            out.push(run);
        } else {
            remove_entry(&p);
        }
    }
    out.sort_by(|a, b| a.run_id.cmp(&b.run_id));
    out
}

/// The run a client command talks to: `--run ID` (or run folder), else the only live run.
pub fn resolve(selector: Option<&str>) -> Result<ActiveRun> {
    let runs = list();
    match selector {
        Some(sel) => runs
            .into_iter()
            .find(|r| r.run_id == sel || r.run_dir == Path::new(sel))
            .with_context(|| format!("no running `orchestrator up` with run id or folder {sel}")),
        None => match runs.as_slice() {
            [] => bail!(
                "no `orchestrator up` is running (registry: {})",
                registry_dir().display()
            ),
            [only] => Ok(only.clone()),
            _ => bail!(
                "several runs are active ({}); choose one with --run ID",
                runs.iter()
                    .map(|r| r.run_id.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        },
    }
}

/// Removes the run's shared memory (`/dev/shm/<prefix>*`) and its iceoryx2 root folder —
/// never anything of another prefix. Returns how many entries were removed.
pub fn cleanup_iceoryx(prefix: &str, root_path: &str) -> usize {
    let mut removed = 0;
    if prefix.len() >= 6 {
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(prefix)
                    && std::fs::remove_file(e.path()).is_ok()
                {
                    removed += 1;
                }
            }
        }
    }
    let root = Path::new(root_path);
    if root.starts_with("/tmp") && root.exists() && std::fs::remove_dir_all(root).is_ok() {
        removed += 1;
    }
    removed
}
