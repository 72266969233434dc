//! Records the commit this binary is built from (`TURNCOAT_COMMIT`), so that a study's run
//! markers say which code produced each result: HEAD's short hash, or `unknown` outside a git
//! checkout; `<hash>+edits` when the code it compiles (the host's and the kernel's sources and
//! manifests, the lock file) differs from that commit's, tracked or untracked, so a binary of
//! uncommitted code never passes for the commit it started from.

use std::process::Command;

/// What the binary compiles, relative to this crate: a change here reruns the script.
const CODE: [&str; 7] =
    ["src", "build.rs", "Cargo.toml", "../kernel/src", "../kernel/Cargo.toml", "../Cargo.toml", "../Cargo.lock"];

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".to_owned());
    let mut status = vec!["status", "--porcelain", "--"];
    status.extend(CODE);
    let edited = commit != "unknown" && git(&status).is_some_and(|changes| !changes.is_empty());
    let commit = if edited { format!("{commit}+edits") } else { commit };
    println!("cargo:rustc-env=TURNCOAT_COMMIT={commit}");
    // A commit or a checkout moves HEAD or the branch it names; an edit changes the code.
    for path in ["../.git/HEAD", "../.git/refs/heads", "../.git/packed-refs"].into_iter().chain(CODE) {
        println!("cargo:rerun-if-changed={path}");
    }
}
