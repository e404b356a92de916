#!/usr/bin/env bash
# Tramline's one test entry point: installs what is missing on a fresh Debian machine, then runs
# every check — formatting, lints, unit, property, doc and end-to-end tests. `.ci/run` calls this.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf '\n== %s\n' "$*"; }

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
if [ ! -x "$PYENV/bin/python" ] || ! cmp -s tests/python/requirements.txt "$PYENV/requirements.txt"; then
  rm -rf "$PYENV"
  python3 -m venv "$PYENV"
  "$PYENV/bin/pip" install --quiet --disable-pip-version-check -r tests/python/requirements.txt
  cp tests/python/requirements.txt "$PYENV/requirements.txt"
fi

say "artefacts for the end-to-end suites"
# --lib too: a --bins build does not uplift the FMU's cdylib, and building it in the same
# workspace-wide command keeps the features unified (a separate `-p tramline-fmu` build would
# rebuild much of the dependency tree with other features).
cargo build --locked --workspace --bins --lib
target/debug/tramline-fmu --out target/fmu
export TRAMLINE_BIN="$PWD/target/debug/tramline"
export TRAMLINE_FMU_DIR="$PWD/target/fmu"

say "python end-to-end suites"
"$PYENV/bin/python" -m pytest -q tests/python

say "all checks passed"
