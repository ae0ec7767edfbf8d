"""The numba cache folder (rpi/jit_cache.py) and `adsb-bridge warm` (rpi/warmup.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rpi import jit_cache, warmup

ROOT = Path(__file__).resolve().parents[1]


def test_cache_folder_follows_the_environment(tmp_path):
    home = {"HOME": "/home/u"}
    assert jit_cache.cache_dir(home) == Path("/home/u/.cache/adsb-bridge/numba")
    assert jit_cache.cache_dir({**home, "XDG_CACHE_HOME": "/x/c"}) == Path(
        "/x/c/adsb-bridge/numba")
    # A relative XDG_CACHE_HOME is invalid by the XDG spec: ignored.
    assert jit_cache.cache_dir({**home, "XDG_CACHE_HOME": "rel"}) == Path(
        "/home/u/.cache/adsb-bridge/numba")
    # systemd's CacheDirectory= (first entry of a list) wins over the user's folder...
    svc = {**home, "XDG_CACHE_HOME": "/x/c", "CACHE_DIRECTORY": "/var/cache/adsb-bridge:/b"}
    assert jit_cache.cache_dir(svc) == Path("/var/cache/adsb-bridge/numba")
    # ...and an explicit NUMBA_CACHE_DIR wins over both.
    assert jit_cache.cache_dir({**svc, "NUMBA_CACHE_DIR": "/mine"}) == Path("/mine")


def test_configure_sets_a_writable_folder_and_honours_the_users(tmp_path):
    env = {"HOME": str(tmp_path / "h"), "CACHE_DIRECTORY": str(tmp_path / "svc")}
    assert jit_cache.configure(env) == tmp_path / "svc" / "numba"
    assert env["NUMBA_CACHE_DIR"] == str(tmp_path / "svc" / "numba")
    assert (tmp_path / "svc" / "numba").is_dir()
    mine = {"NUMBA_CACHE_DIR": str(tmp_path / "mine"), "CACHE_DIRECTORY": str(tmp_path / "s2")}
    assert jit_cache.configure(mine) == tmp_path / "mine"
    assert not (tmp_path / "s2").exists()


def test_an_unwritable_cache_folder_is_left_out(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    env = {"CACHE_DIRECTORY": str(blocker)}
    assert jit_cache.configure(env) is None
    assert "NUMBA_CACHE_DIR" not in env


KERNEL_PKG = '''
from numba import njit

@njit(cache=True)
def twice(x):
    return 2.0 * x
'''

WARM_MOD = '''
LABEL = "the doubler"
CALLS = []

def warm():
    from {pkg}.kern import twice
    CALLS.append(twice(1.5))
'''


def _make_pkg(root: Path, name: str) -> Path:
    pkg = root / name
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "kern.py").write_text(KERNEL_PKG)
    (pkg / "warm.py").write_text(WARM_MOD.format(pkg=name))
    return pkg


def test_warm_finds_each_packages_warm_module_and_shows_progress(tmp_path, monkeypatch):
    _make_pkg(tmp_path, "warmpkg_a")
    sub = _make_pkg(tmp_path / "warmpkg_b", "inner")
    (sub.parent / "__init__.py").write_text("")
    (sub / "warm.py").write_text(WARM_MOD.format(pkg="warmpkg_b.inner"))
    monkeypatch.syspath_prepend(str(tmp_path))
    found = warmup.find_warmers(("warmpkg_a", "warmpkg_b", "no_such_package"))
    assert [w.module for w in found] == ["warmpkg_a.warm", "warmpkg_b.inner.warm"]
    lines: list[str] = []
    results = warmup.warm_all(found, lines.append)
    assert lines[0] == "compiling the doubler, 1 of 2 ..."
    assert lines[2] == "compiling the doubler, 2 of 2 ..."
    assert [r.kernels for r in results] == [1, 1]
    assert all(r.compiled + r.from_cache == 1 for r in results)
    assert sys.modules["warmpkg_a.warm"].CALLS == [3.0]


def test_the_products_kernels_are_registered():
    names = [w.module for w in warmup.find_warmers()]
    assert "adsb.decode.warm" in names


def _run_kernel(pkg_root: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    code = ("from rpi import jit_cache; jit_cache.configure()\n"
            "from roker.kern import twice\n"
            "assert twice(2.0) == 4.0\n"
            "print(sum(twice.stats.cache_hits.values()), sum(twice.stats.cache_misses.values()))")
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          cwd=pkg_root, check=True)


def test_a_read_only_install_caches_in_cache_directory_only(tmp_path):
    """The hardened unit: sources read-only, CACHE_DIRECTORY writable; the second start loads
    the kernel from that cache and nothing is ever written beside the sources."""
    install = tmp_path / "opt"
    pkg = _make_pkg(install, "roker")
    for p in (pkg, *pkg.iterdir()):
        p.chmod(0o555 if p.is_dir() else 0o444)
    before = sorted(p.name for p in pkg.rglob("*"))
    cache = tmp_path / "var-cache"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(CACHE_DIRECTORY=str(cache), PYTHONPATH=f"{install}{os.pathsep}{ROOT}",
               PYTHONDONTWRITEBYTECODE="1", HOME=str(tmp_path / "home"))
    try:
        first = _run_kernel(install, env).stdout.split()
        second = _run_kernel(install, env).stdout.split()
        after = sorted(p.name for p in pkg.rglob("*"))
    finally:
        for p in (pkg, *pkg.iterdir()):
            p.chmod(0o755 if p.is_dir() else 0o644)
    assert first == ["0", "1"]  # compiled, and written to the cache
    assert second == ["1", "0"]  # loaded from it
    assert list((cache / "numba").rglob("kern.twice-*.nbi"))
    assert after == before
    assert not (tmp_path / "home").exists()


def test_warm_command_loads_the_product_kernels_from_the_cache():
    """`make test` warms the cache first, so here each kernel is loaded, not compiled."""
    env = dict(os.environ)
    subprocess.run([sys.executable, "-m", "rpi.cli", "warm"], env=env, capture_output=True,
                   check=True, cwd=ROOT)  # fill the cache when this test runs alone
    r = subprocess.run([sys.executable, "-m", "rpi.cli", "warm"], env=env, capture_output=True,
                       text=True, check=True, cwd=ROOT)
    lines = r.stderr.splitlines()
    n = len(warmup.find_warmers())
    assert lines[0] == f"compiling the demodulator, 1 of {n} ..."
    demod = next(x for x in lines if x.startswith("  the demodulator:"))
    assert " 0 specialisations compiled" in demod and " 0 loaded" not in demod
    assert lines[-1].startswith(f"warm: {n} of {n} packages in ")
    assert env["NUMBA_CACHE_DIR"] in lines[-1]
