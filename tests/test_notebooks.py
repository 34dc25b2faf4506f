"""The notebooks: stored as notebooks/make_notebooks.py writes them, with their outputs (figures
included), and each one executes at a small size (GEARJAX_SMALL=1) in a fresh Jupyter kernel
with nbclient, the executor that wrote the stored outputs."""

import glob
import importlib.util
import json
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))


def _load_generator():
    spec = importlib.util.spec_from_file_location(
        "make_notebooks", os.path.join(ROOT, "notebooks", "make_notebooks.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MAKE = _load_generator()


def _read(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def _sources(nb):
    return [(c["cell_type"], c.get("id"), "".join(c["source"])) for c in nb["cells"]]


def test_the_stored_notebooks_are_the_generators():
    assert sorted(os.path.basename(p) for p in NOTEBOOKS) == sorted(MAKE.NOTEBOOKS)
    stale = [os.path.basename(p) for p in NOTEBOOKS
             if _sources(_read(p)) != _sources(MAKE.notebook(os.path.basename(p)))]
    assert not stale, f"{stale}: run python notebooks/make_notebooks.py --execute"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_the_stored_notebook_carries_its_outputs(path):
    nb = _read(path)
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    # Executed top to bottom in one kernel, no cell failed.
    assert [c["execution_count"] for c in code] == list(range(1, len(code) + 1))
    errors = [o for c in code for o in c["outputs"] if o["output_type"] == "error"]
    assert not errors, errors[0]["ename"] if errors else None
    # Every cell that draws stores its figure as a PNG.
    for c in code:
        source = "".join(c["source"])
        if "plt.show()" in source or "plt.subplots(" in source:
            kinds = {k for o in c["outputs"] for k in o.get("data", {})}
            assert "image/png" in kinds, source.splitlines()[0]
    # Small enough to browse (PNG figures at 72 dpi).
    assert os.path.getsize(path) < 2_000_000


# Executing a notebook, even small, takes 20-80 s (measured on 2 cores): they run in the slow
# suite (CI runs it); the default run checks the stored notebooks and their outputs.
@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=os.path.basename)
def test_notebook_runs_small(path, tmp_path, monkeypatch):
    # The kernel inherits this environment: the small size, and this checkout's gearjax.
    monkeypatch.setenv("GEARJAX_SMALL", "1")
    monkeypatch.setenv("PYTHONPATH", ROOT)
    nb = MAKE.execute(MAKE.notebook(os.path.basename(path)), str(tmp_path), timeout=900)
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(c["execution_count"] is not None for c in code)
    assert not [o for c in code for o in c["outputs"] if o["output_type"] == "error"]
