"""The architecture the package layout shows, checked on the source text.

Every module of :mod:`flightmfsmc` is parsed with :mod:`ast` (nothing is
imported), so these tests see every import the code can execute: module-level
ones and those inside functions.  Only the bodies of ``if TYPE_CHECKING:``
blocks are left out, since they never run.

The oracle is the source itself, read independently of the package's own code:
the tests state three rules of the layout and fail naming each place that
breaks one.

* **No import cycle** between package modules.  ``from . import x`` imports the
  submodule ``pkg.x`` (not the package ``__init__``) when ``x`` is a submodule;
  ``from .mod import name`` imports ``pkg.mod``.  The package ``__init__`` may
  re-export names as long as no package module imports it back.
* **No private name across modules**: no ``from X import _name`` and no
  ``X._name`` attribute use where ``X`` is another package module.
* **An honest ``__all__``** in every module: present, and naming only names
  the module defines (or imports).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

import flightmfsmc

PKG = "flightmfsmc"
ROOT = Path(flightmfsmc.__file__).resolve().parent

# Modules exempt from the private-name and __all__ rules only (paths relative to the package), each with its
# reason.  An entry covers the module's own problems and the use of its private names by other modules.  The
# import-cycle rule has no exemptions, and test_allowlist_entries_are_still_needed fails on a stale entry.
PRIVATE_AND_ALL_ALLOWLIST = set()    # modules exempt from the private-name and __all__ rules: none


# ---------------------------------------------------------------------------------------------------------------
# reading the package

def module_files(root=ROOT, pkg=PKG):
    """Map every module name of the package under ``root`` to its source file.

    Parameters
    ----------
    root : Path
        Directory of the package.
    pkg : str
        Its import name.

    Returns
    -------
    dict of str to Path
        ``"pkg.sub.mod"`` for ``pkg/sub/mod.py``; a package ``__init__.py`` is named after the package.
    """
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join([pkg, *parts])] = path
    return out


def _is_type_checking(test):
    """Whether an ``if`` test is ``TYPE_CHECKING`` or ``typing.TYPE_CHECKING``."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def walk_runtime(tree):
    """Every node of ``tree`` except those inside the body of an ``if TYPE_CHECKING:`` block.

    Parameters
    ----------
    tree : ast.AST

    Yields
    ------
    ast.AST
    """
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _package_of(module, is_package):
    """The package a relative import of ``module`` is relative to (level 1)."""
    return module if is_package else module.rpartition(".")[0]


