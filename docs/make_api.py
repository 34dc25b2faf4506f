"""Write `docs/api.md` from the docstrings of the public API (the names of `gearjax/__init__.py`).

    python docs/make_api.py           # rewrite docs/api.md
    python docs/make_api.py --check   # exit 1 if docs/api.md is out of date

Standard library only (`inspect`, `ast`). A public name is one re-exported in `__init__.py` as
`from ._module import name as name`; it is listed under the first line of its module's docstring,
in the order of `__init__.py`. Functions get their signature and docstring; classes their
constructor signature, docstring, enum members, and the public methods and properties defined in
gearjax (those of a public gearjax base class are listed under that class); a constant its type
and the string literal that follows its assignment in the source (an attribute docstring).
`tests/test_docs.py` fails when `docs/api.md` is out of date or a docstring is missing.
"""

import argparse
import ast
import enum
import importlib
import inspect
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
API_MD = os.path.join(HERE, "api.md")
PACKAGE = "gearjax"
WIDTH = 100

HEADER = """# API reference

Generated from the docstrings by `python docs/make_api.py`; do not edit by hand
(`tests/test_docs.py` fails when this file is out of date). Everything here is importable as
`gearjax.<name>` (`import gearjax as gj`). Index of the other pages: [README.md](README.md).
"""


def public_names(package) -> list[tuple[str, str]]:
    """`(name, module)` for every `from .module import name as name` of the package's
    `__init__.py`, in source order (`module` relative to the package, e.g. `_sweep`)."""
    tree = ast.parse(inspect.getsource(package))
    names = []
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            names += [(a.name, node.module) for a in node.names if a.asname == a.name]
    return names


def _is_gearjax(obj) -> bool:
    return (getattr(obj, "__module__", None) or "").split(".")[0] == PACKAGE


def own_doc(obj) -> str | None:
    """The docstring written for `obj` itself (not one inherited or generated), cleaned."""
    if inspect.isclass(obj):
        doc = obj.__dict__.get("__doc__")
        inherited = {getattr(base, "__doc__", None) for base in obj.__mro__[1:]}
        if not doc or doc in inherited or (dataclass_doc := _dataclass_doc(obj)) and \
                doc == dataclass_doc:
            return None
    else:
        doc = getattr(obj, "__doc__", None)
        if isinstance(obj, property):
            doc = obj.fget.__doc__ if obj.fget is not None else doc
    doc = inspect.cleandoc(doc) if isinstance(doc, str) else None
    return doc or None


def _dataclass_doc(cls):
    # dataclasses set __doc__ to "Name(signature)" when the class has none.
    try:
        return cls.__name__ + str(inspect.signature(cls)).replace(" -> None", "")
    except (TypeError, ValueError):
        return None


