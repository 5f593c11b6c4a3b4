"""The kernel cache is keyed by content (`sim.cache`): two checkouts at different paths
share one cache folder, an edit to a file no kernel reaches compiles nothing, an edit
to one controller recompiles that controller's kernels only.

The checkouts are copies of the `gaintune` package in temporary folders, each imported
by a child process of its own. What was compiled is read from numba's own record (the
kernel dispatcher's `stats.cache_hits` and `stats.cache_misses`), not from a time.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FINGERPRINTS = """
import json
import gaintune.sim as sim
from gaintune.sim.controllers import CONTROLLERS
from gaintune.sim.runner import kernel_for
kernels = {name: kernel_for(spec) for name, spec in CONTROLLERS.items()}
print(json.dumps({
    "sim": sim.__file__,
    "fingerprints": {n: k._cache._impl.locator.get_source_stamp() for n, k in kernels.items()},
}))
"""

# ros2_pid's: the kernel that builds fastest (about half PID's time), built twice below
RUN_ROS2_PID = """
import json
import gaintune.sim as sim
from gaintune.sim.controllers import get_controller
from gaintune.sim.runner import kernel_for, simulate
from gaintune.sim.scenario import Scenario
simulate(Scenario(duration_s=0.01), "ros2_pid", None)
stats = kernel_for(get_controller("ros2_pid")).stats
print(json.dumps({
    "sim": sim.__file__,
    "hits": sum(stats.cache_hits.values()),
    "misses": sum(stats.cache_misses.values()),
}))
"""


def checkout(parent: Path) -> Path:
    """A copy of the package's sources at another path (without compiled files)."""
    tree = parent / "checkout"
    ignored = shutil.ignore_patterns("__pycache__", "studies")
    shutil.copytree(ROOT / "gaintune", tree / "gaintune", ignore=ignored)
    return tree


def child(tree: Path, code: str, cache: Path) -> dict[str, object]:
    env = {**os.environ, "PYTHONPATH": str(tree), "GAINTUNE_CACHE_DIR": str(cache)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-3000:]
    row: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    assert str(row["sim"]).startswith(str(tree)), row  # that checkout's code ran
    return row


def append_comment(path: Path) -> None:
    path.write_text(path.read_text() + "\n# an edit\n")


def test_fingerprints_ignore_the_path_and_follow_the_files_each_kernel_reaches(
    tmp_path: Path,
) -> None:
    a, b = checkout(tmp_path / "a"), checkout(tmp_path / "b")
    cache = tmp_path / "cache"
    first = child(a, FINGERPRINTS, cache)["fingerprints"]
    assert child(b, FINGERPRINTS, cache)["fingerprints"] == first
    assert isinstance(first, dict) and len(set(first.values())) == len(first)
    append_comment(b / "gaintune" / "sim" / "urdf.py")  # no kernel reaches the URDF checks
    assert child(b, FINGERPRINTS, cache)["fingerprints"] == first
    append_comment(b / "gaintune" / "sim" / "controllers" / "smc.py")
    after = child(b, FINGERPRINTS, cache)["fingerprints"]
    assert isinstance(after, dict)
    assert [name for name in first if after[name] != first[name]] == ["smc"]
    append_comment(
        b / "gaintune" / "sim" / "control_stage.py"
    )  # the control stage every kernel inlines
    shared = child(b, FINGERPRINTS, cache)["fingerprints"]
    assert isinstance(shared, dict)
    assert all(shared[name] != after[name] for name in first)
    append_comment(b / "gaintune" / "sim" / "physics.py")  # friction and the guard, shared
    physics = child(b, FINGERPRINTS, cache)["fingerprints"]
    assert isinstance(physics, dict)
    assert all(physics[name] != shared[name] for name in first)
    assert not cache.exists()  # deciding where an entry goes writes nothing


