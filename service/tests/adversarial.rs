//! The adversarial suite of issue 23 (`tests/python/test_adversarial.py`) against this build's
//! `bodyschema` binary: hostile inputs of every class, each answered with its status code while
//! health answers within 1 s and the server's peak RSS stays within the suite's budget.

use std::path::Path;
use std::process::Command;

#[test]
fn the_server_survives_the_adversarial_suite() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = repo.join(".venv-python/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make deps` (scripts/install-deps.sh) to install the Python client's packages",
        python.display()
    );
    let status = Command::new(&python)
        .arg(repo.join("tests/python/test_adversarial.py"))
        .arg("--server")
        .arg(env!("CARGO_BIN_EXE_bodyschema"))
        .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
        .status()
        .expect("the Python test starts");
    assert!(status.success(), "tests/python/test_adversarial.py failed (its report is above)");
}
