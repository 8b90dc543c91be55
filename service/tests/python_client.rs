//! The Python gRPC client's end-to-end test (`tests/python/test_grpc.py`) against this
//! build's `bodyschema` binary, so that `cargo test` (and `make test`) runs it without a
//! separate build of the binary.

use std::path::Path;
use std::process::Command;

#[test]
fn the_python_client_test_passes_against_the_real_server() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = repo.join(".venv-python/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make deps` (scripts/install-deps.sh) to install the Python client's packages",
        python.display()
    );
    let status = Command::new(&python)
        .arg(repo.join("tests/python/test_grpc.py"))
        .arg("--server")
        .arg(env!("CARGO_BIN_EXE_bodyschema"))
        .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
        .status()
        .expect("the Python test starts");
    assert!(status.success(), "tests/python/test_grpc.py failed (its report is above)");
}
