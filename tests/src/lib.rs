//! End-to-end tests of the whole system: they start a real `beed` on loopback, drive it over
//! HTTP and check the datasets it writes on disk. The tests live in `tests/tests/`; this library
//! holds their shared helpers.

use std::path::PathBuf;

/// Path of a binary built from this workspace (`beed`, `bee-offline`) next to the test executable.
///
/// Cargo builds another package's binaries only when asked: `scripts/test.sh` runs
/// `cargo build --bins` before `cargo test`.
pub fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test-binary> -> target/<profile>/<name>
    let profile_dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile>");
    profile_dir.join(name)
}
