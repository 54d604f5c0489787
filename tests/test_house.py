"""House rules a newcomer can rely on (issue #18).

* Every ``theorems/*.py`` module states its public API in ``__all__``, and every name
  listed there exists.
* No production module (``topogates/``, ``theorems/``, ``audits/``, ``verify.py``) uses
  another project module's private name: neither ``from X import _name`` nor ``X._name``
  where ``X`` is a project module. A helper another module needs is public. (Tests are
  exempt: a test may reach into the private names of the module it tests.)
"""
from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("topogates", "theorems", "audits")
THEOREM_FILES = sorted(p for p in (ROOT / "theorems").glob("*.py"))


def _modname(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _production_files() -> list[Path]:
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py") if "__pycache__" not in p.parts]
    return sorted(files) + [ROOT / "verify.py"]


def _is_project(mod: str) -> bool:
    return mod.split(".")[0] in PACKAGES or mod == "verify"


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _absolute(node: ast.ImportFrom, modname: str, is_pkg: bool) -> str:
    if not node.level:
        return node.module or ""
    pkg = modname.split(".") if is_pkg else modname.split(".")[:-1]
    pkg = pkg[:len(pkg) - (node.level - 1)]
    return ".".join(pkg + ([node.module] if node.module else []))


def private_uses(path: Path, source: str | None = None) -> list[str]:
    """``file:line: what`` for every use of another project module's private name."""
    modname = _modname(path)
    text = path.read_text(encoding="utf-8") if source is None else source
    tree = ast.parse(text, filename=str(path))
    is_pkg = path.name == "__init__.py"
    aliases: dict[str, str] = {}           # local name -> project module it is bound to
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if _is_project(a.name):
                    if a.asname:
                        aliases[a.asname] = a.name
                    else:
                        aliases[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            src = _absolute(node, modname, is_pkg)
            if not _is_project(src):
                continue
            for a in node.names:
                if src == modname:
                    continue
                if _is_private(a.name):
                    out.append(f"{path.relative_to(ROOT)}:{node.lineno}: from {src} import {a.name}")
                else:       # `from theorems import t5_cascade as t5` binds a module
                    sub = f"{src}.{a.name}"
                    if (ROOT / Path(*sub.split("."))).with_suffix(".py").is_file() or \
                            (ROOT / Path(*sub.split(".")) / "__init__.py").is_file():
                        aliases[a.asname or a.name] = sub
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Attribute) and _is_private(node.attr)):
            continue
        chain, v = [], node.value
        while isinstance(v, ast.Attribute):
            chain.append(v.attr)
            v = v.value
        if not isinstance(v, ast.Name) or v.id not in aliases:
            continue
        target = ".".join([aliases[v.id]] + chain[::-1])
        if target != modname:
            out.append(f"{path.relative_to(ROOT)}:{node.lineno}: {target}.{node.attr}")
    return out


@pytest.mark.parametrize("path", THEOREM_FILES, ids=lambda p: p.name)
def test_every_theorem_module_states_its_public_api(path):
    mod = importlib.import_module(_modname(path))
    names = getattr(mod, "__all__", None)
    assert names is not None, f"{path.name} defines no __all__"
    assert isinstance(names, (list, tuple)) and all(isinstance(n, str) for n in names)
    assert len(names) == len(set(names)), f"{path.name}: __all__ repeats a name"
    missing = [n for n in names if not hasattr(mod, n)]
    assert not missing, f"{path.name}: __all__ names {missing}, which do not exist"


def _without_line(hit: str) -> str:
    path, line, what = hit.split(":", 2)
    return f"{path}:{what}"


def test_no_module_uses_another_modules_private_names():
    hits = [_without_line(h) for p in _production_files() for h in private_uses(p)]
    assert not hits, "private names used across modules (make the helper public):\n" + "\n".join(hits)


def test_the_check_sees_both_forms():
    """The AST check itself: it flags both forms for a project module, and ignores
    standard-library privates, dunders and a module's own names."""
    src = ("import theorems.store as s\nfrom theorems.t3_gates import _x\nimport os\n"
           "from theorems import t5_cascade as t5\nfrom theorems.t3_h1 import _own\n"
           "s._y(); os._exit(0); t5.__doc__; t5._z\n")
    hits = private_uses(ROOT / "theorems" / "t3_h1.py", source=src)
    assert sorted(h.split(": ", 1)[1] for h in hits) == [
        "from theorems.t3_gates import _x", "theorems.store._y", "theorems.t5_cascade._z"]
