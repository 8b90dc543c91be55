//! The Python suites against this build's `bodyschema` binary, so that `cargo test` (and
//! `make test`) runs them without a separate build of the binary:
//! - `tests/python/test_grpc.py`, the Python gRPC client's end-to-end test;
//! - `tests/python/test_adversarial.py`, the adversarial suite of issue 23: hostile inputs of
//!   every class, each answered with its status code while health answers within 1 s and the
//!   server's peak RSS stays within the suite's budget;
//! - `tests/python/test_viewer.py`, the live view: `serve --viewer` and a streamed session,
//!   opened in headless Chromium.

use std::path::Path;
use std::process::Command;
use std::sync::Mutex;

/// Runs `script` (relative to the repository) with the virtual environment's Python, one
/// suite at a time: the adversarial suite times health checks, which a second server
/// sharing the cores would slow.
fn run_python_suite(script: &str) {
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = repo.join(".venv-python/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make deps` (scripts/install-deps.sh) to install the Python client's packages",
        python.display()
    );
    let status = Command::new(&python)
        .arg(repo.join(script))
        .arg("--server")
        .arg(env!("CARGO_BIN_EXE_bodyschema"))
        .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
        .status()
        .expect("the Python test starts");
    assert!(status.success(), "{script} failed (its report is above)");
}

#[test]
fn the_python_client_test_passes_against_the_real_server() {
    run_python_suite("tests/python/test_grpc.py");
}

#[test]
fn the_server_survives_the_adversarial_suite() {
    run_python_suite("tests/python/test_adversarial.py");
}

#[test]
fn a_browser_shows_a_streamed_session_in_the_servers_viewer() {
    run_python_suite("tests/python/test_viewer.py");
}
