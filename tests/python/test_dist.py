"""What tests/dist.sh ships (target/dist/, or TRAMLINE_DIST_DIR): the Debian packages for amd64,
arm64 and armhf and their debug-symbol packages. Each package's contents and control data as
`dpkg-deb` reads them; the arm64 and armhf programs flying a mission under `qemu-aarch64` and
`qemu-arm` (user mode, Debian's cross sysroots) from the package's own robot.toml, driven by
pymavlink over loopback;
and the amd64 package installed on this machine (as root), its unit verified by
`systemd-analyze verify`, `tramline check` from the installed program against the device
simulators on ptys, then purged."""

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import ROOT
from mavlink_helpers import Bridge, mavlink, small_mission
from pty_world import PtyWorld
from test_pty_mission import robot_toml

ARCHES = {
    # Debian architecture: (readelf's machine, the cross tools' prefix)
    "amd64": ("Advanced Micro Devices X86-64", ""),
    "arm64": ("AArch64", "aarch64-linux-gnu-"),
    "armhf": ("ARM", "arm-linux-gnueabihf-"),
}
# How each foreign architecture's programs run here: qemu in user mode with Debian's sysroot.
QEMU_FOR = {
    "arm64": ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"],
    "armhf": ["qemu-arm", "-L", "/usr/arm-linux-gnueabihf"],
}
QEMU = QEMU_FOR["arm64"]


def version():
    text = (ROOT / "Cargo.toml").read_text()
    return re.search(r'^version = "([^"]+)"', text, re.M).group(1)


@pytest.fixture(scope="module")
def dist():
    path = Path(os.environ.get("TRAMLINE_DIST_DIR", ROOT / "target" / "dist"))
    if not path.is_dir():
        pytest.fail(f"{path} not found: run tests/dist.sh (tests/run.sh does)")
    return path


def deb(dist, arch, dbgsym=False):
    name = f"tramline-dbgsym_{version()}-1_{arch}.ddeb" if dbgsym else \
        f"tramline_{version()}-1_{arch}.deb"
    path = dist / name
    assert path.is_file(), f"{name} not in {dist}: {sorted(p.name for p in dist.iterdir())}"
    return path


def run(*cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=120,
                          check=True, **kw).stdout


def contents(path):
    """{path in the package: size} of every regular file."""
    files = {}
    for line in run("dpkg-deb", "-c", path).splitlines():
        perms, _owner, size, _date, _time, name = line.split(None, 5)
        if perms.startswith("-"):
            files[name.removeprefix(".")] = int(size)
    return files


def extract(path, into):
    into.mkdir(parents=True, exist_ok=True)
    run("dpkg-deb", "-x", path, into)
    return into


