"""``python -m benchmarks <command> [options]``: each command is the module of that name.

The command list and its one-line summaries come from the modules' docstrings, read without
importing them (so ``--help`` does not load torch or MuJoCo); the options after the command go
to that module's ``main(argv)``. A command whose extra is not installed (a core-only ``pip
install vsenvs``) is an argparse error naming the ``pip install`` that provides it.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import re
import sys
from pathlib import Path

from benchmarks import plain_text

FOLDER = Path(__file__).parent
#: Packages of this distribution: a missing one is a broken install, not a missing extra.
OWN_PACKAGES = frozenset({"benchmarks", "controllers", "vsenvs"})
#: Top-level module -> the extra that installs it, where it is not ``bench``.
EXTRA_OF = {"moviepy": "video", "ray": "ray", "dm_control": "dm-control"}


def commands() -> dict[str, str]:
    """Command name -> one-line summary, for every public module of the package with a ``main``."""
    out = {}
    for path in sorted(FOLDER.glob("*.py")):
        if path.stem.startswith("_"):
            continue
        tree = ast.parse(path.read_text())
        if any(isinstance(node, ast.FunctionDef) and node.name == "main" for node in tree.body):
            out[path.stem] = summary(ast.get_docstring(tree) or "")
    return out


def summary(doc: str) -> str:
    """The docstring's first line in plain text, without its ``python -m benchmarks X:`` prefix."""
    line = plain_text(doc).strip().split("\n")[0]
    return re.sub(r"^python -m benchmarks \S+:\s*", "", line)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="The benchmarks of vsenvs. 'python -m benchmarks COMMAND --help' describes "
        "a command and its options.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, text in commands().items():
        sub.add_parser(name, help=text, add_help=False)
    sub.add_parser("models", help="print the shipped agents' folder (--path)", add_help=False)
    # Only the command is parsed here: everything after it belongs to the command's own parser.
    command = parser.parse_args(argv[:1]).command
    try:
        if command == "models":  # benchmarks/agents.py, beside the folder it prints
            return importlib.import_module("benchmarks.agents").models_command(argv[1:])
        module = importlib.import_module(f"benchmarks.{command}")
        return int(module.main(argv[1:]) or 0)
    except ModuleNotFoundError as error:
        missing = (error.name or "").partition(".")[0]
        if not missing or missing in OWN_PACKAGES:
            raise
        extra = EXTRA_OF.get(missing, "bench")
        parser.error(
            f'{command} needs {missing}, which is not installed: pip install "vsenvs[{extra}]"'
        )


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
