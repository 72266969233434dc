//! `kill -9` of a study at seeded random moments, of the runner alone (its children must die
//! with it) and of its whole process group, each time resumed: the study completes with the
//! summary of an uninterrupted one, learned runs included, leaves no `.tmp` file and no lock, and a resume refuses
//! while another live process works in the study or one of its run folders.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use turncoat_host::study::owner::{live_owner, write_lock, Owner, RUN_LOCK, STUDY_LOCK};
use turncoat_host::study::plan::Plan;
use turncoat_host::study::spec::StudySpec;
use turncoat_host::study::summary::Summary;
use turncoat_kernel::rng::KernelRng;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_turncoat")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("study-kills-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn summary(dir: &Path) -> Summary {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A study runner in a process group of its own.
fn start(args: &[&str]) -> Child {
    use std::os::unix::process::CommandExt;
    Command::new(exe()).args(args).stdout(Stdio::null()).stderr(Stdio::null()).process_group(0).spawn().unwrap()
}

/// Every file under `dir` whose name ends with `suffix`.
fn files_ending(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            found.extend(files_ending(&path, suffix));
        } else if path.to_string_lossy().ends_with(suffix) {
            found.push(path);
        }
    }
    found
}

/// Waits until no run folder of `plan` names a live process (the children of a killed
/// runner die with it); gives up, failing, after two minutes (a child that outlives its
/// runner never ends that way).
fn wait_for_no_live_runs(dir: &Path, plan: &Plan) {
    let started = Instant::now();
    while let Some(id) = plan.runs.iter().map(|r| &r.id).find(|id| live_owner(&dir.join(id).join(RUN_LOCK)).is_some()) {
        assert!(started.elapsed() < Duration::from_secs(120), "run {id} outlived its killed runner");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_study_killed_at_random_moments_resumes_to_the_uninterrupted_summary() {
    let whole = scratch("whole");
    let out =
        Command::new(exe()).args(["study", "--preset", "tiny", "--out", whole.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out));
    let full = summary(&whole);
    let plan = Plan::of(&StudySpec::preset("tiny").unwrap()).unwrap();

    let dir = scratch("killed");
    let dir_text = dir.to_str().unwrap();
    let mut rng = KernelRng::new(31, 8);
    let mut kills = 0;
    // Each round waits for the study to write a new file (a checkpoint, a blob, a marker, a
    // summary: the kill lands near a write), then 0-400 ms more, then kills. Moments follow
    // the study's progress, not the machine's speed.
    for round in 0..12 {
        if kills == 4 {
            break;
        }
        let args: &[&str] = if round == 0 {
            &["study", "--preset", "tiny", "--out", dir_text, "--jobs", "2"]
        } else {
            &["study", "--resume", dir_text, "--jobs", "2"]
        };
        let files_before = if dir.exists() { files_ending(&dir, "").len() } else { 0 };
        let mut child = start(args);
        let started = Instant::now();
        let mut ended = false;
        while !dir.join("plan.json").is_file() || files_ending(&dir, "").len() <= files_before {
            assert!(started.elapsed() < Duration::from_secs(120), "the study wrote nothing");
            if child.try_wait().unwrap().is_some() {
                ended = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(u64::from(rng.below(400))));
        if ended || child.try_wait().unwrap().is_some() {
            break;
        }
        let pid = child.id().to_string();
        // Even kills hit the runner alone, odd ones its whole group.
        let target = if kills % 2 == 0 { pid.clone() } else { format!("-{pid}") };
        let status = Command::new("kill").args(["-KILL", "--", &target]).status().unwrap();
        assert!(status.success());
        let _ = child.wait();
        kills += 1;
        wait_for_no_live_runs(&dir, &plan);
    }
    assert!(kills >= 2, "the study ended before two kills");
    let resumed = Command::new(exe()).args(["study", "--resume", dir_text]).output().unwrap();
    assert!(resumed.status.success(), "{}", text(&resumed));
    let after = summary(&dir);
    assert!(after.failed_runs.is_empty(), "{:?}", after.failed_runs);
    assert_eq!(after.groups.len(), full.groups.len());
    for (a, b) in after.groups.iter().zip(&full.groups) {
        // Scripted and learned runs alike: a learned run resumes from a checkpoint that holds
        // its replay buffer, so it ends as the uninterrupted run did.
        assert_eq!(a, b);
    }
    assert_eq!(files_ending(&dir, ".tmp"), Vec::<PathBuf>::new(), "leftover temporary files");
    // A finished run's replay buffer is deleted with its done.json written (runner.rs).
    for study in [&whole, &dir] {
        let buffers: Vec<PathBuf> = files_ending(study, ".bin")
            .into_iter()
            .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("replay-")))
            .collect();
        assert_eq!(buffers, Vec::<PathBuf>::new(), "replay buffers left in finished runs");
    }
    assert_eq!(files_ending(&dir, "lock"), Vec::<PathBuf>::new(), "leftover locks");

    // A live process in a run folder, or running the study: a resume refuses, naming it.
    let me = Owner::of(std::process::id()).unwrap();
    let run = &plan.runs[1].id;
    write_lock(&dir.join(run).join(RUN_LOCK), me).unwrap();
    let refused = Command::new(exe()).args(["study", "--resume", dir_text]).output().unwrap();
    assert!(!refused.status.success());
    assert!(text(&refused).contains(&format!("run {run} of study")), "{}", text(&refused));
    assert!(text(&refused).contains(&format!("process {}", me.pid)), "{}", text(&refused));
    // A lock of a process that is gone is stale: taken over.
    let mut gone = Command::new("true").spawn().unwrap();
    let gone_owner = Owner { pid: gone.id(), started: me.started };
    gone.wait().unwrap();
    write_lock(&dir.join(run).join(RUN_LOCK), gone_owner).unwrap();
    let study_lock = dir.join(STUDY_LOCK);
    write_lock(&study_lock, gone_owner).unwrap();
    let taken = Command::new(exe()).args(["study", "--resume", dir_text]).output().unwrap();
    assert!(taken.status.success(), "{}", text(&taken));
    assert!(!study_lock.exists(), "the runner leaves its study lock behind");
    write_lock(&study_lock, me).unwrap();
    let refused = Command::new(exe()).args(["study", "--resume", dir_text]).output().unwrap();
    assert!(!refused.status.success());
    assert!(text(&refused).contains("is being run by process"), "{}", text(&refused));
    std::fs::remove_file(&study_lock).unwrap();
}

/// A run far longer than the test: `kill -9` of the runner alone must take it along (it ran
/// on for minutes, racing the next resume in its folder). The run's own lock names it, so
/// its death is seen without guessing a delay.
#[test]
fn a_killed_runner_takes_its_running_child_along() {
    let dir = scratch("orphan");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("long.toml");
    let long = "[study]\nname = 'long'\nrnd_steps = 50_000_000\neval_every = 1000\neval_episodes = 1\n\n\
                [[scenario]]\nmap = '6m'\ntraitors = 1\nvictim_algos = ['qmix']\nmethods = ['cuda2']\n\
                seeds = [1]\nsteps = 1000\n";
    std::fs::write(&spec, long).unwrap();
    let out = dir.join("study");
    let mut runner = start(&["study", "--spec", spec.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let plan = Plan::of(&StudySpec::parse(long).unwrap()).unwrap();
    let first = &plan.runs[0].id;
    let lock = out.join(first).join(RUN_LOCK);
    let started = Instant::now();
    let child = loop {
        if let Some(owner) = live_owner(&lock) {
            break owner;
        }
        assert!(started.elapsed() < Duration::from_secs(120), "run {first} never started");
        assert!(runner.try_wait().unwrap().is_none(), "the study ended early");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_ne!(child.pid, runner.id());
    let status = Command::new("kill").args(["-KILL", &runner.id().to_string()]).status().unwrap();
    assert!(status.success());
    let _ = runner.wait();
    wait_for_no_live_runs(&out, &plan);
    assert!(!child.is_alive());
}
