"""Shared fixtures: the repository's sample logs, the `omniloc` binary the command-line
comparisons run, and one map built once for the whole session (as the Rust suite shares its)."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample-logs"
REQUIRED = os.environ.get("OMNILOC_REQUIRE_TOOLS") == "1"


def need(module: str):
    """Imports `module`, or skips (fails under OMNILOC_REQUIRE_TOOLS=1) with what to install."""
    try:
        return __import__(module)
    except ImportError as e:
        message = f"{module} is not installed ({e}): pip install ./python[fleet,test]"
        if REQUIRED:
            pytest.fail(message)
        pytest.skip(message, allow_module_level=True)


def binary() -> pathlib.Path:
    given = os.environ.get("OMNILOC_BIN")
    path = pathlib.Path(given) if given else ROOT / "target" / "release" / "omniloc"
    if not path.exists():
        message = f"no omniloc binary at {path}: cargo build --release (or set OMNILOC_BIN)"
        if REQUIRED:
            pytest.fail(message)
        pytest.skip(message)
    return path


def cli(*args, check=True, env=None) -> subprocess.CompletedProcess:
    out = subprocess.run([str(binary()), *map(str, args)], capture_output=True, text=True, env=env)
    if check and out.returncode != 0:
        raise AssertionError(f"omniloc {' '.join(map(str, args))}: exit {out.returncode}\n{out.stderr}")
    return out


@pytest.fixture(scope="session")
def cli_map(tmp_path_factory) -> pathlib.Path:
    """The default map of the sample training log, built by the command line."""
    path = tmp_path_factory.mktemp("map") / "cli.omap"
    cli("map", "build", SAMPLES / "train-cloudy.mcap", "-o", path)
    return path
