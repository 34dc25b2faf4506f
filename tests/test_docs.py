"""docs/api.md is what docs/make_api.py makes of the current docstrings; none is missing."""

import dataclasses
import importlib.util
import inspect
import os

import gearjax

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load_make_api():
    spec = importlib.util.spec_from_file_location("make_api",
                                                  os.path.join(ROOT, "docs", "make_api.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MAKE_API = _load_make_api()
PUBLIC = MAKE_API.public_names(gearjax)


def test_api_md_is_up_to_date():
    with open(MAKE_API.API_MD, encoding="utf-8") as f:
        current = f.read()
    assert current == MAKE_API.render(gearjax), (
        "docs/api.md is out of date with the docstrings: run python docs/make_api.py")


def test_api_md_covers_the_whole_namespace():
    # A name imported into gearjax/__init__.py without `as name` would be public but unlisted.
    listed = {name for name, _ in PUBLIC}
    namespace = {name for name, obj in vars(gearjax).items()
                 if not name.startswith("_") and not inspect.ismodule(obj)}
    assert listed == namespace
    text = MAKE_API.render(gearjax)
    for name in listed:
        assert f"### `gearjax.{name}`" in text


def _docstring(name, module):
    obj = getattr(gearjax, name)
    if inspect.isclass(obj) or callable(obj):
        return MAKE_API.own_doc(obj)
    return MAKE_API.attribute_doc(importlib.import_module(f"gearjax.{module}"), name)


def test_every_public_name_has_a_docstring():
    missing = [name for name, module in PUBLIC
               if not (doc := _docstring(name, module)) or len(doc.split()) < 3]
    assert not missing, f"public names without a docstring: {missing}"


def test_every_public_method_and_property_has_a_docstring():
    classes = {obj for obj in (getattr(gearjax, n) for n, _ in PUBLIC) if inspect.isclass(obj)}
    missing = [f"{cls.__name__}.{member}" for cls in classes
               for member, value, _ in MAKE_API._members(cls, classes)
               if not MAKE_API.own_doc(value)]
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

    assert MAKE_API.own_doc(Plain) is None
    assert MAKE_API.own_doc(Child) is None
    assert MAKE_API.own_doc(function) is None
    assert MAKE_API.own_doc(Documented.__dict__["bare"]) is None
    assert MAKE_API.own_doc(Documented) == "Written for it."


def test_docs_index_lists_every_page():
    docs = os.path.join(ROOT, "docs")
    with open(os.path.join(docs, "README.md"), encoding="utf-8") as f:
        index = f.read()
    pages = sorted(p for p in os.listdir(docs) if p.endswith(".md") and p != "README.md")
    assert "api.md" in pages
    missing = [p for p in pages if f"]({p})" not in index]
    assert not missing, f"docs/README.md does not link {missing}"
