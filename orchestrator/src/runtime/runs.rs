//! Active runs: how `status`, `kill`, `restart` and `down` in another terminal find the
//! running `up`, cleanup of a run's iceoryx2 resources, and cleanup after an orchestrator
//! that died without its teardown (issue 14 item 4): its registry entry stays behind, and
//! the next `orchestrator` invocation (or `orchestrator clean`) finds the entry whose
//! orchestrator is gone — its pid dead, or reused by a process that started at another
//! time — kills what is left of that run (processes whose command line carries the run's
//! iceoryx2 prefix) and removes its `/dev/shm/<prefix>*` files, its iceoryx2 root folder
//! and the entry. A live run's entry is never touched. The run's output folder (reports,
//! logs) is the user's and stays.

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
    /// The orchestrator's start time (clock ticks since boot, `/proc/<pid>/stat` field 22),
    /// so a recycled pid is not taken for the run's orchestrator. Absent in entries written
    /// before issue 14: those count as alive while the pid is.
    #[serde(default)]
    pub pid_start_ticks: Option<u64>,
    /// The run's control service is up: client commands may talk to it. An entry is
    /// written before the run creates any iceoryx2 resource (so a crash at any point leaves
    /// an entry to clean up after) and again with this set once the control server exists
    /// (a request sent before would go unanswered).
    #[serde(default = "yes")]
    pub control_ready: bool,
}

fn yes() -> bool {
    true
}

impl ActiveRun {
    /// The run's orchestrator is still running.
    pub fn owner_alive(&self) -> bool {
        match (self.pid_start_ticks, process_start_ticks(self.pid)) {
            (_, None) => false,
            (Some(want), Some(got)) => want == got,
            (None, Some(_)) => true,
        }
    }
}

/// Start time of a live process in clock ticks since boot (`None`: no such process).
pub fn process_start_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name start with field 3 (state).
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    rest.split_whitespace().nth(19)?.parse().ok()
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

/// Every readable registry entry with its file.
fn entries() -> Vec<(PathBuf, ActiveRun)> {
    entries_in(&registry_dir())
}

fn entries_in(dir: &Path) -> Vec<(PathBuf, ActiveRun)> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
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
        out.push((p, run));
    }
    out.sort_by(|a, b| a.1.run_id.cmp(&b.1.run_id));
    out
}

/// Live registered runs whose control service is up. Entries of dead orchestrators are
/// left for [`clean_orphans`], which removes their iceoryx2 resources with them.
pub fn list() -> Vec<ActiveRun> {
    entries()
        .into_iter()
        .map(|(_, r)| r)
        .filter(|r| r.control_ready && r.owner_alive())
        .collect()
}

/// What [`clean_orphans`] removed of one run whose orchestrator is gone.
#[derive(Debug, Clone)]
pub struct Orphan {
    pub run: ActiveRun,
    /// Processes of the run still alive, killed.
    pub killed: Vec<u32>,
    /// Files and folders removed.
    pub removed: Vec<PathBuf>,
}

/// Cleans up after every registered run whose orchestrator is gone (see the module docs).
pub fn clean_orphans() -> Vec<Orphan> {
    clean_orphans_in(&registry_dir())
}

fn clean_orphans_in(registry: &Path) -> Vec<Orphan> {
    let mut out = Vec::new();
    for (entry, run) in entries_in(registry) {
        if run.owner_alive() {
            continue;
        }
        let killed = kill_run_processes(&run.prefix);
        let removed = cleanup_iceoryx_paths(&run.prefix, &run.root_path);
        remove_entry(&entry);
        tracing::info!(
            run_id = run.run_id,
            prefix = run.prefix,
            ?killed,
            removed = removed.len(),
            "cleaned up after a run whose orchestrator is gone"
        );
        out.push(Orphan {
            run,
            killed,
            removed,
        });
    }
    out
}

