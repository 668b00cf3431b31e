#!/usr/bin/env python
"""Mutation testing of one tram module with mutmut, outside the working tree.

    python tools/mutation.py sim                      # every mutant of tram/sim (Paper D + shared)
    python tools/mutation.py runner --sample 300      # a random sample, fixed seed
    python tools/mutation.py report sim belief dqn    # kill rates of finished runs
    python tools/mutation.py survivors sim            # diffs of the surviving mutants

Each module (the `[tool.tram-mutation.<module>]` tables of pyproject.toml) gets its own work
folder, /tmp/tram-mutation/<module> by default: a snapshot of the committed tree (HEAD; with
--worktree the working tree, uncommitted changes included), whose pyproject gets the module's
`only_mutate` and test selection under [tool.mutmut]. mutmut writes its mutants and results
there, never in the working tree, so other people's test runs never see a mutant. A second run
of the same module re-takes the snapshot; if the module's files changed it starts afresh, if
only other files (tests, other packages) changed it keeps the verdicts (tests are only ever
added: a killed mutant stays killed) and
`--survivors` re-tests the survivors; `--rerun` re-tests every selected mutant.

Kill rate = (killed + timeout) / (mutants - equivalent), where "no tests" counts as survived
and `tools/mutation-equivalent.txt` lists mutants that cannot change behaviour, each with its
reason. A sampled rate comes with its Wilson 95 % interval. See docs/mutation-testing.md.
"""

from __future__ import annotations

import argparse
import fnmatch
import hashlib
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EQUIVALENT = ROOT / "tools" / "mutation-equivalent.txt"
DEFAULT_WORK = Path(os.environ.get("TRAM_MUTATION_DIR", "/tmp/tram-mutation"))
KILLED = {1, 3, 36, -24, 24, 152, 255}  # mutmut exit codes: test failure, pytest error, timeout
TIMEOUT = {36, -24, 24, 152, 255}
SURVIVED, NO_TESTS, NOT_RUN, SKIPPED = {0}, {5, 33}, {None, 2}, {34}  # 2: interrupted
MUTMUT = [sys.executable, "-c", "import sys; from mutmut.__main__ import cli; sys.exit(cli())"]


def modules() -> dict[str, dict]:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]
    return cfg["tram-mutation"], cfg["mutmut"]


def snapshot(work: Path, worktree: bool = False) -> str:
    """Put the committed tree (HEAD), or with `worktree` the working tree's tracked and
    untracked non-ignored files, into `work`; returns the commit, '+dirty' for a worktree
    snapshot with uncommitted changes."""
    git = lambda *a: subprocess.run(["git", *a], cwd=ROOT, check=True, capture_output=True).stdout
    head = git("rev-parse", "--short", "HEAD").decode().strip()
    work.mkdir(parents=True, exist_ok=True)
    if worktree:
        files = git("ls-files", "-co", "--exclude-standard", "-z").decode().split("\0")
        for rel in filter(None, files):
            src, dst = ROOT / rel, work / rel
            if src.is_file() and (not dst.exists() or dst.read_bytes() != src.read_bytes()):
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
        head += "+dirty" if git("status", "--porcelain", "--untracked-files=no").strip() else ""
    else:
        files = git("ls-tree", "-r", "-z", "--name-only", "HEAD").decode().split("\0")
        subprocess.run(f"git archive HEAD | tar -x -C '{work}'", shell=True, cwd=ROOT, check=True)
    known = set(files)
    for top in ("tram", "tests"):  # files deleted since the last snapshot
        for stale in (work / top).rglob("*.py"):
            if str(stale.relative_to(work)) not in known:
                stale.unlink()
    return head


def keep(rel: str, mod: dict) -> bool:
    """Whether the module mutates the file `rel` (only_mutate minus do_not_mutate)."""
    return any(fnmatch.fnmatch(rel, p) for p in mod["only_mutate"]) and not any(
        fnmatch.fnmatch(rel, p) for p in mod.get("do_not_mutate", [])
    )


