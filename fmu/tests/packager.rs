//! The packager, `tramline-fmu`, as a user runs it: which platforms it packages and what it says
//! about those it leaves out.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh folder of this test's own under cargo's temporary folder.
fn folder(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("packager")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The cdylib cargo built beside this test's executable (`target/<profile>/deps`; the copy
/// beside the program is only there after a `cargo build`).
fn library() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap();
    [
        dir.join("libtramline_fmu.so"),
        dir.join("../libtramline_fmu.so"),
    ]
    .into_iter()
    .find(|p| p.exists())
    .expect("libtramline_fmu.so next to the test (cargo builds the cdylib with the rlib)")
}

fn package(out: &Path, env: &[(&str, &str)]) -> (String, Vec<String>) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tramline-fmu"));
    cmd.arg("--out")
        .arg(out)
        .arg("--lib")
        .arg(library())
        .env_remove("CARGO");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let done = cmd.output().expect("running tramline-fmu");
    let stderr = String::from_utf8_lossy(&done.stderr).into_owned();
    assert!(done.status.success(), "{stderr}");
    let files = String::from_utf8_lossy(&done.stdout)
        .lines()
        .map(|l| {
            Path::new(l)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    (stderr, files)
}

#[test]
fn run_outside_cargo_it_packages_this_machines_binary_and_names_the_others() {
    let dir = folder("outside");
    let (stderr, files) = package(&dir, &[]);
    assert_eq!(
        files,
        [
            "tramline_controller.fmu",
            "tramline_plant.fmu",
            "tramline_controller_fmi3.fmu",
            "tramline_plant_fmi3.fmu"
        ]
    );
    assert!(stderr.contains("binaries for x86_64-linux\n"), "{stderr}");
    for p in ["x86_64-windows", "aarch64-linux"] {
        assert!(
            stderr.contains(&format!("none for {p} (not run by cargo")),
            "{stderr}"
        );
    }
}

#[test]
fn run_by_cargo_without_the_cross_linkers_it_says_what_to_install() {
    let dir = folder("no-linkers");
    // A PATH with no C cross-linker on it (and CARGO set, as `cargo run` sets it): nothing is
    // cross-built, and each left-out platform names the Debian package that would build it.
    let empty = folder("empty-path");
    let path = empty.to_str().unwrap();
    let (stderr, files) = package(&dir, &[("CARGO", "cargo"), ("PATH", path)]);
    assert_eq!(files.len(), 4, "{stderr}");
    assert!(
        stderr.contains("none for x86_64-windows (to build it here, install ")
            && stderr.contains("apt install gcc-mingw-w64-x86-64"),
        "{stderr}"
    );
    assert!(
        stderr.contains("apt install gcc-aarch64-linux-gnu"),
        "{stderr}"
    );
    // Only this machine's binary is in the archive.
    let fmu = std::fs::File::open(dir.join("tramline_controller_fmi3.fmu")).unwrap();
    let names: Vec<String> = zip::ZipArchive::new(fmu)
        .unwrap()
        .file_names()
        .filter(|n| n.starts_with("binaries/") && !n.ends_with('/'))
        .map(str::to_owned)
        .collect();
    assert_eq!(names, ["binaries/x86_64-linux/tramline_controller.so"]);
}
