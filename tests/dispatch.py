"""CPU-dispatch settings of the determinism tests, and the known-sensitive results that show a setting took effect.

A setting that is misspelt or not supported is ignored without a word (glibc's older `-AVX2_Usable` names,
a numpy feature it does not know), and a test run under it would compare a run with itself. So every child
process run under a setting first prints `show_setting()`: the SHA-256 of fixed vectors through functions
whose bits depend on the kernel picked (np.exp float64 on AVX-512, np.exp float32 and np.tanh on AVX2/FMA3,
math.sin through glibc's FMA variants); `assert_took_effect` fails the test when they equal the default's.

    child under NPY_DISABLE_CPU_FEATURES / GLIBC_TUNABLES: show_setting() -> digests ; then the real work
    test: assert_took_effect(name, digests)  (the default's digests come from a child with no setting)
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ENV_KEYS = ("NPY_DISABLE_CPU_FEATURES", "GLIBC_TUNABLES")
NO_AVX512 = "AVX512_ICL AVX512_SPR X86_V4"
NO_AVX2_NO_AVX512 = "X86_V3 " + NO_AVX512     # numpy 2.4 groups AVX2 and FMA3 in X86_V3
LIBM_NO_FMA = "glibc.cpu.hwcaps=-AVX2,-FMA"    # glibc 2.36 spelling; `-AVX2_Usable` changes nothing here

# What each known-sensitive result needs from the CPU to change when its kernel is turned off (None: glibc's
# FMA variants, present on every x86-64 CPU these tests run on).
NEEDS = {"np.exp float64": "X86_V4", "np.exp float32": "X86_V3", "np.tanh float64": "X86_V3", "math.sin": None}

# name -> (environment, the results it changes where the CPU has what they need, the numpy feature it turns off)
SETTINGS = {
    "numpy without AVX-512": ({"NPY_DISABLE_CPU_FEATURES": NO_AVX512}, ("np.exp float64",), "X86_V4"),
    "numpy without AVX2/FMA3 and AVX-512": ({"NPY_DISABLE_CPU_FEATURES": NO_AVX2_NO_AVX512},
                                            ("np.exp float64", "np.exp float32", "np.tanh float64"), "X86_V3"),
    "libm without FMA/AVX2": ({"GLIBC_TUNABLES": LIBM_NO_FMA}, ("math.sin",), None),
    "all of them": ({"NPY_DISABLE_CPU_FEATURES": NO_AVX2_NO_AVX512, "GLIBC_TUNABLES": LIBM_NO_FMA},
                    ("np.exp float64", "np.exp float32", "np.tanh float64", "math.sin"), "X86_V3"),
}


def show_setting() -> dict:
    """In the child: {"digests": {result: sha256 prefix}, "features": {numpy feature: on}} of this process."""
    import numpy as np
    from numpy._core._multiarray_umath import __cpu_features__

    def digest(values) -> str:
        return hashlib.sha256(np.ascontiguousarray(values).tobytes()).hexdigest()[:16]

    x = np.linspace(-80.0, 80.0, 200_001)
    angles = np.linspace(-5e3, 5e3, 200_001)
    with np.errstate(all="ignore"):
        digests = {"np.exp float64": digest(np.exp(x)), "np.exp float32": digest(np.exp(x.astype(np.float32))),
                   "np.tanh float64": digest(np.tanh(x)),
                   "math.sin": digest(np.array([math.sin(a) for a in angles.tolist()]))}
    features = {k: bool(v) for k, v in __cpu_features__.items() if k in ("X86_V3", "X86_V4")}
    return {"digests": digests, "features": features}


def child_env(extra: dict) -> dict:
    """This process's environment without any dispatch setting, plus `extra`."""
    env = {k: v for k, v in os.environ.items() if k not in ENV_KEYS}
    env.update(extra)
    return env


@functools.lru_cache(maxsize=1)
def default_shown() -> dict:
    """show_setting() of a child with no dispatch setting."""
    done = subprocess.run([sys.executable, "-c", "import json; from tests.dispatch import show_setting; "
                           "print(json.dumps(show_setting()))"], capture_output=True, text=True, cwd=REPO,
                          env=child_env({}), timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def showable_results(name: str) -> list[str]:
    """The results setting `name` changes on this CPU (those whose kernel the CPU has)."""
    features = default_shown()["features"]
    return [result for result in SETTINGS[name][1] if NEEDS[result] is None or features.get(NEEDS[result])]


def assert_took_effect(name: str, shown: dict) -> None:
    """Fail unless the child's `shown` differs from the default's in every result setting `name` must change
    on this CPU (a result whose kernel the CPU lacks, np.exp float64 without AVX-512, keeps its bits).
    A CPU with none of what the setting turns off cannot show it: a skip, naming the missing feature."""
    _env, changed, feature = SETTINGS[name]
    default = default_shown()
    showable = showable_results(name)
    if not showable:
        missing = sorted({NEEDS[result] for result in changed})
        pytest.skip(f"{name}: this CPU has no {', '.join(missing)}, so the setting cannot be shown to take effect")
    same = [result for result in showable if shown["digests"][result] == default["digests"][result]]
    assert not same, f"{name}: the setting did not take effect, {', '.join(same)} has the default's bits"
    if feature and default["features"].get(feature):
        assert not shown["features"][feature], f"{name}: numpy still dispatches {feature}"
