"""Shared fixtures for the Python end-to-end suites.

tests/run.sh builds the artefacts first and passes their paths in the environment:
TRAMLINE_BIN (the `tramline` program) and TRAMLINE_FMU_DIR (the folder with the four .fmu files).
"""

import os
import socket
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def tramline_bin() -> Path:
    path = Path(os.environ.get("TRAMLINE_BIN", ROOT / "target" / "debug" / "tramline"))
    if not path.exists():
        pytest.fail(f"tramline binary not found at {path}: build it (tests/run.sh does)")
    return path


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    path = Path(os.environ.get("TRAMLINE_FMU_DIR", ROOT / "target" / "fmu"))
    if not path.is_dir():
        pytest.fail(f"FMU folder not found at {path}: run the packager (tests/run.sh does)")
    return path


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A loopback port that is free right now (UDP by default, TCP with SOCK_STREAM)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
