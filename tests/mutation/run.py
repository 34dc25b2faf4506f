"""Mutation check: every deliberate model error in `mutations.py` must fail the default test run.

Usage (from anywhere; CI runs it after the test suites)::

    python tests/mutation/run.py                 # every mutation, prints the table
    python tests/mutation/run.py --only damping-sign backlash-boundary
    python tests/mutation/run.py --list          # the mutations, nothing run
    python tests/mutation/run.py --report FILE   # also write the table as Markdown
    python tests/mutation/run.py --only damping-sign --tests tests/test_sato.py  # a quick look

How it works: the repository's files (tracked and untracked, not ignored) are copied to a
temporary folder; each mutation is applied there in turn, and the *default* test run (the same
selection as `python -m pytest`, the same `pyproject.toml`) runs in that copy with `-x`, with
`PYTHONPATH` pointing at the copy so that `import gearjax` imports the mutated package (checked).
The test files are given fastest-killers first, so a killed mutation usually stops within a
minute; the selection is the whole default suite. A mutation is *killed* when that run fails on
a test (exit code 1, or 2 when `-x`
stops the xdist session, with a FAILED or ERROR line); it *survives* when the run passes.

Two guards keep the check honest:

- every `old` text of a mutation must occur exactly once in its file (a mutation that no longer
  applies is an error, not a pass);
- after the mutations, the tests that killed them run on the unmutated copy and must pass (a test
  that fails anyway would "kill" everything).

Exit status: 0 when every mutation is killed and the guards hold, 1 otherwise.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutations import MUTATIONS  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

# Test files that check the models against the independent references come first: they are fast
# and kill most mutations. Every other test file follows in name order.
FIRST = (
    "tests/test_model_terms.py",
    "tests/test_sato.py",
    "tests/test_muller.py",
    "tests/test_paper_params.py",
    "tests/test_lyapunov.py",
    "tests/test_sweep.py",
    "tests/test_shooting.py",
    "tests/test_muller_everywhere.py",
)


def repo_files(root: Path) -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=root, check=True,
        capture_output=True,
    ).stdout.decode()
    return [f for f in out.split("\0") if f and (root / f).is_file()]


def copy_repo(root: Path, dest: Path) -> None:
    for rel in repo_files(root):
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)


def check_applicable(copy: Path, mutations) -> None:
    problems = []
    for m in mutations:
        text = (copy / m.file).read_text()
        for old, _ in m.replacements:
            n = text.count(old)
            if n != 1:
                problems.append(f"{m.name}: {old!r} occurs {n} times in {m.file} (needs 1)")
    if problems:
        raise SystemExit("mutations that no longer apply (update tests/mutation/mutations.py):\n"
                         + "\n".join(problems))


def test_files(copy: Path, head=()) -> list[str]:
    found = sorted(str(p.relative_to(copy)) for p in (copy / "tests").glob("test_*.py"))
    first = [f for f in (*head, *FIRST) if f in found]
    first = list(dict.fromkeys(first))
    return first + [f for f in found if f not in first]


def env_for(copy: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("PYTEST_ADDOPTS", None)
    return env


def pytest_cmd(args, workers):
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfE"]
    if workers is not None:
        cmd += ["-n", str(workers)]
    return cmd + list(args)


_FAILED = re.compile(r"^(FAILED|ERROR) (\S+)", re.MULTILINE)


def run_mutation(copy: Path, m, workers, timeout, tests=None):
    originals = {}
    path = copy / m.file
    originals[path] = path.read_text()
    text = originals[path]
    for old, new in m.replacements:
        text = text.replace(old, new, 1)
    path.write_text(text)
    start = time.perf_counter()
    try:
        files = tests or test_files(copy, m.first)
        # --maxschedchunk 1: xdist hands out one test at a time, so -x stops within a test or
        # two of the first failure (by default each worker is first sent ~1/8 of the suite and
        # runs all of it before it stops: 14-70 more tests, minutes).
        extra = ["--maxschedchunk", "1"] if workers else []
        proc = subprocess.run(
            pytest_cmd(["-x", *extra, *files], workers), cwd=copy, env=env_for(copy),
            capture_output=True, text=True, timeout=timeout,
        )
        out, rc = proc.stdout + proc.stderr, proc.returncode
    except subprocess.TimeoutExpired as e:
        out, rc = (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) \
            else (e.stdout or ""), None
    finally:
        for p, original in originals.items():
            p.write_text(original)
    elapsed = time.perf_counter() - start
    failed = _FAILED.findall(out)
    if rc is None:
        return "timeout", None, elapsed, out
    # pytest exits 1 on failed tests; under xdist, -x ends the session with exit 2
    # ("Interrupted: stopping after 1 failures"), as a collection error does.
    if rc in (1, 2) and failed:
        return "killed", failed[0][1], elapsed, out
    if rc == 0:
        return "survived", None, elapsed, out
    return f"error (exit {rc})", (failed[0][1] if failed else None), elapsed, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutations")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--workers", type=int, default=2, help="pytest-xdist workers (default 2)")
    ap.add_argument("--timeout", type=float, default=1200.0,
                    help="seconds per mutation before it counts as not killed (default 1200)")
    ap.add_argument("--report", type=Path, help="also write the table as Markdown here")
    ap.add_argument("--tests", nargs="+", metavar="PATH",
                    help="run only these test files or ids (to see whether a new test kills a "
                    "mutation; the check itself always runs the whole default suite)")
    ap.add_argument("--log-dir", type=Path, help="keep each mutation's pytest output here")
    args = ap.parse_args(argv)

    mutations = MUTATIONS
    if args.only:
        names = {m.name for m in MUTATIONS}
        unknown = sorted(set(args.only) - names)
        if unknown:
            ap.error(f"--only: unknown mutation(s) {unknown}; allowed: {sorted(names)}")
        mutations = tuple(m for m in MUTATIONS if m.name in args.only)
    if args.list:
        for m in mutations:
            print(f"{m.name:36s} {m.file:28s} {m.why}")
        return 0

    with tempfile.TemporaryDirectory(prefix="gearjax-mutation-") as tmp:
        copy = Path(tmp) / "repo"
        copy_repo(ROOT, copy)
        check_applicable(copy, mutations)
        where = subprocess.run(
            [sys.executable, "-c", "import gearjax; print(gearjax.__file__)"], cwd=copy,
            env=env_for(copy), capture_output=True, text=True, check=True,
        ).stdout.strip()
        if not where.startswith(str(copy)):
            raise SystemExit(f"the copy's gearjax is not the one imported ({where}); "
                             "cannot test mutations")

        rows = []
        for m in mutations:
            outcome, killer, elapsed, out = run_mutation(copy, m, args.workers, args.timeout,
                                                         args.tests)
            rows.append((m, outcome, killer, elapsed))
            print(f"{m.name:36s} {outcome:10s} {elapsed:7.1f} s  {killer or ''}", flush=True)
            if args.log_dir:
                args.log_dir.mkdir(parents=True, exist_ok=True)
                (args.log_dir / f"{m.name}.log").write_text(out)

        # Guard: the killing tests pass on the unmutated copy.
        killers = sorted({k for _, outcome, k, _ in rows if outcome == "killed"})
        guard_ok = True
        if killers:
            proc = subprocess.run(pytest_cmd(killers, args.workers), cwd=copy, env=env_for(copy),
                                  capture_output=True, text=True)
            guard_ok = proc.returncode == 0
            if not guard_ok:
                print(proc.stdout[-4000:] + proc.stderr[-2000:])
                print("GUARD FAILED: a killing test also fails without its mutation")

    table = ["| mutation | what it changes | outcome | first failing test | time |",
             "|---|---|---|---|---:|"]
    for m, outcome, killer, elapsed in rows:
        table.append(f"| `{m.name}` | {m.why} | {outcome} | `{killer or '-'}` | {elapsed:.0f} s |")
    print("\n".join(table))
    n_killed = sum(outcome == "killed" for _, outcome, _, _ in rows)
    print(f"\n{n_killed} of {len(rows)} mutations killed; killing tests pass unmutated: "
          f"{'yes' if guard_ok else 'NO'}")
    if args.report:
        args.report.write_text("\n".join(table) + "\n")
    return 0 if (n_killed == len(rows) and guard_ok) else 1


if __name__ == "__main__":
    sys.exit(main())
