"""The hardened systemd unit and what install.sh does around it (issue 16's lock-down list)."""

from __future__ import annotations

import re
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

RPI = Path(__file__).resolve().parents[1] / "rpi"
UNIT = RPI / "adsb-bridge.service"
INSTALL = RPI / "install.sh"


def _unit() -> dict[str, dict[str, list[str]]]:
    """Section -> key -> every value given (systemd keys may repeat: DeviceAllow=)."""
    out: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    section = ""
    for line in UNIT.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        out[section][key].append(value)
    return out


def test_unit_is_locked_down():
    svc = _unit()["Service"]

    def one(key: str) -> str:
        assert key in svc, key
        return svc[key][-1]

    assert one("ProtectSystem") == "strict"
    for key in ("ProtectKernelTunables", "ProtectKernelModules", "ProtectKernelLogs",
                "ProtectControlGroups", "NoNewPrivileges", "PrivateTmp", "ProtectHome"):
        assert one(key) == "true", key
    assert one("CapabilityBoundingSet") == ""
    assert set(one("RestrictAddressFamilies").split()) <= {"AF_INET", "AF_INET6", "AF_UNIX",
                                                           "AF_NETLINK"}
    assert one("DevicePolicy") == "closed"
    allowed = {v.split()[0] for v in svc["DeviceAllow"]}
    assert "char-usb_device" in allowed  # the RTL-SDR through libusb
    assert {"char-ttyAMA", "char-ttyS"} <= allowed  # /dev/serial0 is one of these
    assert all(v.split()[1] == "rw" for v in svc["DeviceAllow"])
    # numba's JIT needs writable-then-executable memory.
    assert svc.get("MemoryDenyWriteExecute", ["false"])[-1] in ("false", "no")
    assert re.fullmatch(r"\d+[KMG]", one("MemoryMax"))
    # Writable places are systemd's own folders; the kernels' cache is one of them.
    assert one("CacheDirectory") == "adsb-bridge"
    assert one("StateDirectory") == "adsb-bridge"
    assert "ReadWritePaths" not in svc


def test_unit_gives_up_after_repeated_failures():
    unit = _unit()
    # In [Unit]: systemd ignores (with a warning) StartLimit* in [Service].
    burst = int(unit["Unit"]["StartLimitBurst"][-1])
    interval_s = int(unit["Unit"]["StartLimitIntervalSec"][-1])
    restart_s = int(unit["Service"]["RestartSec"][-1])
    assert 1 < burst and interval_s > burst * restart_s  # the limit can be reached
    assert "StartLimitBurst" not in unit["Service"]


def test_systemd_analyze_scores_the_unit_at_4_or_below():
    assert shutil.which("systemd-analyze"), "systemd-analyze missing: make apt-test installs it"
    r = subprocess.run(["systemd-analyze", "security", "--offline=true", "--threshold=40",
                        str(UNIT)], capture_output=True, text=True)
    m = re.search(r"Overall exposure level for adsb-bridge.service: (\d+\.\d)", r.stdout)
    assert m, r.stdout[-500:] + r.stderr[-500:]
    assert float(m.group(1)) <= 4.0, m.group(0)
    assert r.returncode == 0


def test_install_script_steps():
    text = INSTALL.read_text()
    assert subprocess.run(["bash", "-n", str(INSTALL)]).returncode == 0
    # --enable-uart: Bluetooth off the PL011 as docs/rpi.md says.
    uart = text[text.index('if [ "$ENABLE_UART" -eq 1 ]'):]
    assert "dtoverlay=disable-bt" in uart[:uart.index("\nfi\n")]
    # No `lsmod | grep -q` (pipefail + SIGPIPE makes a loaded module look absent).
    assert not re.search(r"lsmod\s*\|\s*grep\s+-q", text)
    # --check and the warm-up run as the service user, with the service's cache folder.
    assert re.search(r'as_service "\$PREFIX/.venv/bin/adsb-bridge" run .*--check', text)
    assert re.search(r'as_service "\$PREFIX/.venv/bin/adsb-bridge" warm', text)
    assert 'runuser -u "$SERVICE_USER" -- env CACHE_DIRECTORY="$CACHE_DIR"' in text
    assert "CACHE_DIR=/var/cache/adsb-bridge" in text
    # The warm-up comes after the venv is installed and before the unit is enabled.
    assert text.index("pip install --quiet \"$PREFIX\"") < text.index(" warm\n") \
        < text.index("systemctl enable")


def test_install_copy_leaves_caches_out(tmp_path):
    """The script's own tar line, run on a tree with caches in it."""
    line = next(ln for ln in INSTALL.read_text().split("tar -C \"$SRC\"")[1:2])
    tar_args = "tar -C \"$SRC\"" + line.split("| tar")[0]
    src, dst = tmp_path / "src", tmp_path / "dst"
    for rel in ("adsb/decode/demod.py", "adsb/decode/__pycache__/demod.cpython-311.pyc",
                "adsb/decode/__pycache__/demod._x-1.py311.nbi", "adsb/stray.nbc",
                ".pytest_cache/v/x", ".ruff_cache/x", ".venv/bin/python", "demo-out/report.json",
                "adsb_bridge.egg-info/PKG-INFO", "rpi/install.sh", ".hypothesis/x"):
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        (src / rel).write_text("x")
    dst.mkdir()
    subprocess.run(["bash", "-c", tar_args.replace("\\\n", " ") + f' | tar -C "{dst}" -xf -'],
                   env={"SRC": str(src), "PATH": "/usr/bin:/bin"}, check=True)
    got = sorted(str(p.relative_to(dst)) for p in dst.rglob("*") if p.is_file())
    assert got == ["adsb/decode/demod.py", "rpi/install.sh"]