/// SIGKILLs every process whose command line carries `--prefix=<prefix>` (the children of
/// a run; the prefix is unique to it) and waits (bounded) until they are gone.
fn kill_run_processes(prefix: &str) -> Vec<u32> {
    let needle = format!("--prefix={prefix}");
    let pids = processes_with_arg(&needle);
    for &p in &pids {
        crate::runtime::procs::send_signal(p, libc::SIGKILL);
    }
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while std::time::Instant::now() < deadline && !processes_with_arg(&needle).is_empty() {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    pids
}

/// Live processes (not zombies, not this one) with `arg` among their arguments.
fn processes_with_arg(arg: &str) -> Vec<u32> {
    let me = std::process::id();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    rd.flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| pid != me)
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| c.split(|&b| b == 0).any(|a| a == arg.as_bytes()))
        })
        .collect()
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
    cleanup_iceoryx_paths(prefix, root_path).len()
}

/// [`cleanup_iceoryx`], returning what it removed.
pub fn cleanup_iceoryx_paths(prefix: &str, root_path: &str) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    if prefix.len() >= 6 {
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(prefix)
                    && std::fs::remove_file(e.path()).is_ok()
                {
                    removed.push(e.path());
                }
            }
        }
    }
    let root = Path::new(root_path);
    if root.starts_with("/tmp") && root.exists() && std::fs::remove_dir_all(root).is_ok() {
        removed.push(root.to_path_buf());
    }
    removed
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A pid that existed and is gone (a reaped child).
    fn dead_pid() -> u32 {
        let mut c = std::process::Command::new("/bin/true").spawn().unwrap();
        let pid = c.id();
        c.wait().unwrap();
        pid
    }

    fn entry(dir: &Path, id: &str, pid: u32, start: Option<u64>) -> (ActiveRun, PathBuf) {
        let prefix = format!("sealtest_{id}_{}_", std::process::id());
        let root = PathBuf::from(format!("/tmp/seal-iox2/unit-{id}-{}/", std::process::id()));
        std::fs::create_dir_all(root.join("nodes")).unwrap();
        let shm = PathBuf::from(format!("/dev/shm/{prefix}service"));
        std::fs::write(&shm, b"x").unwrap();
        let run = ActiveRun {
            run_id: id.into(),
            pid,
            prefix,
            root_path: root.display().to_string(),
            run_dir: dir.join(id),
            robots: 1,
            pid_start_ticks: start,
            control_ready: true,
        };
        std::fs::write(
            dir.join(format!("{id}.json")),
            serde_json::to_vec(&run).unwrap(),
        )
        .unwrap();
        (run, shm)
    }

    #[test]
    fn orphans_are_cleaned_and_live_runs_are_not() {
        let reg = tempfile::tempdir().unwrap();
        let me = std::process::id();
        let my_start = process_start_ticks(me);
        assert!(my_start.is_some());
        let (dead, dead_shm) = entry(reg.path(), "dead", dead_pid(), Some(1));
        // This pid, but started at another time: a recycled pid.
        let (reused, reused_shm) = entry(reg.path(), "reused", me, my_start.map(|t| t + 1));
        let (live, live_shm) = entry(reg.path(), "live", me, my_start);
        let (old, old_shm) = entry(reg.path(), "old", me, None);
        assert!(!dead.owner_alive() && !reused.owner_alive());
        assert!(live.owner_alive() && old.owner_alive());

        let cleaned = clean_orphans_in(reg.path());
        let mut ids: Vec<&str> = cleaned.iter().map(|o| o.run.run_id.as_str()).collect();
        ids.sort();
        assert_eq!(ids, ["dead", "reused"]);
        for o in &cleaned {
            // Its shm file and its root folder.
            assert_eq!(o.removed.len(), 2, "{:?}", o.removed);
            assert!(o.killed.is_empty());
        }
        for (r, shm) in [(&dead, &dead_shm), (&reused, &reused_shm)] {
            assert!(!shm.exists());
            assert!(!Path::new(&r.root_path).exists());
            assert!(!reg.path().join(format!("{}.json", r.run_id)).exists());
        }
        for (r, shm) in [(&live, &live_shm), (&old, &old_shm)] {
            assert!(shm.exists(), "a live run's shm was removed");
            assert!(Path::new(&r.root_path).exists());
            assert!(reg.path().join(format!("{}.json", r.run_id)).exists());
            cleanup_iceoryx(&r.prefix, &r.root_path);
        }
        assert!(clean_orphans_in(reg.path()).is_empty());
    }
}
