"""No function in cosim/ or fmus/ is over 80 lines of code (its docstring, blank and comment-only lines aside).

Counted from the source by ``ast``: a function's lines run from its ``def`` to its last statement (a nested
function's lines count in the function around it too). A hot path that measurably slows when divided may stay
whole: it is listed in :data:`HOT_PATHS` and its docstring says "hot path" and what dividing it costs.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MAX_LINES = 80
#: Functions that may be longer: each one's docstring says "hot path" and gives the measured cost of dividing it.
#: A closure made by a factory (``make_fast_rhs.rhs``) may carry the note in its factory's docstring.
HOT_PATHS = {
    "fmus/plant/model.py::FishPlantModel.step",
    "fmus/plant/reactive.py::make_fast_rhs",
    "fmus/plant/reactive.py::make_fast_rhs.rhs",
    "fmus/plant/reactive.py::make_stepper",
    "fmus/plant/reactive.py::make_stepper.advance",
}


def code_lines(lines: list[str], node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of ``node`` that hold code: not its docstring, not blank, not only a comment."""
    doc: set[int] = set()
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        doc = set(range(first.lineno, first.end_lineno + 1))
    return sum(
        1
        for number in range(node.lineno, node.end_lineno + 1)
        if number not in doc and lines[number - 1].strip() and not lines[number - 1].strip().startswith("#")
    )


def function_lengths(source: str) -> dict[str, int]:
    """Code lines of every function and method in ``source``, by qualified name (``Class.method``, ``f.inner``)."""
    lines = source.splitlines()
    out: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out[prefix + child.name] = code_lines(lines, child)
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return out


def _all_lengths() -> dict[str, int]:
    return {
        f"{path.relative_to(REPO).as_posix()}::{name}": n
        for folder in ("cosim", "fmus")
        for path in sorted((REPO / folder).rglob("*.py"))
        for name, n in function_lengths(path.read_text(encoding="utf-8")).items()
    }


def test_the_count_leaves_out_docstrings_blank_lines_and_comments():
    lines = ["def f():", '    """Doc.', "", "    More.", '    """', "", "    # why"]
    lines += [f"    x{i} = {i}" for i in range(3)] + ["", "    class C:", "        def g(self):", "            pass"]
    source = "\n".join(lines) + "\n"
    assert function_lengths(source) == {"f": 7, "f.C.g": 2}


def test_no_function_is_over_80_lines():
    lengths = _all_lengths()
    allowed = HOT_PATHS
    long = {name: n for name, n in lengths.items() if n > MAX_LINES and name not in allowed}
    assert not long, f"over {MAX_LINES} lines of code: " + ", ".join(f"{k} ({v})" for k, v in sorted(long.items()))


@pytest.mark.parametrize("name", sorted(HOT_PATHS))
def test_every_allowed_function_exists_and_is_long(name):
    """An entry of the allow-lists that is gone or short again is taken out, so the lists stay what they say."""
    lengths = _all_lengths()
    assert name in lengths, f"{name}: no such function"
    assert lengths[name] > MAX_LINES, f"{name}: {lengths[name]} lines, no longer over {MAX_LINES}: take it out"


@pytest.mark.parametrize("name", sorted(HOT_PATHS))
def test_a_hot_path_says_so_and_what_dividing_it_costs(name):
    path, qualname = name.split("::")
    node: ast.AST = ast.parse((REPO / path).read_text(encoding="utf-8"))
    docs = []  # the function's own docstring, then its enclosing functions' (a factory's note covers its closure)
    for part in qualname.split("."):
        node = next(c for c in ast.iter_child_nodes(node) if getattr(c, "name", None) == part)
        docs.insert(0, ast.get_docstring(node) or "")
    doc = next((d for d in docs if "hot path" in d.lower()), "")
    assert "hot path" in doc.lower(), f"{name}: its docstring does not say 'hot path'"
    assert "%" in doc, f"{name}: its docstring does not give the measured cost of dividing it (in %)"
