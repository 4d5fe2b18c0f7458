//! The Python that the tests reading the project's outputs from Python run
//! (shared with the recorder's tests, which include this file by path).

use std::process::Command;

/// `$PYTHON` (default `python3`) if it imports `modules` (a Python import
/// list, "zenoh, cbor2"); None, with the reason printed, if not.
pub fn python_with(modules: &str) -> Option<String> {
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let probe = Command::new(&python)
        .args(["-c", &format!("import {modules}")])
        .output();
    if probe.is_ok_and(|o| o.status.success()) {
        Some(python)
    } else {
        eprintln!("skipped: {python} cannot import {modules} (pip install -r requirements-ci.txt)");
        None
    }
}
