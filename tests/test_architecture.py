"""The architecture, enforced: import layers and cycles (import-linter, configured in
pyproject.toml), the encoding registry as the only place its names are compared, and the
shared constants typed once (in Python, generated into the shaders)."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from bhlut import constants, encoding

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bhlut", "renderer")


def _modules(package: str) -> list[str]:
    base = ROOT / package.replace(".", "/")
    out = []
    for path in sorted(base.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out.append(".".join(parts))
    return out


def test_import_contracts_are_kept():
    # lint-imports fails on an upward import or a cycle (a broken contract exits 1)
    lint = Path(sys.executable).parent / "lint-imports"
    r = subprocess.run([str(lint)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "2 kept, 0 broken" in r.stdout


def test_every_bhlut_module_has_a_layer():
    # a module missing from the layers contract would escape it: every module of bhlut (but
    # the package files and the entry point) is named in a layer or lies in a named package
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = next(c for c in cfg["contracts"] if c["id"] == "layers")["layers"]
    named = {m.strip() for layer in layers for m in layer.replace(":", "|").split("|")}
    for mod in _modules("bhlut"):
        if mod in ("bhlut", "bhlut.__main__"):
            continue
        assert any(mod == n or mod.startswith(n + ".") for n in named), mod


def _registry_names() -> set[str]:
    return {m.value for kind in (encoding.Mapping, encoding.Base, encoding.Interpolation)
            for m in kind}


def test_registry_names_are_compared_only_in_the_registry():
    # no `x == "a1"`, `x != "linear"`, `x in ("flat", ...)` outside bhlut/encoding.py: every
    # consumer asks a layer for its enum members
    names = _registry_names()
    found = []
    for package in PACKAGES:
        for mod in _modules(package):
            path = ROOT / (mod.replace(".", "/") + ".py")
            if not path.is_file():
                path = ROOT / mod.replace(".", "/") / "__init__.py"
            if path == ROOT / "bhlut" / "encoding.py":
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if not isinstance(node, ast.Compare):
                    continue
                for side in [node.left, *node.comparators]:
                    consts = side.elts if isinstance(side, (ast.Tuple, ast.List, ast.Set)) \
                        else [side]
                    for c in consts:
                        if isinstance(c, ast.Constant) and c.value in names:
                            found.append(f"{path.relative_to(ROOT)}:{node.lineno} {c.value!r}")
    assert not found, found


@pytest.mark.parametrize("value", [constants.P_MAX, constants.V_LO, constants.R_BH,
                                   constants.B_CRIT, 2 * constants.B_CRIT, constants.P_MIN])
def test_shared_constants_are_not_typed_in_the_shaders(value):
    # the shaders get them as #defines (bhlut.encoding.glsl_defines), never as literals
    import re

    for path in sorted((ROOT / "renderer" / "shaders").glob("*.glsl")):
        for lit in re.findall(r"(?<![\w.])\d+\.\d*(?:[eE][-+]?\d+)?", path.read_text()):
            x = float(lit)
            assert not (x != 0 and abs(x - value) <= 1e-9 * abs(value)), (path.name, lit)


def test_glsl_defines_carry_every_code_and_constant():
    text = encoding.glsl_defines()
    for kind in (encoding.Mapping, encoding.Base, encoding.Interpolation):
        for m in kind:
            assert f"#define BHLUT_{kind.__name__.upper()}_{m.name} {m.code}\n" in text
    assert len({m.code for m in encoding.Base}) == len(encoding.Base)
    for name in ("P_MAX", "V_LO", "R_BH", "B_CRIT"):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"#define BHLUT_{name} "))
        assert float(line.split()[-1]) == getattr(constants, name)


def test_unknown_registry_names_are_refused():
    for kind, name in ((encoding.Mapping, "a2"), (encoding.Base, "bent2"),
                       (encoding.Interpolation, "cubic")):
        with pytest.raises(ValueError, match=repr(name)):
            kind.parse(name)
    with pytest.raises(ValueError, match="'nope'"):
        encoding.preset(1, "nope")


# A binding point, image unit, workgroup size or statistics offset written as a number in a
# shader: the GPU contract (renderer/contract.py) defines them, and the header carries them.
LITERAL_CONTRACT = (r"\bbinding\s*=\s*\d", r"\blocal_size_[xyz]\s*=\s*\d",
                    r"\bbhlut_stats\s*\[\s*\d", r"\.use\(\s*\d")


def test_no_shader_types_a_binding_unit_offset_or_workgroup_size():
    import re

    found = []
    for path in sorted((ROOT / "renderer" / "shaders").glob("*.glsl")):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for pat in LITERAL_CONTRACT[:3]:
                if re.search(pat, line):
                    found.append(f"{path.name}:{n}: {line.strip()}")
    assert not found, found


def test_the_host_binds_by_the_contract():
    """renderer/ binds no buffer, image or texture unit by a number of its own."""
    import re

    found = []
    for path in sorted((ROOT / "renderer").glob("*.py")):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if re.search(r"bind_to_(storage_buffer|image)\(\s*\d|\.use\(\s*\d", line):
                found.append(f"{path.name}:{n}: {line.strip()}")
    assert not found, found


def test_the_contract_reaches_every_shader_header():
    from renderer import contract
    from renderer.gl import header

    text = header()
    for d in contract.defines():
        assert f"#define {d}\n" in text
    assert len(set(contract.BUFFERS.values())) == len(contract.BUFFERS)
    assert len(set(contract.IMAGES.values())) == len(contract.IMAGES)
    assert len(set(contract.TEXTURES.values())) == len(contract.TEXTURES)
    assert contract.stat_offset("plain_cmd") * 4 % 20 == 0   # indirect commands by index


@pytest.mark.parametrize("name", ["scene_classify.glsl", "scene_polar_tese.glsl",
                                  "scene_subdivide.glsl", "background_frag.glsl"])
def test_the_shader_loader_resolves_includes_with_line_directives(name):
    """`renderer.gl.resolve`: no `#include` left, every file once, and each line where its
    `#line` says it is (file number and line), so compiler messages point at the right place."""
    import re

    from renderer.gl import resolve, shader_names, shader_source

    text = resolve(name)
    assert "#include" not in text
    names = shader_names()
    seen, where = [], None
    for line in text.splitlines():
        m = re.match(r"#line (\d+) (\d+)$", line)
        if m:
            n, f = int(m.group(1)), names[int(m.group(2)) - 1]
            if n == 1:
                seen.append(f)
            where = (f, n)
            continue
        f, n = where
        assert shader_source(f).splitlines()[n - 1] == line, (f, n)
        where = (f, n + 1)
    assert len(seen) == len(set(seen)) and seen[0] == name
    assert "bhlut_lookup.glsl" in seen or name == "background_frag.glsl"


def test_no_shader_file_over_250_lines():
    long = {p.name: n for p in (ROOT / "renderer" / "shaders").glob("*.glsl")
            if (n := len(p.read_text().splitlines())) > 250}
    assert not long, long


def test_no_python_module_over_450_lines():
    long = {str(p.relative_to(ROOT)): n for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 450}
    assert not long, long
