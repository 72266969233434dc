//! Compiles the C clients in `tests/c_client/` (`traitor_episode.c`, `vector_episodes.c`)
//! against the committed header and the built `libturncoat`, with `-std=c11 -Wall -Wextra -Wpedantic -Werror` (and AddressSanitizer
//! plus UBSan when the compiler and the machine support them), runs each on weight blobs
//! written here, and checks that it exits 0.

mod ffi_support;

use std::path::{Path, PathBuf};
use std::process::Command;

use turncoat_kernel::Scenario;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// The profile directory this test binary was built into (`target/debug` or
/// `target/release`, or their equivalents under `CARGO_TARGET_DIR`): the binary lives in
/// `<profile>/deps/`.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    exe.parent().and_then(Path::parent).expect("test binary lies in <profile>/deps").to_path_buf()
}

/// Builds the library with the same profile as this test and returns the directory that
/// holds `libturncoat.so`.
fn build_library() -> PathBuf {
    let profile = profile_dir();
    let target_dir = profile.parent().expect("profile dir has a parent");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(cargo);
    build.args(["build", "-p", "turncoat-ffi", "--lib", "--target-dir"]).arg(target_dir);
    match profile.file_name().and_then(|n| n.to_str()) {
        Some("debug") => {}
        Some("release") => {
            build.arg("--release");
        }
        Some(other) => {
            build.args(["--profile", other]);
        }
        None => panic!("cannot tell the profile of {}", profile.display()),
    }
    let status = build.current_dir(repo_root()).status().expect("cargo runs");
    assert!(status.success(), "cargo build -p turncoat-ffi failed");
    let library = profile.join("libturncoat.so");
    assert!(library.exists(), "{} was not built", library.display());
    profile
}

fn compiler() -> String {
    std::env::var("CC").unwrap_or_else(|_| "cc".into())
}

/// Whether a trivial program builds and runs with `flags` (sanitizers need runtime support
/// that a container may lack).
/// The files are named after `tag`, as the tests run in parallel.
fn probe(flags: &[&str], work: &Path, tag: &str) -> bool {
    let source = work.join(format!("probe-{tag}.c"));
    let binary = work.join(format!("probe-{tag}"));
    std::fs::write(&source, "#include <stdlib.h>\nint main(void) { void *p = malloc(8); free(p); return 0; }\n")
        .unwrap();
    let built = Command::new(compiler()).args(flags).arg(&source).arg("-o").arg(&binary).status();
    built.is_ok_and(|s| s.success()) && Command::new(&binary).status().is_ok_and(|s| s.success())
}

/// Compiles `tests/c_client/<name>.c`, runs it on the test blobs (6m victims, 2 traitors)
/// and checks that it exits 0 and prints `<name>: ok`.
fn compile_and_run(name: &str) {
    let work = profile_dir().join("c_client");
    std::fs::create_dir_all(&work).unwrap();
    let library_dir = build_library();

    let scenario = Scenario::from_map("6m", 2).unwrap();
    let (target, predictor) = ffi_support::rnd_blobs(scenario.victims());
    let blobs = [
        ("victim.blob", ffi_support::victim_blob(&scenario)),
        ("rnd_target.blob", target),
        ("rnd_predictor.blob", predictor),
    ];
    for (blob, bytes) in &blobs {
        std::fs::write(work.join(format!("{name}-{blob}")), bytes).unwrap();
    }

    let sanitizers = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all"];
    let use_sanitizers = probe(&sanitizers, &work, name);
    eprintln!("sanitizers: {}", if use_sanitizers { "address,undefined" } else { "unavailable" });

    let root = repo_root();
    let binary = work.join(name);
    let mut cc = Command::new(compiler());
    cc.args(["-std=c11", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-g"]).arg("-I").arg(root.join("ffi/include"));
    if use_sanitizers {
        cc.args(sanitizers);
    }
    cc.arg(root.join(format!("tests/c_client/{name}.c")))
        .arg("-o")
        .arg(&binary)
        .arg("-L")
        .arg(&library_dir)
        .arg(format!("-Wl,-rpath,{}", library_dir.display()))
        .arg("-lturncoat");
    let compiled = cc.output().expect("the C compiler runs");
    assert!(compiled.status.success(), "C client failed to compile:\n{}", String::from_utf8_lossy(&compiled.stderr));

    let run = Command::new(&binary)
        .args(blobs.iter().map(|(blob, _)| work.join(format!("{name}-{blob}"))))
        .env("UBSAN_OPTIONS", "print_stacktrace=1")
        .output()
        .expect("the C client runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    eprintln!("{stdout}{stderr}");
    assert!(run.status.success(), "C client failed ({}):\n{stdout}\n{stderr}", run.status);
    assert!(stdout.contains(&format!("{name}: ok")), "{stdout}");
}

#[test]
fn c_client_runs_a_traitor_episode() {
    compile_and_run("traitor_episode");
}

/// The vector environments from C: every output equals single environments' on two
/// threads, and refusals change nothing.
#[test]
fn c_client_runs_vector_episodes() {
    compile_and_run("vector_episodes");
}
