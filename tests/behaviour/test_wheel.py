"""The distributions `python -m build` makes (an sdist, and the wheel built from that sdist) hold
what an installed package needs to build the FMU: fmu_src's modules, the slave script, the patched
pythonfmu wrapper and loader sources with the FMI headers and licences, the C host example, the
package data, and GranuCond's LICENSE (the FMU's documentation/licenses copies it). .ci/wheel
installs the wheel into a new venv and builds the FMU from it; this test only lists the members."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# what the FMU build reads from fmu_src (build.py: SLAVE, WRAPPER sources, licence, loader, headers)
FMU_INPUT_SUFFIXES = {".py", ".md", ".c", ".cpp", ".hpp", ".h"}
CACHES = ("__pycache__", ".pyc", ".nbi", ".nbc")
# the source tree a build needs; the copy keeps the checkout free of build/ and *.egg-info
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "granucond_fmu", "fmu_src")


def _tree_files(folder: str) -> set[str]:
    """Paths (relative to the repository, '/'-separated) of the files under folder, caches left
    out."""
    return {p.relative_to(ROOT).as_posix() for p in (ROOT / folder).rglob("*")
            if p.is_file() and not any(c in p.as_posix() for c in CACHES)}


def fmu_inputs() -> set[str]:
    """fmu_src's files that the FMU build or its tests read: modules, the slave, the C/C++
    sources and headers, READMEs, pythonfmu's and pythonfmu3's licences."""
    return {f for f in _tree_files("fmu_src")
            if Path(f).suffix in FMU_INPUT_SUFFIXES
            or Path(f).name in ("LICENSE.PythonFMU", "LICENSE.pythonfmu3")}


@pytest.fixture(scope="module")
def dists(tmp_path_factory):
    """(wheel members, sdist members without their top folder) of `python -m build` run on a
    copy of the source tree."""
    pytest.importorskip("build", reason="python -m build needs PyPI's `build` (pip install build)")
    tmp = tmp_path_factory.mktemp("dist")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc", "*.egg-info")
    for name in SOURCES:
        p = ROOT / name
        (shutil.copytree(p, src / name, ignore=ignore) if p.is_dir()
         else shutil.copy2(p, src / name))
    out = subprocess.run([sys.executable, "-m", "build", "--outdir", str(tmp / "dist"), str(src)],
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    (wheel,) = (tmp / "dist").glob("*.whl")
    (sdist,) = (tmp / "dist").glob("*.tar.gz")
    with zipfile.ZipFile(wheel) as z:
        wheel_names = set(z.namelist())
    with tarfile.open(sdist) as t:
        sdist_names = {n.split("/", 1)[1] for n in t.getnames() if "/" in n}
    return wheel_names, sdist_names


def test_the_fmu_inputs_are_the_files_build_py_reads():
    """The list checked below covers what fmu_src/build.py locates (a renamed input fails here
    rather than in an installed package)."""
    from fmu_src import build

    named = {build.SLAVE, build.WRAPPER / "LICENSE.PythonFMU",
             build.WRAPPER / "loader" / "granucond_loader.c",
             *build.WRAPPER.glob("fmi/*.h"), *build.WRAPPER.glob("pythonfmu/*.?pp")}
    from fmu_src import build3

    named |= {build3.WRAPPER3 / "LICENSE.pythonfmu3", *build3.WRAPPER3.glob("*/*.?pp"),
              *build3.WRAPPER3.glob("fmi/*.h")}
    names = {p.resolve().relative_to(ROOT).as_posix() for p in named}
    assert len(names) >= 12 and names <= fmu_inputs()
    assert {"fmu_src/__init__.py", "fmu_src/modeldescription.py", "fmu_src/documentation.py",
            "fmu_src/cross_check.py", "fmu_src/c_host/host.c"} <= fmu_inputs()


@pytest.mark.slow  # two isolated builds (setuptools installed into each): 15-60 s
def test_wheel_and_sdist_hold_the_fmu_build_inputs_and_the_package_data(dists):
    wheel, sdist = dists
    package = {f for f in _tree_files("granucond_fmu")
               if f.endswith(".py") or f.startswith("granucond_fmu/data/")}
    assert "granucond_fmu/data/default_scene.toml" in package
    for name, members in (("wheel", wheel), ("sdist", sdist)):
        missing = sorted((fmu_inputs() | package) - members)
        assert not missing, f"the {name} lacks {missing}"
    # GranuCond's LICENSE: in the wheel's dist-info (build.py's granucond_licence reads it there)
    assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE")
               for n in wheel), sorted(n for n in wheel if ".dist-info/" in n)
    assert {"LICENSE", "pyproject.toml", "README.md"} <= sdist
    entry = [n for n in wheel if n.endswith(".dist-info/entry_points.txt")]
    assert len(entry) == 1


def test_fmu_build_without_fmu_src_is_one_error_line(tmp_path):
    """An install without fmu_src (a package of another layout) makes `granucond fmu build` say
    so in one line, exit status 2, no traceback."""
    code = ("import sys\n"
            "class NoFmuSrc:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] == 'fmu_src':\n"
            "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
            "sys.meta_path.insert(0, NoFmuSrc())\n"
            "from granucond_fmu.cli import main\n"
            "sys.exit(main(['fmu', 'build', '-o', 'x.fmu']))\n")
    env = {k: v for k, v in os.environ.items() if k != "GRANUCOND_DEBUG"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    (line,) = p.stderr.splitlines()
    assert line.startswith("granucond: error: the FMU sources (package fmu_src) are not installed")
    assert not (tmp_path / "x.fmu").exists()