@pytest.mark.parametrize("arch", sorted(ARCHES))
def test_each_package_holds_the_program_the_service_and_the_configuration(dist, arch, tmp_path):
    path = deb(dist, arch)
    assert run("dpkg-deb", "-f", path, "Package", "Version", "Architecture").splitlines() == [
        "Package: tramline", f"Version: {version()}-1", f"Architecture: {arch}"]
    depends = run("dpkg-deb", "-f", path, "Depends").strip()
    files = contents(path)
    for f in ["/usr/bin/tramline", "/usr/lib/systemd/system/tramline.service",
              "/etc/tramline/robot.toml", "/etc/default/tramline",
              "/etc/udev/rules.d/60-tramline.rules", "/usr/lib/sysusers.d/tramline.conf",
              "/usr/share/doc/tramline/install.md", "/usr/share/doc/tramline/copyright"]:
        assert f in files, (f, sorted(files))
    ctl = tmp_path / "control"
    run("dpkg-deb", "-e", path, ctl)
    assert (ctl / "conffiles").read_text().split() == [
        "/etc/tramline/robot.toml", "/etc/default/tramline", "/etc/udev/rules.d/60-tramline.rules"]
    postinst = (ctl / "postinst").read_text()
    assert "systemd-sysusers" in postinst and "deb-systemd-helper" in postinst, postinst

    root = extract(path, tmp_path / "root")
    binary = root / "usr/bin/tramline"
    machine, tools = ARCHES[arch]
    header = run("readelf", "-h", binary)
    assert re.search(rf"Machine:\s+{re.escape(machine)}", header), header
    # Stripped: no DWARF left, only the link to the debug file, whose build id names it.
    sections = run("readelf", "-S", "-W", binary)
    assert ".debug_info" not in sections and ".gnu_debuglink" in sections, sections
    build_id = re.search(r"Build ID: ([0-9a-f]+)", run("readelf", "-n", binary)).group(1)
    dbg = contents(deb(dist, arch, dbgsym=True))
    want = f"/usr/lib/debug/.build-id/{build_id[:2]}/{build_id[2:]}.debug"
    assert want in dbg and dbg[want] > files["/usr/bin/tramline"], (want, dbg)
    # Every glibc symbol version the program needs is within what Depends promises.
    needed = set(re.findall(r"GLIBC_([0-9.]+)", run(f"{tools}objdump", "-T", binary)))
    newest = max(needed, key=lambda v: tuple(map(int, v.split("."))))
    promised = re.search(r"libc6 \(>= ([0-9.]+)\)", depends).group(1)
    assert tuple(map(int, newest.split("."))) <= tuple(map(int, promised.split("."))), \
        (newest, depends)
    # The packaged robot.toml is the example with one line changed: simulated until edited.
    example = (ROOT / "bridge/robot.toml").read_text()
    packaged = (root / "etc/tramline/robot.toml").read_text()
    assert packaged == example.replace("\nsitl = false\n", "\nsitl = true\n") != example
    assert (root / "usr/lib/systemd/system/tramline.service").read_bytes() == \
        (ROOT / "bridge/packaging/tramline.service").read_bytes()
    print(f"{path.name}: {path.stat().st_size} bytes; program {files['/usr/bin/tramline']} "
          f"bytes; debug info {dbg[want]} bytes; glibc {newest}")


@pytest.mark.skipif(shutil.which("qemu-aarch64") is None or shutil.which("qemu-arm") is None,
                    reason="tests/dist.sh installs qemu-user")
@pytest.mark.parametrize("arch", sorted(QEMU_FOR))
def test_the_arm_programs_fly_a_mission_under_qemu(dist, arch, tmp_path):
    root = extract(deb(dist, arch), tmp_path / "root")
    binary = root / "usr/bin/tramline"
    qemu = QEMU_FOR[arch]
    assert run(*qemu, binary, "--version").strip() == f"tramline {version()}"
    # As the service starts it: the package's robot.toml (sitl = true), the MAVLink link the
    # test's, the state in a folder of its own.
    b = Bridge(binary, tmp_path / "state", prefix=qemu,
               extra=["--config", str(root / "etc/tramline/robot.toml"), "--no-log"]).start()
    try:
        hb = b.recv("HEARTBEAT", 10)
        assert hb is not None and hb.type == mavlink.MAV_TYPE_GROUND_ROVER
        reached = b.fly(small_mission())
        assert reached == ["Reached waypoint #1", "Reached waypoint #2", "Reached waypoint #3"], \
            reached
    finally:
        code = b.stop()
    assert code == 0, b.log.read_text()


def installed(package="tramline"):
    done = subprocess.run(["dpkg-query", "-W", "-f", "${Status}", package],
                          capture_output=True, text=True)
    return done.returncode == 0 and "installed" in done.stdout.split()


