"""The README's Python blocks run as written: top to bottom, concatenated, in one fresh process.

The sizes are the real ones in the README; the test runs the blocks with every integer literal
of 100 or more replaced by `SMALL` (the rule the README states), nothing else changed. The
whole README is a slow test (one compilation per entry point it shows); the default run checks
that every name a block uses is defined by a block above it, and runs the quick start.
"""

import ast
import builtins
import io
import os
import re
import subprocess
import sys
import tokenize

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = os.path.join(ROOT, "README.md")
SMALL = 16  # every integer literal >= 100 in the README's code becomes this (README says so)


def python_blocks(path=README):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    return re.findall(r"^```python\n(.*?)^```\s*$", text, flags=re.S | re.M)


def shrink(code, small=SMALL):
    """`code` with every integer literal of 100 or more (a NUMBER token of digits only, not in a
    comment or string) replaced by `small`."""
    lines = code.splitlines(keepends=True)
    hits = [tok for tok in tokenize.generate_tokens(io.StringIO(code).readline)
            if tok.type == tokenize.NUMBER and re.fullmatch(r"[0-9_]+", tok.string)
            and int(tok.string) >= 100]
    for tok in reversed(hits):  # right to left, so earlier positions stay valid
        (row, col), (_, end) = tok.start, tok.end
        lines[row - 1] = lines[row - 1][:col] + str(small) + lines[row - 1][end:]
    return "".join(lines)


def _bound(node):
    """Names a statement binds at module level (assignments, imports, defs, loop targets)."""
    names = set()
    for sub in ast.walk(node):
        if isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Store):
            names.add(sub.id)
        elif isinstance(sub, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in sub.names}
        elif isinstance(sub, (ast.FunctionDef, ast.ClassDef)):
            names.add(sub.name)
    return names


def _used(node):
    """Names a module-level statement reads, less the arguments and locals of the functions it
    defines and the targets of its comprehensions."""
    local = set()
    for sub in ast.walk(node):
        if isinstance(sub, (ast.FunctionDef, ast.Lambda)):
            args = sub.args
            local |= {a.arg for a in [*args.posonlyargs, *args.args, *args.kwonlyargs,
                                      *filter(None, [args.vararg, args.kwarg])]}
            body = sub.body if isinstance(sub.body, list) else [sub.body]
            local |= {n for b in body for n in _bound(b)}
        elif isinstance(sub, ast.comprehension):
            local |= _bound(sub.target)
    return {sub.id for sub in ast.walk(node)
            if isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Load)} - local


def undefined_names(code):
    """`(line, name)` for each name read before any statement above it binds it."""
    bound, missing = set(dir(builtins)), []
    for stmt in ast.parse(code).body:
        missing += [(stmt.lineno, n) for n in sorted(_used(stmt) - bound)]
        bound |= _bound(stmt)
    return missing


def test_the_readme_has_blocks_and_the_rule_is_what_it_says():
    blocks = python_blocks()
    assert len(blocks) >= 8
    assert shrink("f(300, n=1000, x=1.5, T1=200.0, k=1e-9, z=17)  # 300 in a comment\n") == \
        "f(16, n=16, x=1.5, T1=200.0, k=1e-9, z=17)  # 300 in a comment\n"
    with open(README, encoding="utf-8") as f:
        assert re.search(rf"of 100 or more replaced by\s+{SMALL}\b", f.read())


def test_every_name_a_block_uses_is_defined_above_it():
    code = "\n".join(python_blocks())
    assert not undefined_names(code), undefined_names(code)
    # The check can fail: the README's old snippets read names no block defined.
    assert [n for _, n in undefined_names("import numpy as np\nres = f(np.ones(2), nus)\n"
                                          "def g(y):\n    return y + h\n")] == ["f", "nus", "h"]


def _run(code, tmp_path, timeout):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=ROOT,
               GEARJAX_CACHE_DIR=str(tmp_path / "jax_cache"))
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-4000:]
    return out


def test_the_quick_start_runs(tmp_path):
    # The first Python block alone, small: the first figure is written.
    _run(shrink(python_blocks()[0]), tmp_path, timeout=600)
    assert (tmp_path / "poincare_fig1.png").stat().st_size > 10_000


@pytest.mark.slow
def test_the_whole_readme_runs(tmp_path):
    _run(shrink("\n".join(python_blocks())), tmp_path, timeout=1800)
    for written in ("poincare_fig1.png", "te.csv", "sweep_ckpt"):
        assert (tmp_path / written).exists(), written