def resolve_from(module, is_package, node):
    """The absolute module name an ``ast.ImportFrom`` of ``module`` imports from.

    Parameters
    ----------
    module : str
        The importing module.
    is_package : bool
        Whether ``module`` is a package ``__init__`` (relative imports then start at the package itself).
    node : ast.ImportFrom

    Returns
    -------
    str
    """
    if not node.level:
        return node.module
    base = _package_of(module, is_package).split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imported_modules(module, is_package, tree, modules):
    """The package modules that ``module`` imports, each with the line of its first import.

    Parameters
    ----------
    module : str
    is_package : bool
    tree : ast.Module
    modules : collection of str
        Every module name of the package.

    Returns
    -------
    dict of str to int
        ``from X import y`` counts as importing ``X.y`` when that is a module, else ``X``.  Importing a module
        also imports each package that holds it, except those that hold ``module`` itself (their ``__init__``
        has run already), so the top-level ``__init__`` counts only when named.
    """
    out = {}

    def add(name, line):
        if name not in modules:
            return
        if name != module:
            out.setdefault(name, line)
        parts = name.split(".")
        # importing pkg.sub.mod runs pkg.sub's __init__ first, unless the importer lies inside pkg.sub (then it
        # has run already); so the top-level __init__ is never imported this way
        for i in range(1, len(parts)):
            target = ".".join(parts[:i])
            if target in modules and target != module and not module.startswith(target + "."):
                out.setdefault(target, line)

    for node in walk_runtime(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            src = resolve_from(module, is_package, node)
            for alias in node.names:
                sub = f"{src}.{alias.name}"
                add(sub if sub in modules else src, node.lineno)
    return out


def parse_package(root=ROOT, pkg=PKG):
    """Parse every module of the package.

    Returns
    -------
    dict of str to (ast.Module, bool, Path)
        Per module name: its tree, whether it is a package ``__init__``, and its file.
    """
    out = {}
    for name, path in module_files(root, pkg).items():
        out[name] = (ast.parse(path.read_text(encoding="utf-8"), str(path)), path.name == "__init__.py", path)
    return out


def import_graph(parsed):
    """``{module: {imported module: line}}`` over the parsed package."""
    return {name: imported_modules(name, is_pkg, tree, parsed) for name, (tree, is_pkg, _) in parsed.items()}


def cycles(graph):
    """The strongly connected components of ``graph`` that hold a cycle, each as one cycle through it.

    Parameters
    ----------
    graph : dict of str to collection of str

    Returns
    -------
    list of (list of str, list of str)
        Per component: its modules (sorted) and a closed path ``[a, b, ..., a]`` of imports (a shortest cycle
        through its first module), so that a failure names the imports to break.
    """
    index, low, on_stack, stack, comps = {}, {}, set(), [], []
    counter = [0]

    def strongconnect(v):      # Tarjan; the package is small enough for recursion
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    out = []
    for comp in comps:
        if len(comp) == 1 and comp[0] not in graph.get(comp[0], ()):
            continue
        start, members = comp[0], set(comp)
        prev, frontier, path = {start: None}, [start], None    # breadth first, back to start inside the component
        while path is None:
            nxt = []
            for v in frontier:
                back = [w for w in sorted(graph[v]) if w == start]
                if back:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    path = path[::-1] + [start]
                    break
                for w in sorted(graph[v]):
                    if w in members and w not in prev:
                        prev[w] = v
                        nxt.append(w)
            frontier = nxt
        out.append((comp, path))
    return out


def _module_bindings(tree, module, is_package, modules):
    """Names that refer to a package module inside ``tree``: ``{local name: module name}``."""
    out = {}
    for node in walk_runtime(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == PKG:
                    if alias.asname:
                        out[alias.asname] = alias.name
                    else:
                        out[alias.name.split(".")[0]] = PKG
        elif isinstance(node, ast.ImportFrom):
            src = resolve_from(module, is_package, node)
            for alias in node.names:
                sub = f"{src}.{alias.name}"
                if sub in modules:
                    out[alias.asname or alias.name] = sub
    return out


def _dotted(node):
    """``"a.b.c"`` for a ``Name``/``Attribute`` chain, else ``None``."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join([node.id, *parts[::-1]])


def _private(name):
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_uses(parsed):
    """Every use of another package module's private name.

    Returns
    -------
    list of (Path, int, str, str)
        ``(file, line, X, _name)`` per ``from X import _name`` and per ``X._name`` attribute, ``X`` another
        package module.
    """
    out = []
    for name, (tree, is_pkg, path) in parsed.items():
        bound = _module_bindings(tree, name, is_pkg, parsed)
        for node in walk_runtime(tree):
            if isinstance(node, ast.ImportFrom):
                src = resolve_from(name, is_pkg, node)
                if src not in parsed:
                    continue
                for alias in node.names:
                    if _private(alias.name) and src != name:
                        out.append((path, node.lineno, src, alias.name))
            elif isinstance(node, ast.Attribute) and _private(node.attr):
                dotted = _dotted(node.value)
                if dotted is None:
                    continue
                head, _, rest = dotted.partition(".")
                if head not in bound:
                    continue
                target = bound[head] + ("." + rest if rest else "")
                if target in parsed and target != name:
                    out.append((path, node.lineno, target, node.attr))
    return out


def _targets(node):
    """Names bound by an assignment target."""
    if isinstance(node, ast.Name):
        yield node.id
    elif isinstance(node, (ast.Tuple, ast.List)):
        for elt in node.elts:
            yield from _targets(elt)
    elif isinstance(node, ast.Starred):
        yield from _targets(node.value)


def module_level_names(tree):
    """Names a module binds at module level (in ``if``/``try``/``with``/``for`` blocks too, not in functions).

    Parameters
    ----------
    tree : ast.Module

    Returns
    -------
    set of str
    """
    names = set()
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
            continue
        if isinstance(node, ast.Assign):
            for t in node.targets:
                names.update(_targets(t))
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            names.update(_targets(node.target))
        elif isinstance(node, (ast.For, ast.AsyncFor)):
            names.update(_targets(node.target))
        elif isinstance(node, (ast.With, ast.AsyncWith)):
            for item in node.items:
                if item.optional_vars is not None:
                    names.update(_targets(item.optional_vars))
        elif isinstance(node, ast.Import):
            names.update(a.asname or a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.update(a.asname or a.name for a in node.names)
        for field in ("body", "orelse", "finalbody", "handlers"):
            stack.extend(getattr(node, field, ()) or ())
    return names


def declared_all(tree):
    """The names ``__all__`` lists (assignments and ``+=`` of literal lists or tuples), or ``None`` without one.

    Raises
    ------
    ValueError
        ``__all__`` is not built from literal strings.
    """
    out = None
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            value, out = node.value, []
        elif isinstance(node, ast.AugAssign) and isinstance(node.target, ast.Name) and node.target.id == "__all__":
            value = node.value
            out = out or []
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.target.id == "__all__":
            value, out = node.value, []
        else:
            continue
        if not isinstance(value, (ast.List, ast.Tuple)) or not all(
                isinstance(e, ast.Constant) and isinstance(e.value, str) for e in value.elts):
            raise ValueError(f"line {node.lineno}: __all__ must be a literal list of strings")
        out += [e.value for e in value.elts]
    return out


def lazy_names(tree):
    """Names a module serves from a module-level ``__getattr__`` (PEP 562: imported on first use), read as the
    string constants that function compares its argument with; :func:`test_lazy_public_names_resolve` checks
    that each one of ``__all__`` really resolves.

    Returns
    -------
    set of str
    """
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
            return {c.value for c in ast.walk(node) if isinstance(c, ast.Constant) and isinstance(c.value, str)
                    and c.value.isidentifier()}
    return set()


def all_problems(parsed):
    """Modules without ``__all__`` or whose ``__all__`` lists a name they do not define.

    Returns
    -------
    list of str
    """
    out = []
    for name, (tree, _, path) in parsed.items():
        try:
            listed = declared_all(tree)
        except ValueError as exc:
            out.append(f"{path}: {exc}")
            continue
        if listed is None:
            out.append(f"{path}: no __all__")
            continue
        missing = sorted(set(listed) - module_level_names(tree) - lazy_names(tree))
        if missing:
            out.append(f"{path}: __all__ lists undefined {', '.join(missing)}")
        dup = sorted({n for n in listed if listed.count(n) > 1})
        if dup:
            out.append(f"{path}: __all__ lists twice {', '.join(dup)}")
    return out


def _allowed_file(path, allow=PRIVATE_AND_ALL_ALLOWLIST):
    return any(Path(path) == ROOT / p for p in allow)


def _allowed_private(use, parsed, allow=PRIVATE_AND_ALL_ALLOWLIST):
    path, _, target, _ = use
    return _allowed_file(path, allow) or _allowed_file(parsed[target][2], allow)


# ---------------------------------------------------------------------------------------------------------------
# the rules on the package

@pytest.fixture(scope="module")
def parsed():
    return parse_package()


def test_package_modules_are_all_read(parsed):
    # oracle: the file system; a module the walk missed would escape every rule below
    assert len(parsed) == len(list(ROOT.rglob("*.py")))
    assert {"flightmfsmc", "flightmfsmc.scenario", "flightmfsmc.plants", "flightmfsmc.plants.linear",
            "flightmfsmc.controllers.lqr"} <= set(parsed)


def test_no_import_cycle(parsed):
    graph = import_graph(parsed)
    found = cycles(graph)
    lines = []
    for comp, cyc in found:
        hops = [f"{a} -> {b} (line {graph[a][b]})" for a, b in zip(cyc, cyc[1:])]
        lines.append(f"{len(comp)} modules import each other ({', '.join(comp)}); one cycle: " + "; ".join(hops))
    assert not found, "\n".join(lines)


def test_no_module_imports_the_package_init(parsed):
    # re-exports in flightmfsmc/__init__ are fine only while nothing imports it back
    graph = import_graph(parsed)
    back = [f"{m} (line {graph[m][PKG]})" for m in graph if PKG in graph[m]]
    assert not back, "import the defining module instead of the package: " + ", ".join(back)


def test_no_private_name_across_modules(parsed):
    bad = [f"{path}:{line}: {target}.{attr}" for path, line, target, attr in private_uses(parsed)
           if not _allowed_private((path, line, target, attr), parsed)]
    assert not bad, "private names used across modules (make them public and list them in __all__):\n" + \
        "\n".join(bad)


def test_every_module_has_an_honest_all(parsed):
    bad = [p for p in all_problems(parsed) if not _allowed_file(p.split(":", 1)[0])]
    assert not bad, "\n".join(bad)


def test_lazy_public_names_resolve(parsed):
    """Every name of ``__all__`` that a module serves lazily (its ``__getattr__``) is there when asked for, and an
    unknown name is an AttributeError.  Oracle: importlib and getattr on the package itself."""
    import importlib

    lazy = {name: lazy_names(tree) & set(declared_all(tree) or ()) for name, (tree, _, _) in parsed.items()}
    lazy = {k: v for k, v in lazy.items() if v}
    assert lazy, "no module serves a name lazily: the rule is not exercised"
    for mod, names in lazy.items():
        m = importlib.import_module(mod)
        for n in names:
            assert getattr(m, n) is not None, (mod, n)
        with pytest.raises(AttributeError):
            getattr(m, "no_such_name_xyz")


def test_allowlist_entries_are_still_needed(parsed):
    # an entry whose module now obeys the rules is to be removed, so the list cannot outlive its reason
    stale = [p for p in PRIVATE_AND_ALL_ALLOWLIST
             if not any(_allowed_private(u, parsed, {p}) for u in private_uses(parsed))
             and not any(_allowed_file(q.split(":", 1)[0], {p}) for q in all_problems(parsed))]
    assert not stale, f"remove from PRIVATE_AND_ALL_ALLOWLIST: {stale}"


# ---------------------------------------------------------------------------------------------------------------
# the checks on small hand-made packages (each rule can fail)

def _write(tmp_path, files):
    root = tmp_path / PKG
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return parse_package(root)


def test_relative_imports_resolve_to_submodules(tmp_path):
    # oracle: Python's import semantics, written out by hand for each form
    parsed = _write(tmp_path, {
        "__init__.py": "from . import a\n",
        "a.py": "from . import b\nfrom .sub import c\nfrom .sub.c import X\n",
        "b.py": "def f():\n    from .sub import CONST\n",
        "sub/__init__.py": "from . import c\nfrom .. import b\nCONST = 1\n",
        "sub/c.py": "from ..b import f\nfrom . import CONST\nimport flightmfsmc.a\n"
                    "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .. import b\n",
    })
    g = {k: set(v) for k, v in import_graph(parsed).items()}
    assert g == {"flightmfsmc": {"flightmfsmc.a"},
                 # from .sub.c import X runs sub/__init__ too
                 "flightmfsmc.a": {"flightmfsmc.b", "flightmfsmc.sub", "flightmfsmc.sub.c"},
                 "flightmfsmc.b": {"flightmfsmc.sub"},
                 "flightmfsmc.sub": {"flightmfsmc.sub.c", "flightmfsmc.b"},
                 # from . import CONST in sub/c.py names sub/__init__ (CONST is no module); flightmfsmc.a is
                 # imported, not the package __init__ that holds c
                 "flightmfsmc.sub.c": {"flightmfsmc.b", "flightmfsmc.sub", "flightmfsmc.a"}}


def test_a_function_level_import_closes_a_cycle(tmp_path):
    parsed = _write(tmp_path, {"__init__.py": "", "a.py": "from .b import g\n",
                               "b.py": "def g():\n    from .c import h\n", "c.py": "from . import a\n"})
    abc = ["flightmfsmc.a", "flightmfsmc.b", "flightmfsmc.c"]
    assert cycles(import_graph(parsed)) == [(abc, abc + ["flightmfsmc.a"])]


def test_type_checking_imports_close_no_cycle(tmp_path):
    parsed = _write(tmp_path, {"__init__.py": "", "a.py": "from .b import g\n",
                               "b.py": "import typing\nif typing.TYPE_CHECKING:\n    from .a import X\n"
                                       "else:\n    pass\n"})
    assert cycles(import_graph(parsed)) == []


def test_private_uses_are_found(tmp_path):
    parsed = _write(tmp_path, {
        "__init__.py": "",
        "a.py": "_x = 1\n__all__ = []\nfrom .a import _x as y\n",        # its own private name: fine
        "b.py": "from .a import _x\nfrom . import a\nimport flightmfsmc.a as m\nimport flightmfsmc.sub\n"
                "a._x; m._x; a.__name__; flightmfsmc.sub._y\n",
        "sub.py": "_y = 2\n",
    })
    found = sorted((path.name, line, target, attr) for path, line, target, attr in private_uses(parsed))
    assert found == [("b.py", 1, "flightmfsmc.a", "_x"), ("b.py", 5, "flightmfsmc.a", "_x"),
                     ("b.py", 5, "flightmfsmc.a", "_x"), ("b.py", 5, "flightmfsmc.sub", "_y")]


def test_all_problems_are_found(tmp_path):
    parsed = _write(tmp_path, {
        "__init__.py": "from .a import f\n__all__ = ['f']\n",
        "a.py": "def f(): pass\ntry:\n    import numpy as np\nexcept ImportError:\n    np = None\n"
                "__all__ = ['f', 'np']\n__all__ += ['g']\n",
        "b.py": "x = 1\n",
        "c.py": "__all__ = [n for n in dir()]\n",
    })
    found = sorted(p.split(": ", 1)[1].split(":", 1)[0] if "line" in p else p.split(": ", 1)[1]
                   for p in all_problems(parsed))
    assert found == ["__all__ lists undefined g", "line 1", "no __all__"]


def test_the_linearization_child_imports_no_heavy_library():
    """The JSBSim linearization runs in a child process per trim condition (a sweep of conditions starts one per
    run): importing its module must not import the runner's libraries (numba, pandas, scipy: about 0.9 s a
    child before the package's names were made lazy).  Oracle: sys.modules of a fresh interpreter."""
    import subprocess
    import sys

    code = ("import sys, flightmfsmc.plants.jsbsim_trim; "
            "print(sorted(m for m in ('numba', 'pandas', 'scipy', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
