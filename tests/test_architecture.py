"""The dependency rule of ARCHITECTURE.md, enforced by parsing imports with ast."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STDLIB = set(sys.stdlib_module_names)

# package -> third-party (and first-party) top-level modules it may import
ALLOWED: dict[str, set[str]] = {
    # threadpoolctl: n4sid scopes BLAS to one thread (small matrices; measured 2-6x faster)
    "observer": {"numpy", "scipy", "threadpoolctl", "observer"},
    "recordings": {
        "numpy",
        "scipy",
        "mcap",
        "zstandard",
        "orjson",
        "observer",
        "recordings",
    },
    "server": {
        "numpy",
        "scipy",
        "fastapi",
        "starlette",
        "uvicorn",
        "pydantic",
        "pydantic_settings",
        "multipart",
        "plotly",
        "orjson",
        "observer",
        "recordings",
        "server",
    },
}
# python-control is allowed in observer's interop and LQG modules only
EXTRA = {
    ROOT / "observer" / "interop.py": {"control"},
    # python-control's dlqr for the LQG regulator
    ROOT / "observer" / "lqg.py": {"control"},
    # gwpy (and the h5py under it) in the one module that reads frame files
    ROOT / "recordings" / "importers" / "_frames.py": {"gwpy", "h5py"},
    # lz4 (MCAP lz4 chunks) is decompressed in exactly one module of recordings
    ROOT / "recordings" / "_mcap.py": {"lz4"},
    # dttxml in the one module that reads diaggui (DTT XML) references
    ROOT / "server" / "services" / "references.py": {"dttxml"},
}


def _imports(path: Path) -> list[tuple[int, str, int]]:
    """(line, top-level module, relative level) of every import in a file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name.split(".")[0], 0) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = (node.module or "").split(".")[0]
            out.append((node.lineno, mod, node.level))
    return out


def _files(pkg: str) -> list[Path]:
    return sorted((ROOT / pkg).rglob("*.py"))


@pytest.mark.parametrize("pkg", sorted(ALLOWED))
def test_import_rule(pkg: str) -> None:
    files = _files(pkg)
    assert files, f"package {pkg} has no modules"
    bad = []
    for f in files:
        allowed = ALLOWED[pkg] | EXTRA.get(f, set())
        for line, mod, level in _imports(f):
            if level > 0 or mod in STDLIB or mod == "__future__":
                continue
            if mod not in allowed:
                bad.append(f"{f.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "forbidden imports:\n" + "\n".join(bad)


def test_server_uses_package_roots_only() -> None:
    """server imports observer and recordings through their __init__ only."""
    bad = []
    for f in _files("server"):
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            bad.extend(
                f"{f.relative_to(ROOT)}:{node.lineno} imports {n}"
                for n in names
                if n.split(".")[0] in {"observer", "recordings"} and "." in n
            )
    assert not bad, "server must import observer/recordings via their package root:\n" + "\n".join(
        bad
    )


def test_services_do_not_import_fastapi() -> None:
    bad = [
        f"{f.relative_to(ROOT)}:{line}"
        for f in sorted((ROOT / "server" / "services").rglob("*.py"))
        for line, mod, level in _imports(f)
        if level == 0 and mod in {"fastapi", "starlette"}
    ]
    assert not bad, "server/services must not import fastapi: " + ", ".join(bad)


def test_rule_catches_a_violation(tmp_path: Path) -> None:
    """The checker itself: a forbidden import in a scratch module is reported."""
    f = tmp_path / "m.py"
    f.write_text("import fastapi\nfrom . import x\nimport numpy as np\n")
    mods = [(mod, level) for _, mod, level in _imports(f)]
    assert ("fastapi", 0) in mods
    assert ("", 1) in mods


def test_every_package_on_disk_is_in_the_wheel() -> None:
    """pyproject's explicit package list names every folder with an __init__.py.

    A package missing there installs in editable mode (the tests) and vanishes from a
    wheel (server.services.alarms once did).
    """
    import tomllib

    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    on_disk = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("observer", "recordings", "server")
        for p in (ROOT / top).rglob("__init__.py")
    }
    assert on_disk - listed == set(), f"packages missing from pyproject: {sorted(on_disk - listed)}"
