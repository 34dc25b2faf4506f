"""The documentation site: every public name of `gearjax` is on an API page (rendered by
mkdocstrings from its docstring) and has a docstring written for it; every page is in the
navigation; `mkdocs build --strict` (warnings fail) builds the site."""

import ast
import dataclasses
import glob
import inspect
import os
import re
import subprocess
import sys

import gearjax

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")
API_PAGES = sorted(glob.glob(os.path.join(DOCS, "api", "*.md")))


def public_names():
    """`(name, module)` for every `from .module import name as name` of `gearjax/__init__.py`."""
    tree = ast.parse(inspect.getsource(gearjax))
    return [(a.name, node.module) for node in tree.body
            if isinstance(node, ast.ImportFrom) and node.level == 1
            for a in node.names if a.asname == a.name]


PUBLIC = public_names()


def own_doc(obj):
    """The docstring written for `obj` itself (not one inherited or generated), or None."""
    if inspect.isclass(obj):
        doc = obj.__dict__.get("__doc__")
        inherited = {getattr(base, "__doc__", None) for base in obj.__mro__[1:]}
        if dataclasses.is_dataclass(obj) and doc and doc.startswith(obj.__name__ + "("):
            return None  # dataclasses write "Name(signature)" when the class has none
        if doc in inherited:
            return None
    else:
        doc = getattr(obj, "__doc__", None)
        if isinstance(obj, property):
            doc = obj.fget.__doc__ if obj.fget is not None else doc
    doc = inspect.cleandoc(doc) if isinstance(doc, str) else None
    return doc or None


def attribute_doc(module, name):
    """The string literal after `name = ...` at the top level of `module` (griffe and
    mkdocstrings read it as the attribute's docstring)."""
    body = ast.parse(inspect.getsource(module)).body
    for node, following in zip(body, body[1:]):
        targets = node.targets if isinstance(node, ast.Assign) else (
            [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            if isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant) \
                    and isinstance(following.value.value, str):
                return inspect.cleandoc(following.value.value) or None
    return None


def members(cls, public_classes):
    """Public methods and properties that gearjax's own classes in `cls`'s MRO define; an
    override of a public base class's member (an interface such as `AbstractGearModel`'s) is
    documented there."""
    interface = {name for base in cls.__mro__[1:] if base in public_classes
                 for name in base.__dict__}
    out = []
    for klass in cls.__mro__:
        if not (getattr(klass, "__module__", "") or "").startswith("gearjax"):
            continue
        for name, value in klass.__dict__.items():
            if name.startswith("_") or (klass is cls and name in interface):
                continue
            if isinstance(value, (staticmethod, classmethod)):
                out.append((f"{klass.__name__}.{name}", value.__func__))
            elif isinstance(value, property) or inspect.isfunction(value):
                out.append((f"{klass.__name__}.{name}", value))
    return out


def _documented_on_api_pages():
    names = []
    for page in API_PAGES:
        with open(page, encoding="utf-8") as f:
            names += re.findall(r"^::: gearjax\.(\w+)\s*$", f.read(), flags=re.M)
    return names


def test_api_pages_cover_the_whole_namespace():
    # A name imported into gearjax/__init__.py without `as name` would be public but unlisted.
    listed = {name for name, _ in PUBLIC}
    namespace = {name for name, obj in vars(gearjax).items()
                 if not name.startswith("_") and not inspect.ismodule(obj)}
    assert listed == namespace
    on_pages = _documented_on_api_pages()
    assert len(on_pages) == len(set(on_pages)), "a name is on two API pages"
    missing = sorted(namespace - set(on_pages))
    assert not missing, f"public names on no page of docs/api/ (add `::: gearjax.NAME`): {missing}"
    assert not set(on_pages) - namespace, "docs/api/ documents a name gearjax does not export"


def _docstring(name, module):
    obj = getattr(gearjax, name)
    if inspect.isclass(obj) or callable(obj):
        return own_doc(obj)
    return attribute_doc(sys.modules[f"gearjax.{module}"], name)


def test_every_public_name_has_a_docstring():
    missing = [name for name, module in PUBLIC
               if not (doc := _docstring(name, module)) or len(doc.split()) < 3]
    assert not missing, f"public names without a docstring: {missing}"


def test_every_public_method_and_property_has_a_docstring():
    classes = {obj for obj in (getattr(gearjax, n) for n, _ in PUBLIC) if inspect.isclass(obj)}
    missing = sorted({label for cls in classes for label, value in members(cls, classes)
                      if not own_doc(value)})
    assert not missing, f"public members without a docstring: {missing}"


def test_the_docstring_check_can_fail():
    # Generated or inherited docstrings do not count as written ones.
    @dataclasses.dataclass
    class Plain:
        x: int

    class Child(Plain):
        pass

    class Documented:
        """Written for it."""

        @property
        def bare(self):
            return 1

    def function():
        pass

    assert own_doc(Plain) is None
    assert own_doc(Child) is None
    assert own_doc(function) is None
    assert own_doc(Documented.__dict__["bare"]) is None
    assert own_doc(Documented) == "Written for it."


def _nav_pages():
    # mkdocs.yml's nav, read as text: every "- Title: page" or "- page" entry.
    with open(os.path.join(ROOT, "mkdocs.yml"), encoding="utf-8") as f:
        text = f.read()
    nav = text[text.index("\nnav:"):]
    return set(re.findall(r"^\s*- (?:[^:\n]+: )?(\S+\.(?:md|ipynb))\s*$", nav, flags=re.M))


def test_every_page_and_notebook_is_in_the_index_and_the_navigation():
    pages = sorted(p for p in os.listdir(DOCS) if p.endswith(".md") and p != "README.md")
    with open(os.path.join(DOCS, "README.md"), encoding="utf-8") as f:
        index = f.read()
    missing = [p for p in pages if f"]({p})" not in index]
    assert not missing, f"docs/README.md does not link {missing}"
    notebooks = sorted("notebooks/" + os.path.basename(p)
                       for p in glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))
    api = sorted("api/" + os.path.basename(p) for p in API_PAGES)
    expected = {"README.md", *pages, *notebooks, *api}
    assert _nav_pages() == expected, "mkdocs.yml's nav differs from the pages in docs/"
    # docs/notebooks is a link to ../notebooks, so the site renders the stored notebooks.
    assert os.path.realpath(os.path.join(DOCS, "notebooks")) == os.path.join(ROOT, "notebooks")


def test_the_site_builds_strictly(tmp_path):
    # mkdocs build --strict: a broken link, a page outside the nav's files, or a docstring
    # mkdocstrings cannot render is a warning and fails the build. Measured 11 s on 2 cores.
    site = tmp_path / "site"
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                          str(site)], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-4000:]
    assert "WARNING" not in out.stderr, out.stderr[-4000:]
    # The API reference holds the rendered docstrings, the notebooks their stored figures.
    with open(site / "api" / "sweeps" / "index.html", encoding="utf-8") as f:
        sweeps = f.read()
    assert 'id="gearjax.sweep"' in sweeps and "Arguments:" in sweeps
    with open(site / "notebooks" / "sweeps_and_regime_maps" / "index.html",
              encoding="utf-8") as f:
        notebook = f.read()
    assert re.search(r'<img [^>]*src="data:image/png;base64', notebook), "no stored figure"
