"""camcal._alloc: the allocator's thresholds raised once, so that a calibration's temporaries are
reused instead of faulted in anew at every iteration; the user's own choice respected."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import textwrap

import pytest

from camcal import _alloc

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# Minor page faults of the third of three calibrations of the same 100 views, in a fresh
# process (the first two bring in every code path and buffer).
_CHILD = textwrap.dedent("""
    import warnings
    import camcal
    from camcal.synth import board_points, observe, random_poses
    warnings.simplefilter("ignore")
    cam = camcal.Camera("opencv5", K=[[1000.0, 0, 640.0], [0, 1000.0, 480.0], [0, 0, 1]],
                        dist=[-0.2, 0.08, 0.001, -0.0005, -0.01], image_size=(1280, 960))
    obj = board_points()
    poses = random_poses(cam, obj, 100, seed=1)
    uv = observe(cam, obj, poses, 0.3, seed=2)

    def minflt():
        with open("/proc/self/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[7])

    for _ in range(2):
        camcal.calibrate([obj] * 100, uv, (1280, 960))
    before = minflt()
    camcal.calibrate([obj] * 100, uv, (1280, 960))
    print(minflt() - before)
""")


def _faults(**env) -> int:
    base = {k: v for k, v in os.environ.items()
            if k not in _alloc._USER_TUNABLES and k != "CAMCAL_MALLOC"}
    out = subprocess.run([sys.executable, "-c", _CHILD], env={**base, **env},
                         capture_output=True, text=True, check=True, timeout=300)
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(not GLIBC, reason="the thresholds are glibc's")
def test_a_calibration_reuses_its_memory_instead_of_faulting_it_in():
    tuned = _faults()
    system = _faults(CAMCAL_MALLOC="default")
    # the premise (glibc's default thresholds give back the solver's temporaries at every
    # iteration) and the remedy, in one comparison
    assert system > 200, system
    assert tuned < system / 4, (tuned, system)


def test_the_users_choice_is_respected(monkeypatch):
    for var in (*_alloc._USER_TUNABLES, "CAMCAL_MALLOC", "GLIBC_TUNABLES"):
        monkeypatch.delenv(var, raising=False)
    assert _alloc._wanted() == GLIBC
    monkeypatch.setenv("CAMCAL_MALLOC", "default")
    assert not _alloc._wanted()
    monkeypatch.delenv("CAMCAL_MALLOC")
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    assert not _alloc._wanted()
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_")
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.trim_threshold=131072")
    assert not _alloc._wanted()
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.cpu.hwcaps=-AVX2")  # not the allocator's
    assert _alloc._wanted() == GLIBC
