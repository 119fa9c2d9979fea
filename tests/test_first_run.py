"""A kind of run compiles only the kernels it calls (what makes a first run short; docs/speed.md, "The first
run"). Each run is a fresh process; afterwards every numba kernel of the compiled layer is asked which
signatures it holds. A kernel loaded from the disk cache brings the kernels it calls linked inside it, so with
a warm cache only the kernels Python calls show: the assertions are those that hold either way (none of
another kind's kernels, none with two signatures, the stepper's own kernel not built). No time is measured."""

import json
import subprocess
import sys

import pytest

from adaptarm import compiled

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")

PROBE = r"""
import json, sys
from numba.core.registry import CPUDispatcher
import adaptarm.compiled.chain_planar, adaptarm.compiled.chain_spatial, adaptarm.compiled.law
import adaptarm.compiled.linalg, adaptarm.compiled.loop, adaptarm.compiled.loop_sampled
from adaptarm.cli import main
code = main(sys.argv[1:])
mods = [adaptarm.compiled.chain_planar, adaptarm.compiled.chain_spatial, adaptarm.compiled.law,
        adaptarm.compiled.linalg, adaptarm.compiled.loop, adaptarm.compiled.loop_sampled]
held = {}
for mod in mods:
    for name, obj in vars(mod).items():
        if isinstance(obj, CPUDispatcher) and obj.__module__ == mod.__name__:
            held[mod.__name__.rsplit(".", 1)[1] + "." + name] = len(obj.signatures)
print(json.dumps({"code": code, "held": held}))
"""


def _kernels_held(*argv):
    r = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["code"] == 0
    return {k: v for k, v in out["held"].items() if v}


def test_the_papers_study_compiles_the_planar_kernels_once_each(tmp_path):
    held = _kernels_held("simulate", "configs/ge1997_case2.toml", "--out", str(tmp_path), "--quiet",
                         "--set", "solver.t_final=0.5", "--set", "events=[]")
    assert "loop.closed_loop_rk4" in held
    assert all(v == 1 for v in held.values()), {k: v for k, v in held.items() if v > 1}
    assert not [k for k in held if k.startswith(("chain_spatial.", "loop_sampled."))], held
    assert "law.realtime_step" not in held and "law.realtime_step_spatial" not in held


def test_a_urdf_arm_in_mujoco_runs_the_sampled_loop_without_the_step_kernel(tmp_path):
    pytest.importorskip("mujoco")
    pytest.importorskip("pinocchio")
    held = _kernels_held("simulate", "configs/ur5_circle.toml", "--out", str(tmp_path), "--quiet",
                         "--set", "solver.t_final=0.3", "--set", "events=[]",
                         "--set", "metrics.windows=[[0.0, 0.3]]")
    assert "loop_sampled.sampled_mujoco" in held
    assert "law.realtime_step_spatial" not in held  # the stepper's own kernel: never called in this run
    assert all(v == 1 for v in held.values()), {k: v for k, v in held.items() if v > 1}
    assert not [k for k in held if k.startswith("chain_planar.")], held