@pytest.mark.skipif(os.geteuid() != 0, reason="installing a package needs root (CI runs as root)")
def test_the_amd64_package_installs_verifies_checks_the_devices_and_purges(
        dist, tramline_bin, tmp_path):
    if installed():
        pytest.skip("a tramline package is installed on this machine already: left alone")
    world = None
    try:
        done = subprocess.run(["dpkg", "-i", str(deb(dist, "amd64"))], capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
        assert run("/usr/bin/tramline", "--version").strip() == f"tramline {version()}"
        assert "dialout" in run("id", "-nG", "tramline").split()
        # systemd-analyze checks the unit against this machine: the program, the user, the
        # directives.
        done = subprocess.run(["systemd-analyze", "verify",
                               "/usr/lib/systemd/system/tramline.service"],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stdout + done.stderr
        assert (Path("/etc/tramline/robot.toml").read_text()
                == (ROOT / "bridge/robot.toml").read_text().replace(
                    "\nsitl = false\n", "\nsitl = true\n"))
        # The first thing a robot builder runs, from the installed program, on the device
        # simulators' ptys.
        world = PtyWorld(tramline_bin, tmp_path / "links", tmp_path / "devices.log")
        toml = tmp_path / "robot.toml"
        toml.write_text(robot_toml(world.link_dir))
        done = subprocess.run(["/usr/bin/tramline", "check", "--config", str(toml)],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stdout + done.stderr
        lines = {l.split()[0]: l for l in done.stdout.splitlines() if l.strip()}
        assert "ok: GGA after" in lines["GPS"], lines
        assert "ok: $PTNTHPR after" in lines["Compass"], lines
        assert "ok: answered ?V after" in lines["RoboteQ"], lines
    finally:
        if world is not None:
            world.stop()
        purged = subprocess.run(["dpkg", "--purge", "tramline"], capture_output=True, text=True,
                                timeout=300)
    assert purged.returncode == 0, purged.stdout + purged.stderr
    assert not installed()
    assert not Path("/usr/bin/tramline").exists() and not Path("/etc/tramline").exists()


# ---- the FMUs: every platform's binary, the same run on each -------------------------------

FMUS = {  # file: (FMI version, {platform folder: extension})
    "tramline_controller.fmu": ("2", {"linux64": "so", "win64": "dll", "aarch64-linux": "so"}),
    "tramline_plant.fmu": ("2", {"linux64": "so", "win64": "dll", "aarch64-linux": "so"}),
    "tramline_controller_fmi3.fmu": (
        "3", {"x86_64-linux": "so", "x86_64-windows": "dll", "aarch64-linux": "so"}),
    "tramline_plant_fmi3.fmu": (
        "3", {"x86_64-linux": "so", "x86_64-windows": "dll", "aarch64-linux": "so"}),
}
HOST, ARM, WIN = "x86_64-unknown-linux-gnu", "aarch64-unknown-linux-gnu", "x86_64-pc-windows-gnu"
WINE = "/usr/lib/wine/wine64"


def required_functions(version):
    """The FMI functions an importer resolves: fmpy's FMU2Slave / FMU3Slave members."""
    import inspect
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave
    cls, prefix = (FMU2Slave, "fmi2") if version == "2" else (FMU3Slave, "fmi3")
    names = {n for n, _ in inspect.getmembers(cls) if n.startswith(prefix)}
    assert len(names) == (34 if version == "2" else 75)
    return names


def exports(binary, ext, platform):
    """The functions a shared library exports, as its platform's binutils read them."""
    if ext == "dll":
        out = run("x86_64-w64-mingw32-objdump", "-p", binary)
        table = out.split("[Ordinal/Name Pointer] Table", 1)[1]
        return set(re.findall(r"\]\s+(fmi[23]\w+)", table))
    nm = "aarch64-linux-gnu-nm" if platform == "aarch64-linux" else "nm"
    return {l.split()[-1] for l in run(nm, "-D", "--defined-only", binary).splitlines()
            if " T " in l}


@pytest.mark.parametrize("name", sorted(FMUS))
def test_every_fmu_carries_every_platforms_binary_with_every_function(dist, name, tmp_path):
    import zipfile
    version, platforms = FMUS[name]
    identifier = name.removesuffix(".fmu").removesuffix("_fmi3")
    with zipfile.ZipFile(dist / name) as z:
        binaries = sorted(n for n in z.namelist() if n.startswith("binaries/") and
                          not n.endswith("/"))
        assert binaries == sorted(f"binaries/{p}/{identifier}.{e}" for p, e in platforms.items())
        z.extractall(tmp_path)
    machines = {"linux64": "X86-64", "x86_64-linux": "X86-64", "aarch64-linux": "AArch64"}
    wanted = required_functions(version)
    for platform, ext in platforms.items():
        binary = tmp_path / "binaries" / platform / f"{identifier}.{ext}"
        if ext == "so":
            assert machines[platform] in run("readelf", "-h", binary), platform
        else:
            assert "x86-64" in run("x86_64-w64-mingw32-objdump", "-f", binary), platform
        missing = wanted - exports(binary, ext, platform)
        assert missing == set(), (platform, sorted(missing))


@pytest.fixture(scope="module")
def field_plan(tramline_bin, tmp_path_factory):
    """The paper's field as `tramline mission field` writes it (what `tramline sim` drives)."""
    path = tmp_path_factory.mktemp("field") / "field.plan"
    run(tramline_bin, "mission", "field", "--out", path)
    return path


def fmu_library(dist, platform, ext, into):
    """The controller FMU's binary for `platform` (one library serves both models)."""
    import zipfile
    member = f"binaries/{platform}/tramline_controller.{ext}"
    with zipfile.ZipFile(dist / "tramline_controller.fmu") as z:
        z.extract(member, into)
    return into / member


@pytest.mark.skipif(shutil.which("qemu-aarch64") is None or not Path(WINE).exists(),
                    reason="tests/dist.sh installs qemu-user and wine64")
def test_the_paper_field_gives_the_same_wheel_commands_on_every_platform(
        dist, tramline_bin, field_plan, tmp_path):
    seed = "1"
    masters = ROOT / "target" / "dist-test"
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(field_plan, work / "field.plan")
    digests = {}
    # The FMU pair, through the FMI 2 binary of each platform, by the same master built for it.
    lib = fmu_library(dist, "linux64", "so", tmp_path / "fmu")
    digests["fmu x86_64-linux"] = run(masters / HOST / "fmu-field-digest", lib, "field.plan",
                                      "--seed", seed, cwd=work).split()[0]
    lib = fmu_library(dist, "aarch64-linux", "so", tmp_path / "fmu")
    digests["fmu aarch64-linux (qemu)"] = run(*QEMU, masters / ARM / "fmu-field-digest", lib,
                                              "field.plan", "--seed", seed, cwd=work).split()[0]
    # Under wine: the DLL beside the master (and the shim wine 8.0 needs), a prefix of its own.
    lib = fmu_library(dist, "win64", "dll", tmp_path / "fmu")
    for f in [lib, masters / WIN / "fmu-field-digest.exe", masters / WIN / "bcryptprimitives.dll"]:
        shutil.copy(f, work / f.name)
    env = dict(os.environ, WINEPREFIX=str(tmp_path / "wine"), WINEDEBUG="-all")
    try:
        out = subprocess.run([WINE, "fmu-field-digest.exe", "tramline_controller.dll",
                              "field.plan", "--seed", seed], capture_output=True, text=True,
                             timeout=300, cwd=work, env=env)
    finally:
        # wine leaves its wineserver (and helpers) running for a while: stop them now.
        subprocess.run(["/usr/lib/wine/wineserver64", "-k"], env=env, timeout=60,
                       capture_output=True)
    assert out.returncode == 0, out.stdout + out.stderr
    digests["fmu x86_64-windows (wine)"] = out.stdout.split()[0]
    # `tramline sim`: this machine's debug build, and the arm64 and armhf packages' programs
    # under qemu.
    def sim(*prefix, binary):
        r = subprocess.run([*prefix, str(binary), "sim", "--seed", seed, "--json", "--out",
                            str(tmp_path / f"sim-{len(prefix)}")], capture_output=True,
                           text=True, timeout=600, check=True)
        return json.loads(r.stdout)["summary"]["command_digest"]
    digests["tramline sim x86_64-linux"] = sim(binary=tramline_bin)
    root = extract(deb(dist, "arm64"), tmp_path / "arm64")
    digests["tramline sim aarch64-linux (qemu)"] = sim(*QEMU, binary=root / "usr/bin/tramline")
    root = extract(deb(dist, "armhf"), tmp_path / "armhf")
    digests["tramline sim armv7-linux (qemu)"] = sim(*QEMU_FOR["armhf"],
                                                     binary=root / "usr/bin/tramline")
    for k, v in digests.items():
        print(f"{k:36} {v}")
    assert len(set(digests.values())) == 1, digests
    assert re.fullmatch(r"[0-9a-f]{64}", digests["tramline sim x86_64-linux"])