@pytest.mark.slow
def test_a_warmup_s_entries_load_elsewhere_and_an_edit_recompiles_only_what_it_reaches(
    tmp_path: Path,
) -> None:
    """What the Dockerfile and CI rely on: `gaintune warmup` at build time, and a program
    started later from another checkout compiles nothing. Then in that checkout an edit
    to files no ros2_pid kernel reaches compiles nothing, an edit to the ros2_pid
    controller recompiles its kernel, and both versions' entries stay side by side. (One
    test, so that the suite compiles the kernel twice for all of it, not four times.)"""
    cache = tmp_path / "cache"
    env = {**os.environ, "GAINTUNE_CACHE_DIR": str(cache)}
    gaintune = str(Path(sys.executable).with_name("gaintune"))
    warmup = [gaintune, "warmup", "--controller", "ros2_pid"]
    out = subprocess.run(warmup, cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ros2_pid joint" in out.stdout  # compiled
    elsewhere = checkout(tmp_path / "elsewhere")
    loaded = {"sim": None, "hits": 1, "misses": 0}
    assert child(elsewhere, RUN_ROS2_PID, cache) | {"sim": None} == loaded
    controllers = elsewhere / "gaintune" / "sim" / "controllers"
    for unreached in [elsewhere / "gaintune" / "sim" / "urdf.py", controllers / "pid.py"]:
        append_comment(unreached)
    # neither the URDF checks nor the other PID law reach control_toolbox's PID kernel
    assert child(elsewhere, RUN_ROS2_PID, cache)["misses"] == 0
    append_comment(controllers / "ros2_pid.py")
    compiled = {"sim": None, "hits": 0, "misses": 1}
    assert child(elsewhere, RUN_ROS2_PID, cache) | {"sim": None} == compiled
    # the warmed-up version's entry is still there beside the edited one's
    assert child(ROOT, RUN_ROS2_PID, cache) | {"sim": None} == loaded
    again = subprocess.run(warmup, cwd=ROOT, env=env, capture_output=True, text=True)
    assert again.returncode == 0 and "cached" in again.stdout


def test_one_specialisation_per_kernel_whatever_the_batch_length_or_recording() -> None:
    """Batch size, scenario length, recording, noise, delay and sub-steps are values, not
    types: a kernel compiles once for all of them."""
    from gaintune.sim.controllers import get_controller
    from gaintune.sim.runner import kernel_for, simulate
    from gaintune.sim.scenario import Scenario

    short = Scenario(duration_s=0.05)
    simulate(short, "pid", None)
    simulate(short.replace(duration_s=0.2, control_delay_steps=2), "pid", {"kp": [1e3] * 40})
    simulate(short.replace(physics_substeps=3), "pid", {"kp": [1e3] * 17}, record=[3, 16])
    assert len(kernel_for(get_controller("pid")).signatures) == 1


def test_the_parallel_build_estimates_joint_and_arm_studies() -> None:
    from gaintune.sim.compiling import TYPICAL_COMPILE_S
    from gaintune.sim.warmup import typical_seconds

    joint = [("pid", "joint"), ("smc", "joint"), ("dosmc", "joint")]
    assert typical_seconds(joint, 2) == 2 * typical_seconds(joint[:1], 1)
    arm = TYPICAL_COMPILE_S["arm start"] + TYPICAL_COMPILE_S["arm control"]
    assert typical_seconds([("pid", "arm")], 1) == arm  # an arm task builds both kernels


def test_only_constants_go_into_a_fingerprint_by_value() -> None:
    """A tuple counts by its repr only when all it holds is constant: the repr of a
    function or an object names its address, which differs in every process."""
    from gaintune.sim.cache import _constant_bytes

    assert _constant_bytes((16, (2.5, "a"))) == repr((16, (2.5, "a"))).encode()
    assert _constant_bytes((16, object())) is None
    assert _constant_bytes((1, test_only_constants_go_into_a_fingerprint_by_value)) is None
