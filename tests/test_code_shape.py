"""The code stays readable: short functions, typed ports."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "orion_drake"
MAX_FUNCTION_LINES = 80


def _functions():
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield path.relative_to(PACKAGE.parent), node


def test_no_function_is_longer_than_80_lines():
    long = [f"{path}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
            for path, node in _functions()
            if node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, "split these functions: " + "; ".join(long)


def test_every_abstract_port_has_a_real_type():
    untyped = [f"{path.relative_to(PACKAGE.parent)}" for path in sorted(PACKAGE.rglob("*.py"))
               if "AbstractValue.Make(object())" in path.read_text()]
    assert not untyped, f"abstract ports declared with object(): {untyped}"
