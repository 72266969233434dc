//! Who works in a study folder: the runner and its children hold lock files, and a child
//! dies with its runner.
//!
//! - **Children die with the runner** (Linux): each run's process asks the kernel for
//!   `SIGKILL` when its parent dies (`prctl(PR_SET_PDEATHSIG)`, set between `fork` and
//!   `exec`, as the Ray executor's tasks do), so a `kill -9` of `turncoat study` leaves no
//!   training behind to race a resume. Every file a run writes is atomic, so the kill loses
//!   at most its last checkpoint interval.
//! - **Locks.** `study.lock` in the study folder holds the runner's process id (and start
//!   time, so a reused id is not taken for it), `lock` in a run folder its child's. A
//!   runner refuses a folder whose lock names a live process, naming the run; a lock of a
//!   process that is gone (killed, say) is stale and taken over.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};

/// The study folder's lock.
pub const STUDY_LOCK: &str = "study.lock";
/// A run folder's lock.
pub const RUN_LOCK: &str = "lock";

/// A process as a lock names it: its id and (Linux) its start time in clock ticks since
/// boot, which a later process reusing the id does not share.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Owner {
    pub pid: u32,
    pub started: u64,
}

impl Owner {
    /// The process `pid` as it runs now (None when there is none).
    pub fn of(pid: u32) -> Option<Self> {
        process_start(pid).map(|started| Self { pid, started })
    }

    /// Whether this very process still runs (not a zombie, not another one with its id).
    pub fn is_alive(&self) -> bool {
        process_start(self.pid) == Some(self.started)
    }

    fn to_text(self) -> String {
        format!("{} {}\n", self.pid, self.started)
    }

    fn parse(text: &str) -> Option<Self> {
        let mut words = text.split_whitespace();
        let pid = words.next()?.parse().ok()?;
        let started = words.next()?.parse().ok()?;
        Some(Self { pid, started })
    }
}

/// The start time of live process `pid` (0 where the system does not say), None when no
/// such process runs or it is a zombie.
#[cfg(target_os = "linux")]
fn process_start(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // `pid (comm) state ... starttime`: comm may hold spaces and parentheses, so fields are
    // counted from the last ')'. State is field 3, starttime field 22.
    let fields: Vec<&str> = stat[stat.rfind(')')? + 1..].split_whitespace().collect();
    if matches!(fields.first(), Some(&"Z") | Some(&"X")) {
        return None;
    }
    fields.get(19)?.parse().ok()
}

#[cfg(not(unix))]
fn process_start(_pid: u32) -> Option<u64> {
    None
}

#[cfg(all(unix, not(target_os = "linux")))]
fn process_start(pid: u32) -> Option<u64> {
    let pid = libc::pid_t::try_from(pid).ok()?;
    // SAFETY: signal 0 checks that the process exists and sends nothing.
    (unsafe { libc::kill(pid, 0) } == 0).then_some(0)
}

/// The owner a lock file names, if it is still alive.
pub fn live_owner(lock: &Path) -> Option<Owner> {
    let text = std::fs::read_to_string(lock).ok()?;
    Owner::parse(&text).filter(Owner::is_alive)
}

/// Writes `owner` into `lock` (replacing a stale lock). One short write, not through a
/// `.tmp` sibling: the run that owns the folder removes leftover `.tmp` files as it starts.
/// A torn lock reads as no owner, so at worst it is taken for stale.
pub fn write_lock(lock: &Path, owner: Owner) -> Result<()> {
    std::fs::write(lock, owner.to_text()).with_context(|| format!("cannot write {}", lock.display()))
}

/// The study folder's lock, held by this process until dropped.
pub struct StudyLock {
    path: PathBuf,
}

impl StudyLock {
    /// Takes `dir/study.lock` for this process; refuses while another live process holds it.
    pub fn take(dir: &Path) -> Result<Self> {
        let path = dir.join(STUDY_LOCK);
        let me = Owner::of(std::process::id()).context("cannot read this process's own start time")?;
        loop {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut file) => {
                    file.write_all(me.to_text().as_bytes())
                        .and_then(|()| file.sync_all())
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    if let Some(owner) = live_owner(&path) {
                        bail!(
                            "study {} is being run by process {} (its {STUDY_LOCK}); wait for it or stop it first",
                            dir.display(),
                            owner.pid
                        );
                    }
                    // Stale: its runner is gone. Remove it and try again (a runner racing
                    // this one may take it first; the loop then sees it live).
                    match std::fs::remove_file(&path) {
                        Ok(()) => {}
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                        Err(e) => return Err(e).with_context(|| format!("cannot remove stale {}", path.display())),
                    }
                }
                Err(e) => return Err(e).with_context(|| format!("cannot create {}", path.display())),
            }
        }
    }
}

impl Drop for StudyLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Refuses when a run folder of `dir` is still worked in by a live process, naming the run.
pub fn check_no_live_runs<'a>(dir: &Path, run_ids: impl IntoIterator<Item = &'a str>) -> Result<()> {
    for id in run_ids {
        if let Some(owner) = live_owner(&dir.join(id).join(RUN_LOCK)) {
            bail!(
                "run {id} of study {} is still being worked on by process {} (its {RUN_LOCK}); \
                 stop it before resuming",
                dir.display(),
                owner.pid
            );
        }
    }
    Ok(())
}

/// Makes `command`'s process die with this one (Linux; elsewhere nothing changes).
pub fn die_with_parent(command: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        let parent = std::process::id();
        // SAFETY: between fork and exec only async-signal-safe calls run: prctl, getppid,
        // _exit. No allocation, no lock.
        unsafe {
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The parent may have died before the request was made: then nothing will
                // signal this child, so it ends itself.
                if libc::getppid() as u32 != parent {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = command;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_is_alive_and_a_changed_start_time_is_not() {
        let me = Owner::of(std::process::id()).unwrap();
        assert!(me.is_alive());
        assert!(!Owner { started: me.started + 1, ..me }.is_alive());
        assert_eq!(Owner::parse(&me.to_text()), Some(me));
        assert_eq!(Owner::parse("garbage"), None);
    }
}
