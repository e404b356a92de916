//! `tramline-fmu`: writes the four FMUs (controller and plant, FMI 2.0 and 3.0) from the
//! shared library built beside this program and, run by cargo (`cargo run -p tramline-fmu`),
//! from the other platforms' libraries it cross-builds where their Rust target and C
//! cross-linker are installed.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use clap::Parser;
use tramline_fmu::package::Platform;

/// Packages the Tramline controller and plant as FMI 2.0 and FMI 3.0 co-simulation FMUs.
///
/// Run by cargo (`cargo run --release -p tramline-fmu`), it also cross-builds the library for
/// Windows x86_64 and Linux aarch64 where the Rust target and the C cross-linker are installed
/// (rustup target add x86_64-pc-windows-gnu aarch64-unknown-linux-gnu; the Debian packages
/// gcc-mingw-w64-x86-64, gcc-aarch64-linux-gnu), and says which platforms it left out.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// Folder for the .fmu files [default: target/fmu beside the build folder of this program]
    #[arg(long)]
    out: Option<PathBuf>,
    /// The shared library to package [default: libtramline_fmu.so beside this program]
    #[arg(long)]
    lib: Option<PathBuf>,
    /// Another platform's library as TARGET=PATH (repeatable; targets x86_64-pc-windows-gnu,
    /// aarch64-unknown-linux-gnu); with it, nothing is cross-built
    #[arg(long = "lib-for", value_name = "TARGET=PATH")]
    lib_for: Vec<String>,
    /// Package this machine's library only: cross-build nothing
    #[arg(long, conflicts_with = "lib_for")]
    native_only: bool,
    /// Also write the generated documentation page (docs/fmu.md) to this file
    #[arg(long)]
    docs: Option<PathBuf>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let exe = std::env::current_exe().context("finding this program's folder")?;
    let Some(exe_dir) = exe.parent() else {
        bail!("this program ({}) has no folder", exe.display());
    };
    let lib = args
        .lib
        .unwrap_or_else(|| exe_dir.join("libtramline_fmu.so"));
    let out = match args.out {
        Some(o) => o,
        None => match exe_dir.parent() {
            Some(target) => target.join("fmu"),
            None => PathBuf::from("target/fmu"),
        },
    };
    let mut libs = vec![(Platform::X86_64Linux, lib)];
    for spec in &args.lib_for {
        let Some((triple, path)) = spec.split_once('=') else {
            bail!("--lib-for {spec}: expected TARGET=PATH");
        };
        let Some(platform) = Platform::from_triple(triple) else {
            bail!(
                "--lib-for {spec}: unknown target {triple} (x86_64-pc-windows-gnu, \
                 aarch64-unknown-linux-gnu)"
            );
        };
        libs.push((platform, PathBuf::from(path)));
    }
    // Why each platform left out was left out.
    let mut left_out: Vec<(Platform, String)> = Vec::new();
    let cargo = std::env::var_os("CARGO");
    let cross = args.lib_for.is_empty() && !args.native_only;
    let sysroot = if cross && cargo.is_some() {
        rust_sysroot()
    } else {
        None
    };
    for platform in Platform::ALL {
        if libs.iter().any(|(p, _)| *p == platform) {
            continue;
        }
        let why = match (&cargo, cross) {
            (_, false) => "--lib-for or --native-only given".to_string(),
            (None, true) => "not run by cargo: `cargo run -p tramline-fmu` cross-builds \
                             where the targets are installed"
                .to_string(),
            (Some(cargo), true) => match missing_tools(sysroot.as_deref(), platform) {
                Some(missing) => format!("to build it here, install {missing}"),
                None => {
                    libs.push((platform, cross_build(cargo, exe_dir, platform)?));
                    continue;
                }
            },
        };
        left_out.push((platform, why));
    }
    for path in tramline_fmu::package::write_all(&libs, &out)? {
        println!("{}", path.display());
    }
    let with: Vec<&str> = libs.iter().map(|(p, _)| p.name()).collect();
    eprintln!("tramline-fmu: binaries for {}", with.join(", "));
    for (platform, why) in left_out {
        eprintln!("tramline-fmu: none for {} ({why})", platform.name());
    }
    if let Some(docs) = args.docs {
        std::fs::write(&docs, tramline_fmu::xml::docs_page())
            .with_context(|| format!("writing {}", docs.display()))?;
        println!("{}", docs.display());
    }
    Ok(())
}

