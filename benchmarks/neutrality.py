"""Is a refactor behaviour-neutral? The same fixed inputs, run on this checkout and on
another commit in the same run, must give the same outputs.

    python -m benchmarks.neutrality --against REF [--json]

Runs, in this checkout and in a temporary worktree of REF (each with its own code first
on the path, both on this environment's interpreter and kernel cache):
- `make demo`'s command, `gaintune batch studies/examples/quick.yaml`: every controller's
  best-gain YAML;
- a seeded `gaintune tune` of the quick study with each optimiser (pid, 3 iterations);
- the fixed-gains report, `gaintune report studies/paper --gains-from` the demo's gains
  (the same gain files for both sides, so only the simulation and scoring are compared).

Every output file (YAML, JSON, Markdown, CSV) is compared as text, without what names the
run rather than its result: the output folders' paths and the `created:` time. Exit code
1 if a file differs, is missing on one side, or a command fails on one side only.
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks._previous import previous_tree
from gaintune.tuner.optimizers import OPTIMIZERS

ROOT = Path(__file__).resolve().parents[1]
QUICK = "studies/examples/quick.yaml"


def gaintune(tree: Path, failures: dict[str, str], *args: str) -> None:
    """`python -m gaintune.cli ARGS` with `tree`'s code first on the path; a failure is
    recorded under the command's words (its last line, the error), not raised."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-m", "gaintune.cli", *args],  # as older trees run too
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        words = " ".join(a for a in args if not a.startswith("/"))
        failures[words] = (done.stderr.strip().splitlines() or ["no output"])[-1]


def run_side(tree: Path, out: Path, gains: Path | None) -> dict[str, str]:
    """Run the fixed inputs on `tree` into `out`; the report reads the demo's gains from
    `gains` if given (the other side's), else this side's own. Returns the failures."""
    failures: dict[str, str] = {}
    gaintune(tree, failures, "batch", QUICK, "--out", str(out / "demo"))
    for name in OPTIMIZERS:
        seeded = ["--iters", "3", "--particles", "8", "--seed", "7"]
        tuned = out / "optimizers" / f"{name}.yaml"
        tune = ["tune", QUICK, "--controller", "pid", "--optimizer", name, *seeded]
        gaintune(tree, failures, *tune, "--out", str(tuned))
    source = str(gains or out / "demo" / "quick")
    report = ["report", "studies/paper", "--gains-from", source, "--out", str(out / "report")]
    gaintune(tree, failures, *report)
    return failures


# when a file was written, not what it holds
CREATED = re.compile(r"""^(\s*"?created"?:\s*).*$""", re.MULTILINE)


def comparable(path: Path, roots: tuple[Path, Path]) -> str:
    """The file's text without the run's own folders and the time it was written."""
    text = path.read_text(errors="replace")
    for root in roots:
        text = text.replace(str(root), "OUT")
    return CREATED.sub(r"\1WHEN", text)


def compared(ours: Path, theirs: Path) -> dict[str, object]:
    kinds = {".yaml", ".json", ".md", ".csv"}
    names = sorted(
        {p.relative_to(ours).as_posix() for p in ours.rglob("*") if p.suffix in kinds}
        | {p.relative_to(theirs).as_posix() for p in theirs.rglob("*") if p.suffix in kinds}
    )
    files: dict[str, str] = {}
    differences: dict[str, str] = {}
    for name in names:
        a, b = ours / name, theirs / name
        if not (a.exists() and b.exists()):
            differences[name] = "only in " + ("this checkout" if a.exists() else "the other")
            continue
        text_a, text_b = comparable(a, (ours, theirs)), comparable(b, (ours, theirs))
        files[name] = hashlib.sha256(text_a.encode()).hexdigest()[:16]
        if text_a != text_b:
            diff = difflib.unified_diff(text_b.splitlines(), text_a.splitlines(), lineterm="", n=0)
            differences[name] = "\n".join(list(diff)[:20])
    return {"files": files, "differences": differences}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", required=True, help="the commit to compare with")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="gaintune-neutrality-") as scratch:
        outputs = Path(scratch)
        with previous_tree(args.against) as tree:
            if tree is None:
                raise SystemExit(f"no worktree of {args.against}")
            theirs = run_side(tree, outputs / "theirs", None)
        # the same gain files on both sides: the report compares simulation and scoring
        ours = run_side(ROOT, outputs / "ours", outputs / "theirs" / "demo" / "quick")
        result = compared(outputs / "ours", outputs / "theirs")
    result["failures"] = {"this checkout": ours, args.against: theirs}
    result["against"] = args.against
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        files, differences = result["files"], result["differences"]
        assert isinstance(files, dict) and isinstance(differences, dict)
        print(f"{len(files)} output files compared with {args.against}: {len(differences)} differ")
        for name, diff in differences.items():
            print(f"--- {name}\n{diff}")
        for side, failed in (("this checkout", ours), (args.against, theirs)):
            for words, error in failed.items():
                print(f"failed on {side}: gaintune {words}: {error}")
    sys.exit(1 if result["differences"] or ours != theirs else 0)


if __name__ == "__main__":
    main()
