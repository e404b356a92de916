#!/usr/bin/env bash
# Tramline's one test entry point: installs what is missing on a fresh Debian machine, then runs
# every check — formatting, lints, unit, property, doc and end-to-end tests. `.ci/run` calls this.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf '\n== %s (%s)\n' "$*" "$(date +%T)"; }

say "toolchain"
if ! command -v cargo >/dev/null 2>&1; then
  echo "cargo is not installed: install Rust (https://rustup.rs) and run this again" >&2
  exit 1
fi
if command -v rustup >/dev/null 2>&1; then
  rustup component list --installed 2>/dev/null | grep -q '^rustfmt' || rustup component add rustfmt
  rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy
fi
cargo --version
# A cold run writes about 15 GB (target/: builds for three platforms, the fuzz build, the Python
# clients); say so before the half hour it takes to run out of room.
free_kb=$(df -Pk . | awk 'NR == 2 { print $4 }')
if [ -n "$free_kb" ] && [ "$free_kb" -lt $((16 * 1024 * 1024)) ] && [ ! -d target/debug ]; then
  echo "warning: $((free_kb / 1024 / 1024)) GB free here; a first run needs about 15 GB" >&2
fi
# libclang: the `fmi` crate (the second FMU importer in fmu/tests/fmi_crate.rs) runs bindgen.
if ! compgen -G '/usr/lib/llvm-*/lib/libclang.so*' >/dev/null \
  && ! compgen -G '/usr/lib/x86_64-linux-gnu/libclang-[0-9]*.so*' >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq libclang-dev
  else
    echo "libclang is needed by the fmi crate's bindgen: install libclang-dev and run this again" >&2
    exit 1
  fi
fi

say "format"
cargo fmt --all -- --check

say "lints"
cargo clippy --workspace --all-targets --locked -- -D warnings

say "tests"
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --locked --no-fail-fast
else
  echo "(cargo-nextest not found: using cargo test)"
  cargo test --workspace --locked --no-fail-fast --lib --bins --tests
fi

say "doc tests"
cargo test --workspace --locked --doc

say "python clients (target/pyenv)"
if ! python3 -c 'import venv, ensurepip' >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq python3-venv
  else
    echo "python3 with venv is needed: install python3-venv and run this again" >&2
    exit 1
  fi
fi
PYENV=target/pyenv
# requirements-nodeps.txt: packages installed without their dependencies (MAVProxy: its map,
# video and terrain modules' opencv-python and vtk are ~850 MB that the console never loads).
REQS="$(cat tests/python/requirements.txt tests/python/requirements-nodeps.txt)"
if [ ! -x "$PYENV/bin/python" ] || [ "$REQS" != "$(cat "$PYENV/requirements.txt" 2>/dev/null)" ]; then
  rm -rf "$PYENV"
  python3 -m venv "$PYENV"
  "$PYENV/bin/pip" install --quiet --disable-pip-version-check -r tests/python/requirements.txt
  "$PYENV/bin/pip" install --quiet --disable-pip-version-check --no-deps \
    -r tests/python/requirements-nodeps.txt
  printf '%s' "$REQS" > "$PYENV/requirements.txt"
fi

say "artefacts for the end-to-end suites"
# --lib too: a --bins build does not uplift the FMU's cdylib, and building it in the same
# workspace-wide command keeps the features unified (a separate `-p tramline-fmu` build would
# rebuild much of the dependency tree with other features).
cargo build --locked --workspace --bins --lib
target/debug/tramline-fmu --out target/fmu
export TRAMLINE_BIN="$PWD/target/debug/tramline"
export TRAMLINE_FMU_DIR="$PWD/target/fmu"

say "packages (tests/dist.sh: the release builds, cross-built for arm64, into target/dist)"
./tests/dist.sh
export TRAMLINE_DIST_DIR="$PWD/target/dist"

say "python end-to-end suites"
# Passed tests' temporary folders are removed at the end (pytest keeps the last three runs' by
# default, 1.2 GB each: on a machine that runs CI often, /tmp filled up).
"$PYENV/bin/python" -m pytest -q -o tmp_path_retention_policy=failed tests/python

say "fuzzing (tests/fuzz, docs/fuzzing.md)"
# cargo-fuzz builds with nightly compiler flags (-Zsanitizer=address, sanitizer coverage);
# RUSTC_BOOTSTRAP=1 lets the stable toolchain accept them. Only the fuzz commands get it.
CARGO_FUZZ_VERSION=0.13.2
FUZZ_SECONDS="${TRAMLINE_FUZZ_SECONDS:-15}"
if [ "$(cargo fuzz --version 2>/dev/null)" != "cargo-fuzz $CARGO_FUZZ_VERSION" ]; then
  cargo install cargo-fuzz --locked --version "$CARGO_FUZZ_VERSION"
fi
# cargo fuzz has no --locked: check tests/fuzz/Cargo.lock is current before it builds.
cargo metadata --locked --format-version 1 --manifest-path tests/fuzz/Cargo.toml >/dev/null
# No sanitizer in CI: AddressSanitizer on the mavlink crate's generated code made the cold build
# take about half an hour on 2 cores; panics, aborts, hangs and leaks of memory limits are still
# caught. docs/fuzzing.md gives the longer run with AddressSanitizer.
FUZZ=(cargo fuzz run --sanitizer none --fuzz-dir tests/fuzz --target-dir target/fuzz)
RUSTC_BOOTSTRAP=1 cargo fuzz build --sanitizer none --fuzz-dir tests/fuzz --target-dir target/fuzz
mkdir -p target/fuzz-runs
for t in $(cargo fuzz list --fuzz-dir tests/fuzz); do
  # New inputs go to target/fuzz-runs/<t>/corpus; the committed seeds stay as they are.
  mkdir -p "target/fuzz-runs/$t/corpus" "target/fuzz-runs/$t/artifacts"
  log="target/fuzz-runs/$t/log"
  if ! RUSTC_BOOTSTRAP=1 "${FUZZ[@]}" "$t" "target/fuzz-runs/$t/corpus" "tests/fuzz/corpus/$t" -- \
      -max_total_time="$FUZZ_SECONDS" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
      -artifact_prefix="target/fuzz-runs/$t/artifacts/" >"$log" 2>&1; then
    tail -n 60 "$log"
    echo "fuzz target $t failed: the input is in target/fuzz-runs/$t/artifacts/ (docs/fuzzing.md: reproducing)" >&2
    exit 1
  fi
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  echo "fuzz target $t: ${runs:-?} executions in ${FUZZ_SECONDS} s, no crash"
done

say "all checks passed"
