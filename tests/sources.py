"""Reading the package's source as syntax trees (tests/test_architecture.py,
tests/test_imports.py)."""

import ast


def docstring_ids(tree: ast.AST) -> set[int]:
    """ids of the docstring nodes (a module's, class's or function's first string)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out
