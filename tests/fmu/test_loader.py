"""The FMU finds its interpreter by itself: binaries/linux64/GranuCond.so is a loader without
Python symbols (fmu_src/wrapper/loader), which starts the Python recorded at build in
resources/granucond_python.txt (or the one of $GRANUCOND_PYTHON_LIB, $GRANUCOND_PYTHONHOME,
$GRANUCOND_PYTHON_SITE) in a host that has none, and fails fmi2Instantiate (NULL, an fmi2Error
message naming what is missing and the variable to set) instead of crashing. The C host that
runs the FMU in an empty environment is tests/fmu/test_exit.py's; fmpy in this process (the
host's interpreter) is every other FMU test."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from tests.support import testing  # noqa: E402


@pytest.fixture(scope="module")
def unzipped(fmu_path, tmp_path_factory):
    """The session's FMU extracted, and the C host compiled beside it."""
    d = tmp_path_factory.mktemp("fmu_loader")
    host = testing.c_host(d)
    if host is None:
        pytest.skip("no C compiler for fmu_src/c_host/host.c")
    return {"dir": d, "host": host, "unzip": Path(fmpy.extract(str(fmu_path), str(d / "u")))}


def record(unzip: Path) -> dict:
    """The key=value lines of the FMU's resources/granucond_python.txt."""
    lines = (unzip / "resources" / "granucond_python.txt").read_text().splitlines()
    return dict(ln.split("=", 1) for ln in lines if "=" in ln and not ln.startswith("#"))


def test_the_loader_has_no_python_symbol(unzipped):
    """GranuCond.so needs nothing of libpython (a host without it dlopens it); the pythonfmu
    wrapper it loads is the second library beside it."""
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm (binutils)")
    lin = unzipped["unzip"] / "binaries" / "linux64"
    undefined = subprocess.run([nm, "-D", "--undefined-only", str(lin / "GranuCond.so")],
                               capture_output=True, text=True, check=True).stdout.split()
    assert not [s for s in undefined if s.startswith(("Py", "_Py"))]
    wrapper = subprocess.run([nm, "-D", "--undefined-only", str(lin / "GranuCond_pythonfmu.so")],
                             capture_output=True, text=True, check=True).stdout.split()
    assert "_Py_NoneStruct" in wrapper  # the wrapper is the one that needs Python


def test_the_record_names_this_python(unzipped):
    """resources/granucond_python.txt: this interpreter's shared libpython, home (its standard
    library is there) and site-packages (numpy is there)."""
    import sys

    rec = record(unzipped["unzip"])
    assert Path(rec["library"]).is_file() and "libpython" in Path(rec["library"]).name
    assert rec["home"] == sys.base_prefix and rec["executable"] == sys.executable
    assert (Path(rec["home"]) / "lib" / f"python{rec['version']}" / "os.py").is_file()
    assert any((Path(p) / "numpy").is_dir() for p in rec["site"].split(":"))


def run_host(unzipped, unzip=None, **env):
    cmd, _ = testing.c_host_command(unzipped["host"], unzip or unzipped["unzip"], "", n=1)
    return subprocess.run(cmd, env=dict(testing.empty_env(), **env), capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("var, value, names", [
    ("GRANUCOND_PYTHON_LIB", "/nonexistent/libpython3.so", "/nonexistent/libpython3.so"),
    ("GRANUCOND_PYTHON_LIB", "/etc/hostname", "/etc/hostname"),  # not a shared library
    ("GRANUCOND_PYTHONHOME", "/nonexistent", "/nonexistent/lib/python"),
    ("GRANUCOND_PYTHON_SITE", "/nonexistent/site-packages", "/nonexistent/site-packages"),
])
def test_a_wrong_python_fails_instantiate_with_the_missing_path(unzipped, var, value, names):
    """An override naming what is not there: fmi2Instantiate logs an fmi2Error (status 3)
    naming the path and the variable, and returns NULL; the host exits by itself (4:
    'instantiate failed'), no signal."""
    if value == "/etc/hostname" and not Path(value).is_file():
        pytest.skip("no /etc/hostname")
    r = run_host(unzipped, **{var: value})
    assert r.returncode == 4, (r.returncode, r.stderr[-2000:])
    assert "instantiate failed" in r.stderr
    (msg,) = [ln for ln in r.stderr.splitlines() if ln.startswith("[bed status 3]")]
    assert names in msg and var in msg


def test_a_wrong_recorded_libpython_fails_instantiate(unzipped, tmp_path):
    """The record itself wrong (the FMU moved to a machine without that Python): the same NULL
    and message, which names the recorded path and GRANUCOND_PYTHON_LIB."""
    unzip = tmp_path / "moved"
    shutil.copytree(unzipped["unzip"], unzip)
    rec = unzip / "resources" / "granucond_python.txt"
    missing = str(tmp_path / "gone" / "libpython3.11.so.1.0")
    rec.write_text("".join(f"library={missing}\n" if ln.startswith("library=") else ln + "\n"
                           for ln in rec.read_text().splitlines()))
    r = run_host(unzipped, unzip=unzip)
    assert r.returncode == 4, r.stderr[-2000:]
    (msg,) = [ln for ln in r.stderr.splitlines() if ln.startswith("[bed status 3]")]
    assert missing in msg and "GRANUCOND_PYTHON_LIB" in msg and "granucond_python.txt" in msg


def test_the_fmu_zip_holds_loader_wrapper_and_record(fmu_path):
    """binaries/linux64: the loader as <model>.so and the wrapper beside it; resources: the
    record, and the note says the loader is in."""
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
        note = z.read("resources/granucond_wrapper.txt").decode()
    assert {"binaries/linux64/GranuCond.so", "binaries/linux64/GranuCond_pythonfmu.so",
            "resources/granucond_python.txt"} <= names
    assert "loader fmu_src/wrapper/loader" in note