/// The C cross-linker each platform's library is linked with (`.cargo/config.toml` names the
/// aarch64 one; rustc's Windows GNU target defaults to mingw-w64's).
fn linker(platform: Platform) -> Option<(&'static str, &'static str)> {
    match platform {
        Platform::X86_64Linux => None,
        Platform::X86_64Windows => Some(("x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64")),
        Platform::Aarch64Linux => Some(("aarch64-linux-gnu-gcc", "gcc-aarch64-linux-gnu")),
    }
}

/// What is missing to cross-build for `platform` on this machine (with the toolchain's
/// `sysroot`), or None when nothing is.
fn missing_tools(sysroot: Option<&Path>, platform: Platform) -> Option<String> {
    let triple = platform.triple();
    let mut missing = Vec::new();
    let installed =
        sysroot.is_some_and(|root| root.join("lib/rustlib").join(triple).join("lib").is_dir());
    if !installed {
        missing.push(format!("the Rust target (rustup target add {triple})"));
    }
    if let Some((program, package)) = linker(platform)
        && !on_path(program)
    {
        missing.push(format!("{program} (Debian: apt install {package})"));
    }
    (!missing.is_empty()).then(|| missing.join(" and "))
}

/// The sysroot of the toolchain in use (where each installed target's standard library is),
/// or None when rustc cannot be run.
fn rust_sysroot() -> Option<PathBuf> {
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| OsString::from("rustc"));
    let out = Command::new(rustc)
        .args(["--print", "sysroot"])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join(program).is_file()))
}

/// Builds the library for `platform` with the profile this program was built with, into the
/// same target folder, and returns its path.
fn cross_build(cargo: &OsString, exe_dir: &Path, platform: Platform) -> Result<PathBuf> {
    // This program is TARGET_DIR/PROFILE_DIR/tramline-fmu, or TARGET_DIR/TRIPLE/PROFILE_DIR/
    // when built with --target.
    let Some(profile) = exe_dir.file_name().and_then(|n| n.to_str()) else {
        bail!("this program's folder {} has no name", exe_dir.display());
    };
    let mut target_dir = exe_dir.parent().unwrap_or(exe_dir);
    if target_dir
        .file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| Platform::from_triple(n).is_some())
    {
        target_dir = target_dir.parent().unwrap_or(target_dir);
    }
    let profile_arg = match profile {
        "debug" => "dev",
        other => other,
    };
    let triple = platform.triple();
    eprintln!(
        "tramline-fmu: building the library for {} (cargo build --profile {profile_arg} \
         --target {triple})",
        platform.name()
    );
    let mut build = Command::new(cargo);
    build
        .args([
            "build",
            "--locked",
            "-p",
            "tramline-fmu",
            "--lib",
            "--profile",
        ])
        .arg(profile_arg)
        .args(["--target", triple, "--target-dir"])
        .arg(target_dir);
    // cargo run sets the package's folder: build that workspace, wherever the user stands.
    if let Some(dir) = std::env::var_os("CARGO_MANIFEST_DIR") {
        build
            .arg("--manifest-path")
            .arg(Path::new(&dir).join("Cargo.toml"));
    }
    let status = build
        .status()
        .with_context(|| format!("running cargo to build for {triple}"))?;
    if !status.success() {
        bail!("cargo build --target {triple} failed ({status}); --native-only skips it");
    }
    Ok(target_dir
        .join(triple)
        .join(profile)
        .join(platform.library_file()))
}
