"""Cold start: what compiling costs a new user, and what the kernel cache saves.

    python -m benchmarks.cold_start [--json] [--skip-kernels] [--skip-service]

Everything runs in subprocesses with a fresh, empty kernel cache folder
(`GAINTUNE_CACHE_DIR`), so nothing is warm that a new user's machine would not have:

- kernels: each kernel compiled alone from an empty cache (`sim.warmup.build`, one
  process per kernel): every controller's joint kernel and arm mode's two. The margins,
  robustness sweeps and identification run the joint kernels (nothing of their own).
- commands, cold then warm (warm: the fastest of WARM_RUNS runs but for the service
  job's one, as this shared machine's speed drifts by 10-30 % within minutes):
  `make demo`'s work (`gaintune batch` on the quick study), one single-controller
  `gaintune tune`, `gaintune identify` on the example log, and one service job
  (`gaintune serve` with SQLite and one worker, `gaintune submit --wait`).
  Each says which kernels it compiled (the "compiled the ... kernel in N s" lines every
  command prints on stderr): that count is the number of specialisations numba built.
- the demo in a second checkout (a `git worktree` at another path) sharing the warm
  cache folder, as a ratio to the warm demo (both the fastest of WARM_RUNS): a
  content-keyed cache compiles nothing.
- `gaintune warmup` from an empty cache (parallel compilation), then the cold demo after
  it.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
GAINTUNE = str(Path(sys.executable).with_name("gaintune"))
COMPILED = re.compile(r"compiled the (.+?) kernel in ([0-9.]+) s")
QUICK = "studies/examples/quick.yaml"
IDENTIFY = "studies/examples/identify"
WARM_RUNS = 3


def timed(
    command: list[str], cache: Path, cwd: Path = ROOT, env: dict[str, str] | None = None
) -> dict[str, Any]:
    """Wall time of one command with the cache folder, and the kernels it compiled.

    `compile_seconds` adds up each kernel's own compile time, however many processes
    built them side by side; `compile_wall_seconds` is how long the user waited on them:
    from the command's first "compiling" line to its last "compiled" line on stderr.
    """
    started = time.perf_counter()
    process = subprocess.Popen(
        command,
        cwd=cwd,
        env={**os.environ, "GAINTUNE_CACHE_DIR": str(cache), **(env or {})},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert process.stderr is not None
    lines = [(time.perf_counter(), line) for line in process.stderr]
    returncode = process.wait()
    seconds = time.perf_counter() - started
    stderr = "".join(line for _, line in lines)
    if returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({returncode}):\n{stderr[-2000:]}")
    compiled = [(name, float(s)) for name, s in COMPILED.findall(stderr)]
    return {
        "seconds": round(seconds, 2),
        "compiled": [name for name, _ in compiled],
        "compile_seconds": round(sum(s for _, s in compiled), 2),
        "compile_wall_seconds": round(compile_wall(lines), 2),
    }


def fastest(
    runs: int, command: list[str], cache: Path, cwd: Path = ROOT, env: dict[str, str] | None = None
) -> dict[str, Any]:
    """The fastest of `runs` runs of one command, listing every run's time, and every
    kernel any of them compiled (only the first could: the others find its entries)."""
    rows = [timed(command, cache, cwd, env) for _ in range(runs)]
    best = dict(min(rows, key=lambda row: row["seconds"]))
    best["runs_seconds"] = [row["seconds"] for row in rows]
    best["compiled"] = [name for row in rows for name in row["compiled"]]
    return best


def compile_wall(lines: list[tuple[float, str]]) -> float:
    """Seconds from the first "compiling" line to the last "compiled" one (0 if none)."""
    begun = [at for at, line in lines if line.startswith("compiling")]
    ended = [at for at, line in lines if COMPILED.search(line)]
    return max(ended) - min(begun) if begun and ended else 0.0


def kernel_rows(scratch: Path) -> list[dict[str, Any]]:
    """Each kernel compiled alone, in its own process, from an empty cache."""
    from gaintune.sim.controllers import CONTROLLERS

    rows = []
    for kind in ("joint", "arm"):
        for name in CONTROLLERS:
            cache = scratch / f"kernel-{name}-{kind}"
            code = (
                "import json, sys; from gaintune.sim.warmup import build; "
                f"b = build({name!r}, {kind!r}, sys.argv[1]); print(json.dumps(b.compiled))"
            )
            out = subprocess.run(
                [sys.executable, "-c", code, str(cache)],
                cwd=ROOT,
                capture_output=True,
                text=True,
                check=True,
            )
            for kernel, seconds in json.loads(out.stdout.strip().splitlines()[-1]):
                rows.append({"kernel": kernel, "mode": kind, "compile_seconds": round(seconds, 2)})
    return rows


def commands(scratch: Path) -> dict[str, list[str]]:
    identify = ROOT / IDENTIFY
    return {
        "demo": [GAINTUNE, "batch", QUICK, "--out", str(scratch / "demo")],
        "tune_pid": [
            GAINTUNE,
            "tune",
            QUICK,
            "--controller",
            "pid",
            "--out",
            str(scratch / "pid.yaml"),
        ],
        "identify": [
            GAINTUNE,
            "identify",
            str(identify / "log.csv"),
            "--scenario",
            str(identify / "scenarios" / "elbow.yaml"),
            *("--set", "kp=300", "--set", "ki=100", "--set", "kd=20"),
            *("--fit", "coulomb,viscous,inertia_scale,payload_mass,delay"),
            *("--out", str(scratch / "calibrated.yaml")),
        ],
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def service_job(cache: Path, scratch: Path) -> dict[str, Any]:
    """One job from submit to its YAML against a fresh `gaintune serve` (SQLite)."""
    port = free_port()
    data = tempfile.mkdtemp(dir=scratch, prefix="serve-")
    env = {**os.environ, "GAINTUNE_CACHE_DIR": str(cache)}
    server = subprocess.Popen(
        [GAINTUNE, "serve", "--port", str(port), "--workers", "1", "--data-dir", data],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        url = f"http://127.0.0.1:{port}"
        wait_until_up(url)
        submit = [GAINTUNE, "submit", "examples/quick", "--controller", "dosmc", "--server", url]
        row = timed([*submit, "--wait", "--out", str(Path(data) / "dosmc.yaml")], cache)
    finally:
        server.terminate()
        _, log = server.communicate(timeout=60)
    # the worker's JSON log: the kernels logger's lines (the worker repeats them per job)
    lines = [json.loads(line) for line in log.splitlines() if line.startswith("{")]
    found = [
        (name, float(s))
        for entry in lines
        if entry.get("logger") == "gaintune.kernels"
        for name, s in COMPILED.findall(entry.get("message", ""))
    ]
    row["compiled"] = [name for name, _ in found]
    row["compile_seconds"] = round(sum(s for _, s in found), 2)
    # the worker builds what its job needs in its own process, one kernel after another
    row["compile_wall_seconds"] = row["compile_seconds"]
    return row


def wait_until_up(url: str, timeout_s: float = 120.0) -> None:
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{url}/healthz", timeout=2.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise SystemExit(f"gaintune serve did not answer on {url} within {timeout_s:g} s")


def second_checkout(cache: Path, scratch: Path) -> dict[str, Any]:
    """The warm demo run from a worktree of HEAD at another path, same cache folder."""
    tree = scratch / "second-checkout"
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), "HEAD"],
        check=True,
        capture_output=True,
    )
    try:
        env = {"PYTHONPATH": str(tree)}  # that checkout's code, not this one's
        command = [GAINTUNE, "batch", QUICK, "--out", str(scratch / "demo2")]
        return fastest(WARM_RUNS, command, cache, cwd=tree, env=env)
    finally:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
            capture_output=True,
        )


def measure(skip_kernels: bool, skip_service: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="gaintune-cold-") as name:
        scratch = Path(name)
        result: dict[str, Any] = {"cpus": os.cpu_count()}
        if not skip_kernels:
            result["kernels"] = kernel_rows(scratch)
        rows: dict[str, Any] = {}
        for label, command in commands(scratch).items():
            cache = scratch / f"cache-{label}"
            rows[label] = {
                "cold": timed(command, cache),
                "warm": fastest(WARM_RUNS, command, cache),
            }
        if not skip_service:
            cache = scratch / "cache-service"
            rows["service_job"] = {
                "cold": service_job(cache, scratch),
                "warm": service_job(cache, scratch),
            }
        result["commands"] = rows
        demo_cache = scratch / "cache-demo"
        second = second_checkout(demo_cache, scratch)
        second["ratio_to_warm"] = round(second["seconds"] / rows["demo"]["warm"]["seconds"], 2)
        result["second_checkout_demo"] = second
        warm_cache = scratch / "cache-warmup"
        result["warmup"] = timed([GAINTUNE, "warmup"], warm_cache)
        result["demo_after_warmup"] = timed(commands(scratch)["demo"], warm_cache)
        return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--skip-kernels", action="store_true", help="no per-kernel rows")
    parser.add_argument("--skip-service", action="store_true", help="no service job")
    args = parser.parse_args()
    result = measure(args.skip_kernels, args.skip_service)
    if args.json:
        print(json.dumps(result, indent=2))
        return
    for row in result.get("kernels", []):
        print(f"kernel {row['kernel']:<22} {row['compile_seconds']:6.1f} s")
    print(
        f"{'command':<14} {'cold (s)':>9} {'compiling':>10} {'waited':>7} {'warm (s)':>9}"
        "  kernels compiled cold"
    )
    for label, row in result["commands"].items():
        cold, warm = row["cold"], row["warm"]
        kernels = f"{len(cold['compiled'])}: {', '.join(cold['compiled'])}"
        print(
            f"{label:<14} {cold['seconds']:>9.1f} {cold['compile_seconds']:>10.1f} "
            f"{cold['compile_wall_seconds']:>7.1f} {warm['seconds']:>9.1f}  {kernels}"
            + (f" (warm compiled {len(warm['compiled'])})" if warm["compiled"] else "")
        )
    second = result["second_checkout_demo"]
    print(
        f"demo in a second checkout, same cache: {second['seconds']:.1f} s "
        f"({second['ratio_to_warm']:.2f} x warm), compiled {len(second['compiled'])}"
    )
    print(
        f"gaintune warmup from empty: {result['warmup']['seconds']:.1f} s; "
        f"demo after it {result['demo_after_warmup']['seconds']:.1f} s, "
        f"compiled {len(result['demo_after_warmup']['compiled'])}"
    )


if __name__ == "__main__":
    main()
