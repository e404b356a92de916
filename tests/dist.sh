#!/usr/bin/env bash
# Builds what Tramline ships into target/dist/ (docs/install.md, README "Packages"):
#   tramline_VERSION-1_{amd64,arm64,armhf}.deb       the robot's packages (armhf: 32-bit
#                                                      Raspberry Pi OS)
#   tramline-dbgsym_VERSION-1_{amd64,arm64,armhf}.ddeb their debug info, split off
#   tramline-<target> for each of the three           the bare binaries
#   the four FMUs (tramline_controller.fmu, tramline_plant.fmu, tramline_controller_fmi3.fmu,
#   tramline_plant_fmi3.fmu), each with binaries for x86_64 Linux, x86_64 Windows and aarch64
#   Linux, written by `cargo run --release -p tramline-fmu` (which cross-builds them)
# and, for the tests only, into target/dist-test/<target>/: the FMI 2 test master
# fmu-field-digest for each platform (and the wine shim bcryptprimitives.dll).
# On a fresh Debian machine it installs what it needs first (as root: the aarch64, armhf and
# mingw-w64 cross toolchains, qemu-user and wine64 through apt, the Rust targets through rustup,
# cargo-deb through cargo), as tests/run.sh does. tests/run.sh calls it, then tests what it
# built (tests/python/test_dist.py).
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf '\n== %s (%s)\n' "$*" "$(date +%T)"; }
CARGO_DEB_VERSION=3.8.0
ARM=aarch64-unknown-linux-gnu
ARM32=armv7-unknown-linux-gnueabihf
WIN=x86_64-pc-windows-gnu
DIST=target/dist
TEST=target/dist-test

say "dist: tools"
need=()
command -v aarch64-linux-gnu-gcc >/dev/null 2>&1 || need+=(gcc-aarch64-linux-gnu libc6-dev-arm64-cross)
command -v arm-linux-gnueabihf-gcc >/dev/null 2>&1 || need+=(gcc-arm-linux-gnueabihf libc6-dev-armhf-cross)
command -v qemu-aarch64 >/dev/null 2>&1 || need+=(qemu-user)
command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || need+=(gcc-mingw-w64-x86-64)
[ -x /usr/lib/wine/wine64 ] || need+=(wine64)
command -v dpkg-deb >/dev/null 2>&1 || need+=(dpkg)
if [ "${#need[@]}" -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && apt-get install -y -qq "${need[@]}"
  else
    echo "tests/dist.sh needs ${need[*]}: install them (Debian packages) and run this again" >&2
    exit 1
  fi
fi
for t in "$ARM" "$ARM32" "$WIN"; do
  rustup target list --installed | grep -qx "$t" || rustup target add "$t"
done
if [ "$(cargo deb --version 2>/dev/null | awk '{print $2}')" != "$CARGO_DEB_VERSION" ]; then
  cargo install cargo-deb --locked --version "$CARGO_DEB_VERSION"
fi

say "dist: the packaged robot.toml (the example, simulated until edited)"
mkdir -p "$DIST/etc"
sed 's/^sitl = false$/sitl = true/' bridge/robot.toml > "$DIST/etc/robot.toml.new"
if ! grep -qx 'sitl = true' "$DIST/etc/robot.toml.new"; then
  echo "bridge/robot.toml has no 'sitl = false' line to turn into 'sitl = true'" >&2
  exit 1
fi
mv "$DIST/etc/robot.toml.new" "$DIST/etc/robot.toml"

# cargo-deb builds the release binary (`cargo build --release`), strips it and puts the debug
# info into the -dbgsym package.
# The bare binaries beside them, stripped as in the packages.
for target in x86_64-unknown-linux-gnu "$ARM" "$ARM32"; do
  say "dist: tramline for $target (release) and its package"
  cargo deb --locked -p tramline-bridge --target "$target" --dbgsym --output "$DIST"
  case "$target" in
    "$ARM") strip=aarch64-linux-gnu-strip ;;
    "$ARM32") strip=arm-linux-gnueabihf-strip ;;
    *) strip=strip ;;
  esac
  cp "target/$target/release/tramline" "$DIST/tramline-$target"
  "$strip" "$DIST/tramline-$target"
done

say "dist: the FMUs, with every platform's binary"
# As a user would: the packager cross-builds the library for every platform whose Rust target
# and cross-linker are installed (above), and fails here if one is left out. (For the host
# target's folder, which the amd64 package already filled.)
cargo run --locked --release -p tramline-fmu --target x86_64-unknown-linux-gnu -- \
  --out "$DIST" 2>&1 | tee target/dist-fmu.log
if grep -q '^tramline-fmu: none for' target/dist-fmu.log; then
  echo "tests/dist.sh: the FMUs lack a platform (above)" >&2
  exit 1
fi
# The test master (tests/src/bin/fmu_field_digest.rs) for each platform.
cargo build --locked --release -p tramline-tests --bin fmu-field-digest \
  --target x86_64-unknown-linux-gnu --target "$ARM" --target "$WIN"
rm -rf "$TEST" && mkdir -p "$TEST/x86_64-unknown-linux-gnu" "$TEST/$ARM" "$TEST/$WIN"
cp target/x86_64-unknown-linux-gnu/release/fmu-field-digest "$TEST/x86_64-unknown-linux-gnu/"
cp "target/$ARM/release/fmu-field-digest" "$TEST/$ARM/"
cp "target/$WIN/release/fmu-field-digest.exe" "$TEST/$WIN/"
x86_64-w64-mingw32-gcc -O2 -shared -o "$TEST/$WIN/bcryptprimitives.dll" \
  tests/wine/bcryptprimitives.c -ladvapi32

say "dist: done"
ls -l "$DIST"
