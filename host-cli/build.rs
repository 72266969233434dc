//! Records the commit this binary is built from (`TURNCOAT_COMMIT`), so that a study's run
//! markers say which code produced each result: HEAD's short hash, or `unknown` outside a git
//! checkout. (Uncommitted edits are not detected: a build script reruns only when the paths
//! it names change, and the work tree's files are not among them.)

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".to_owned());
    println!("cargo:rustc-env=TURNCOAT_COMMIT={commit}");
    // A commit or a checkout moves HEAD or the branch it names.
    for path in ["../.git/HEAD", "../.git/refs/heads", "../.git/packed-refs"] {
        println!("cargo:rerun-if-changed={path}");
    }
}
