#!/usr/bin/env python3
"""Modules over N lines and functions over M lines (with `ast`), in the packages of the project.

Usage: .venv/bin/python scripts/code_size.py [--module-lines 300] [--function-lines 60] [PATH ...]
(default paths: emulator controllers). A function's length is end_lineno - lineno + 1 (decorators and
docstring included; nested functions counted on their own as well as inside their parent).
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def python_files(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for path in paths:
        out.extend(sorted(path.rglob("*.py")) if path.is_dir() else [path])
    return out


def long_functions(tree: ast.AST, limit: int) -> list[tuple[str, int]]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno is not None:
            length = node.end_lineno - node.lineno + 1
            if length > limit:
                found.append((node.name, length))
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="*", type=Path)
    parser.add_argument("--module-lines", type=int, default=300)
    parser.add_argument("--function-lines", type=int, default=60)
    args = parser.parse_args(argv)
    paths = args.paths or [REPO / "emulator", REPO / "controllers"]
    modules, functions = [], []
    for path in python_files(paths):
        text = path.read_text(encoding="utf-8")
        rel = path.resolve().relative_to(REPO) if path.resolve().is_relative_to(REPO) else path
        lines = text.count("\n") + (not text.endswith("\n") and bool(text))
        if lines > args.module_lines:
            modules.append((str(rel), lines))
        for name, length in long_functions(ast.parse(text, str(path)), args.function_lines):
            functions.append((f"{rel}:{name}", length))
    print(f"modules over {args.module_lines} lines: {len(modules)}")
    for name, n in sorted(modules, key=lambda item: -item[1]):
        print(f"  {n:5d}  {name}")
    print(f"functions over {args.function_lines} lines: {len(functions)}")
    for name, n in sorted(functions, key=lambda item: -item[1]):
        print(f"  {n:5d}  {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