def attribute_doc(module, name) -> str | None:
    """The string literal after `name = ...` at the top level of `module` (attribute docstring)."""
    body = ast.parse(inspect.getsource(module)).body
    for node, following in zip(body, body[1:]):
        targets = node.targets if isinstance(node, ast.Assign) else (
            [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            if isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant) \
                    and isinstance(following.value.value, str):
                return inspect.cleandoc(following.value.value) or None
    return None


class _Shown:
    """A default value shown by name (a public object) instead of by its repr."""

    def __init__(self, text):
        self.text = text

    def __repr__(self):
        return self.text


_QUALIFIED = re.compile(r"\b(?:[A-Za-z_]\w*\.)+([A-Za-z_]\w*)")


def _annotation(annotation) -> str:
    # `gearjax._sweep.SweepResult` -> `SweepResult`; `collections.abc.Sequence` -> `Sequence`.
    return _QUALIFIED.sub(r"\1", inspect.formatannotation(annotation))


def format_signature(name, func, public, *, skip_self=False) -> str:
    """`name(arg, ..., *, kw=default) -> ret`, one parameter a line when too long."""
    sig = inspect.signature(func)
    params = list(sig.parameters.values())
    if skip_self and params and params[0].name in ("self", "cls"):
        params = params[1:]
    parts, star_done = [], False
    for i, p in enumerate(params):
        if p.kind == p.KEYWORD_ONLY and not star_done:
            parts.append("*")
            star_done = True
        if p.kind == p.VAR_POSITIONAL:
            star_done = True
        text = ("*" if p.kind == p.VAR_POSITIONAL else "**" if p.kind == p.VAR_KEYWORD
                else "") + p.name
        if p.annotation is not p.empty:
            text += ": " + _annotation(p.annotation)
        if p.default is not p.empty:
            shown = next((n for n, o in public.items() if o is p.default), None)
            value = repr(_Shown(shown)) if shown else repr(p.default)
            text += (" = " if p.annotation is not p.empty else "=") + value
        parts.append(text)
        if p.kind == p.POSITIONAL_ONLY and (i + 1 == len(params)
                                           or params[i + 1].kind != p.POSITIONAL_ONLY):
            parts.append("/")
    ret = ""
    if sig.return_annotation is not sig.empty and sig.return_annotation is not None:
        ret = " -> " + _annotation(sig.return_annotation)
    one_line = f"{name}({', '.join(parts)}){ret}"
    if len(one_line) <= WIDTH:
        return one_line
    return f"{name}(\n" + "".join(f"    {p},\n" for p in parts) + f"){ret}"


def _members(cls, public_classes):
    """Public methods and properties of `cls` defined in gearjax classes of its MRO that are
    not public themselves; a public base class documents its members (and their overrides,
    the implementations of an interface such as `AbstractGearModel`) under its own name."""
    seen = {name for base in cls.__mro__[1:] if base in public_classes for name in base.__dict__}
    out = []
    for klass in cls.__mro__:
        if not _is_gearjax(klass) or (klass is not cls and klass in public_classes):
            continue
        for name, value in klass.__dict__.items():
            if name.startswith("_") or name in seen:
                continue
            seen.add(name)
            if isinstance(value, (staticmethod, classmethod)):
                out.append((name, value.__func__, type(value).__name__))
            elif isinstance(value, property):
                out.append((name, value, "property"))
            elif inspect.isfunction(value):
                abstract = getattr(value, "__isabstractmethod__", False)
                out.append((name, value, "abstract method" if abstract else "method"))
    return out


def _constructor_shown(cls) -> bool:
    if issubclass(cls, (enum.Enum, BaseException)) or inspect.isabstract(cls):
        return False
    return any("__init__" in k.__dict__ for k in cls.__mro__ if _is_gearjax(k))


def render_class(name, cls, public) -> list[str]:
    public_classes = {o for o in public.values() if inspect.isclass(o)}
    lines = [f"### `{PACKAGE}.{name}`", ""]
    signature = format_signature(name, cls, public) if _constructor_shown(cls) else name
    lines += ["```python", f"class {signature}", "```", ""]
    bases = [b for b in cls.__mro__[1:] if b in public_classes]
    if bases:
        lines += ["Bases: " + ", ".join(f"`{PACKAGE}.{b.__name__}`" for b in bases)
                  + " (their members apply).", ""]
    lines += [own_doc(cls) or "", ""]
    if issubclass(cls, enum.Enum):
        lines += ["Members: " + ", ".join(f"`{m.name}` = {m.value!r}" for m in cls) + ".", ""]
    for member, value, kind in _members(cls, public_classes):
        if kind == "property":
            title = f"`{name}.{member}` (property)"
        else:
            sig = format_signature(f"{name}.{member}", value, public,
                                   skip_self=kind != "staticmethod")
            title = f"`{sig}`" if "\n" not in sig else f"`{name}.{member}(...)`"
            if kind != "method":
                title += f" ({kind})"
        lines += [f"#### {title}", "", own_doc(value) or "*(no docstring)*", ""]
    return lines


def render_function(name, func, public) -> list[str]:
    return [f"### `{PACKAGE}.{name}`", "", "```python",
            format_signature(name, func, public), "```", "", own_doc(func) or "", ""]


def render_constant(name, value, module) -> list[str]:
    size = f", {len(value)} items" if hasattr(value, "__len__") else ""
    return [f"### `{PACKAGE}.{name}`", "", f"A `{type(value).__name__}`{size}.", "",
            attribute_doc(module, name) or "", ""]


def render(package=None) -> str:
    """The text of `docs/api.md`."""
    package = package or importlib.import_module(PACKAGE)
    names = public_names(package)
    public = {n: getattr(package, n) for n, _ in names}
    groups: dict[str, list[str]] = {}
    for name, module in names:
        groups.setdefault(module, []).append(name)
    modules = {m: importlib.import_module(f"{PACKAGE}.{m}") for m in groups}
    titles = {m: " ".join((inspect.getdoc(mod) or m).split("\n\n")[0].split()).rstrip(".")
              for m, mod in modules.items()}
    lines = [HEADER, "## Index", ""]
    for module_name, members in groups.items():
        # GitHub's heading anchors: lower case, punctuation other than `-` and `_` dropped.
        links = ", ".join(f"[`{n}`](#{PACKAGE}{n.lower()})" for n in members)
        lines.append(f"- {titles[module_name]}: {links}")
    lines.append("")
    for module_name, members in groups.items():
        module = modules[module_name]
        path = os.path.relpath(module.__file__, ROOT).replace(os.sep, "/")
        lines += [f"## {titles[module_name]}", "", f"Source: [`{path}`](../{path}).", ""]
        for name in members:
            obj = public[name]
            if inspect.isclass(obj):
                lines += render_class(name, obj, public)
            elif callable(obj):
                lines += render_function(name, obj, public)
            else:
                lines += render_constant(name, obj, module)
    text = "\n".join(lines)
    return re.sub(r"\n{3,}", "\n\n", text).rstrip() + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if api.md is out of date")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        with open(API_MD, encoding="utf-8") as f:
            current = f.read()
        if current != text:
            print(f"{API_MD} is out of date: run python docs/make_api.py", file=sys.stderr)
            return 1
        return 0
    with open(API_MD, "w", encoding="utf-8") as f:
        f.write(text)
    print(f"wrote {API_MD}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, ROOT)
    sys.exit(main())