def tree_hash(work: Path, which) -> str:
    """sha256 of the snapshot's tram/ and tests/ .py files for which `which(path)` holds."""
    h = hashlib.sha256()
    for f in sorted([*(work / "tram").rglob("*.py"), *(work / "tests").rglob("*.py")]):
        if which(f):
            h.update(str(f.relative_to(work)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def write_config(work: Path, base: dict, mod: dict) -> None:
    """The snapshot's [tool.mutmut]: the shared settings plus the module's files and tests."""
    cfg = {
        **base,
        "only_mutate": mod["only_mutate"],
        "do_not_mutate": base.get("do_not_mutate", []) + mod.get("do_not_mutate", []),
        "pytest_add_cli_args_test_selection": mod["tests"],
    }
    text = (work / "pyproject.toml").read_text()
    text = re.sub(r"\n\[tool\.mutmut\]\n(?:(?!\n\[).)*", "\n", text, flags=re.DOTALL)
    lines = ["", "[tool.mutmut]"] + [f"{k} = {json.dumps(v)}" for k, v in cfg.items()]
    (work / "pyproject.toml").write_text(text.rstrip() + "\n" + "\n".join(lines) + "\n")


def generate(work: Path) -> None:
    """Let mutmut write the mutants (no tests run), in a child process with cwd = work."""
    code = (
        "import os; from mutmut.__main__ import copy_src_dir, copy_also_copy_files, "
        "setup_source_paths, store_lines_covered_by_tests, create_mutants; "
        "os.makedirs('mutants', exist_ok=True); copy_src_dir(); copy_also_copy_files(); "
        "setup_source_paths(); store_lines_covered_by_tests(); create_mutants(2)"
    )
    subprocess.run([sys.executable, "-c", code], cwd=work, check=True, stdout=subprocess.DEVNULL)


def verdicts(work: Path, mod: dict) -> dict[str, int | None]:
    """mutant name -> mutmut exit code (None = not run) of the module's files."""
    out: dict[str, int | None] = {}
    for meta in sorted((work / "mutants").rglob("*.py.meta")):
        if not keep(str(meta.relative_to(work / "mutants"))[: -len(".meta")], mod):
            continue
        out.update(json.loads(meta.read_text())["exit_code_by_key"])
    return out


def equivalents() -> dict[str, str]:
    out = {}
    if EQUIVALENT.exists():
        for line in EQUIVALENT.read_text().splitlines():
            if line.strip() and not line.startswith("#"):
                name, _, reason = line.partition(" ")
                out[name] = reason.strip()
    return out


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def selected(work: Path) -> list[str] | None:
    f = work / "selection.json"
    return json.loads(f.read_text())["names"] if f.exists() else None


def summarise(name: str, work: Path, mod: dict) -> dict:
    codes = verdicts(work, mod)
    chosen = selected(work) or sorted(codes)
    eq = equivalents()
    pick = [m for m in chosen if m in codes]
    rows: dict[str, list[int]] = {}
    counts = {
        "killed": 0,
        "timeout": 0,
        "survived": 0,
        "no_tests": 0,
        "not_run": 0,
        "equivalent": 0,
        "skipped": 0,
    }
    survivors = []
    for m in pick:
        c = codes[m]
        file = re.sub(r"\.(x_|xǁ).*$", "", m)  # module of "pkg.mod.x_func__mutmut_3"
        r = rows.setdefault(file, [0, 0])
        if m in eq:
            counts["equivalent"] += 1
            continue
        if c in NOT_RUN:
            counts["not_run"] += 1
            continue
        if c in SKIPPED:
            counts["skipped"] += 1
            continue
        r[1] += 1
        if c in KILLED:
            counts["timeout" if c in TIMEOUT else "killed"] += 1
            r[0] += 1
        else:
            counts["no_tests" if c in NO_TESTS else "survived"] += 1
            survivors.append(m)
    mods = {re.sub(r"\.(x_|xǁ).*$", "", m) for m in codes}
    stale = sorted(m for m in eq if re.sub(r"\.(x_|xǁ).*$", "", m) in mods and m not in codes)
    n = sum(r[1] for r in rows.values())
    k = counts["killed"] + counts["timeout"]
    lo, hi = wilson(k, n)
    return {
        "module": name,
        "population": len(codes),
        "sampled": len(pick) < len(codes),
        "selected": len(pick),
        "tested": n,
        "stale_equivalents": stale,
        "killed_or_timeout": k,
        "rate": k / n if n else 0.0,
        "wilson95": [lo, hi],
        "counts": counts,
        "files": rows,
        "survivors": survivors,
        "snapshot": (work / "snapshot.txt").read_text().strip()
        if (work / "snapshot.txt").exists()
        else "?",
    }


def print_summary(s: dict) -> None:
    what = (
        f"sample of {s['selected']} of {s['population']}"
        if s["sampled"]
        else f"all {s['population']}"
    )
    lo, hi = s["wilson95"]
    print(
        f"{s['module']}: {s['killed_or_timeout']}/{s['tested']} killed = {100 * s['rate']:.1f} % "
        f"(Wilson 95 % {100 * lo:.1f}-{100 * hi:.1f} %), {what} mutants, "
        f"snapshot {s['snapshot']}"
    )
    print("    " + ", ".join(f"{k} {v}" for k, v in s["counts"].items() if v))
    if s.get("stale_equivalents"):
        print(
            "    listed as equivalent but no mutant any more: " + ", ".join(s["stale_equivalents"])
        )
    for file, (k, n) in sorted(s["files"].items()):
        if n:
            print(f"    {file:40s} {k:5d}/{n:<5d} {100 * k / n:5.1f} %")


def run(name: str, args) -> None:
    mods, base = modules()
    mod = mods[name]
    work = Path(args.workdir or DEFAULT_WORK / name)
    (work / "snapshot.txt").parent.mkdir(parents=True, exist_ok=True)
    (work / "snapshot.txt").write_text(snapshot(work, args.worktree) + "\n")
    write_config(work, base, mod)
    # mutmut's own change detection misses new functions (they show as "no tests"): changed
    # module files start a fresh measurement, other changes only a fresh record of which tests
    # run which function
    mine = lambda f: keep(str(f.relative_to(work)), mod)
    code = tree_hash(work, mine)
    tests = tree_hash(work, lambda f: not mine(f))
    old = json.loads((work / "hashes.json").read_text()) if (work / "hashes.json").exists() else {}
    if old.get("code") != code:
        shutil.rmtree(work / "mutants", ignore_errors=True)
    elif old.get("tests") != tests:
        (work / "mutants" / "mutmut-stats.json").unlink(missing_ok=True)
    (work / "hashes.json").write_text(json.dumps({"code": code, "tests": tests}))
    generate(work)
    codes = verdicts(work, mod)
    names = sorted(codes)
    if args.sample and args.sample < len(names):
        names = sorted(random.Random(args.seed).sample(names, args.sample))
    (work / "selection.json").write_text(
        json.dumps({"seed": args.seed, "sample": args.sample, "names": names}, indent=0)
    )
    eq = equivalents()
    again = SURVIVED | NO_TESTS if args.survivors else set()
    todo = [
        m for m in names if m not in eq and (args.rerun or codes[m] in NOT_RUN or codes[m] in again)
    ]
    print(
        f"{name}: {len(codes)} mutants, {len(names)} selected, {len(todo)} to run in {work}",
        flush=True,
    )
    # A test that runs `python -m tram.cli` in a subprocess would import the editable install,
    # i.e. the working tree with other people's uncommitted edits: point it at the snapshot's
    # unmutated tram/ instead (mutmut's own test process imports mutants/tram before it).
    path = os.pathsep.join(filter(None, [str(work), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPATH": path}
    chunk = 400  # names per mutmut call (argument length); verdicts persist between calls
    with open(work / "mutmut.log", "a") as log:
        for i in range(0, len(todo), chunk):
            cmd = ["nice", "-n", "10", *MUTMUT, "run", "--max-children", str(args.max_children)]
            subprocess.run(
                cmd + todo[i : i + chunk],
                cwd=work,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                check=False,
            )
    s = summarise(name, work, mod)
    (work / "report.json").write_text(json.dumps(s, indent=1))
    print_summary(s)
    if todo and s["counts"]["not_run"] == len(todo):  # mutmut stopped before any mutant
        lines = (work / "mutmut.log").read_text(errors="replace").replace("\r", "\n").splitlines()
        print("\n".join(x for x in lines[-40:] if "Running" not in x and "Generating" not in x))
        sys.exit(1)


def main() -> None:
    mods, _ = modules()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("what", help=f"a module ({', '.join(mods)}), 'report' or 'survivors'")
    p.add_argument("names", nargs="*", help="modules, for report / survivors")
    p.add_argument(
        "--sample", type=int, default=0, help="test a random sample of this many mutants"
    )
    p.add_argument("--seed", type=int, default=20240611, help="seed of the sample")
    p.add_argument("--max-children", type=int, default=2, help="mutants tested in parallel")
    p.add_argument("--rerun", action="store_true", help="re-test mutants that have a verdict")
    p.add_argument(
        "--survivors",
        action="store_true",
        help="re-test the surviving mutants of the selection (after adding tests)",
    )
    p.add_argument(
        "--worktree",
        action="store_true",
        help="test the working tree with its uncommitted changes (default: HEAD)",
    )
    p.add_argument("--workdir", help=f"work folder (default {DEFAULT_WORK}/MODULE)")
    args = p.parse_args()
    if args.what in ("report", "survivors"):
        total_k = total_n = 0
        for name in args.names or list(mods):
            work = Path(args.workdir or DEFAULT_WORK / name)
            if not (work / "mutants").exists():
                print(f"{name}: not run")
                continue
            s = summarise(name, work, mods[name])
            total_k, total_n = total_k + s["killed_or_timeout"], total_n + s["tested"]
            if args.what == "report":
                print_summary(s)
                continue
            for m in s["survivors"]:
                subprocess.run([*MUTMUT, "show", m], cwd=work, check=False)
        if args.what == "report" and total_n:
            print(
                f"all: {total_k}/{total_n} = {100 * total_k / total_n:.1f} % "
                "(tested mutants pooled)"
            )
        return
    if args.what not in mods:
        p.error(f"unknown module {args.what!r}; modules: {', '.join(mods)}")
    run(args.what, args)


if __name__ == "__main__":
    main()
