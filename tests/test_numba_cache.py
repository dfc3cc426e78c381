"""numba's cache is keyed to the package version and its sources: an edited callee in another file
is recompiled, unchanged sources load from the cache, and a NUMBA_CACHE_DIR the user set wins."""

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import granucond_fmu
from granucond_fmu import numba_cache

CALLEE = "import numba as nb\n\n\n@nb.njit(cache=True)\ndef f(x):\n    return x + {k}\n"
CALLER = ("import numba as nb\n\nfrom granucond_fmu.cache_probe_callee import f\n\n\n"
          "@nb.njit(cache=True)\ndef g(x):\n    return 2 * f(x)\n")
RUN = ("import granucond_fmu, numba; from granucond_fmu.cache_probe_caller import g; "
       "print(g(1), g.stats.cache_hits.get(g.signatures[0], 0) if g.signatures else 0, "
       "repr(numba.config.CACHE_DIR), sep='|')")


def _copy(tmp_path: Path) -> Path:
    """A copy of the package's .py files with a kernel g (one file) calling a kernel f (another)."""
    root = tmp_path / "src"
    shutil.copytree(numba_cache.PACKAGE, root / "granucond_fmu",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "data"))
    (root / "granucond_fmu" / "cache_probe_callee.py").write_text(CALLEE.format(k=1))
    (root / "granucond_fmu" / "cache_probe_caller.py").write_text(CALLER)
    return root


def _fresh_process(root: Path, cache: Path) -> tuple[int, int, str]:
    """g(1), the cache hits of its signature, and numba's cache folder, in a new interpreter."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(root), GRANUCOND_NUMBA_CACHE=str(cache))
    out = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True,
                         timeout=300, cwd=root)
    assert out.returncode == 0, out.stderr
    value, hits, where = out.stdout.strip().split("|")
    return int(value), int(hits), ast.literal_eval(where)


def test_an_edited_callee_in_another_file_is_recompiled_in_a_fresh_process(tmp_path):
    """With numba's default cache the second edit-and-run printed the stale 4: the caller's index
    checks only its own file's timestamp and size, not f's."""
    root, cache = _copy(tmp_path), tmp_path / "cache"
    v1, hits1, dir1 = _fresh_process(root, cache)
    v2, hits2, dir2 = _fresh_process(root, cache)
    assert (v1, v2) == (4, 4) and (hits1, hits2) == (0, 1)  # compiled, then loaded
    (root / "granucond_fmu" / "cache_probe_callee.py").write_text(CALLEE.format(k=2))
    v3, hits3, dir3 = _fresh_process(root, cache)
    assert v3 == 6 and hits3 == 0  # 2 (1 + 2), compiled anew
    assert dir1 == dir2 != dir3  # a folder per source hash
    assert Path(dir1).parent == cache and Path(dir1).name.startswith(granucond_fmu.__version__ + "-")


def test_the_folder_is_keyed_by_version_and_source_hash(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANUCOND_NUMBA_CACHE", str(tmp_path))
    d = numba_cache.keyed_dir("9.9")
    assert d.parent == tmp_path and d.name.startswith("9.9-") and len(d.name) == 4 + 16
    assert d == numba_cache.keyed_dir("9.9") != numba_cache.keyed_dir("9.10")
    assert "numba=" in numba_cache.compiler_versions()
    assert granucond_fmu.NUMBA_CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR")  # set at import


def test_a_numba_cache_dir_the_user_set_wins(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.delenv(numba_cache.MARKER, raising=False)
    assert numba_cache.user_choice() == str(tmp_path / "mine")
    # a value configure() set in a parent process is not the user's: a child keys its own sources
    monkeypatch.setenv(numba_cache.MARKER, str(tmp_path / "mine"))
    assert numba_cache.user_choice() is None
