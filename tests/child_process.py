"""Command lines that run vision_artic in a child Python from the code these tests
imported (not whatever an editable install's import hook points to)."""

from __future__ import annotations

import sys
from pathlib import Path

import vision_artic

#: The folder holding the vision_artic package these tests imported.
CODE = str(Path(vision_artic.__file__).resolve().parents[1])
#: Drops an editable install's import hook and puts argv[1] (``CODE``) first on the path.
_OWN_CODE = ("import runpy, sys; sys.meta_path[:] = [f for f in sys.meta_path if not str("
             "getattr(f, '__module__', '')).startswith('__editable__')]; "
             "sys.path.insert(0, sys.argv.pop(1)); ")
_RUN_CLI = _OWN_CODE + "from vision_artic.cli.main import main; sys.exit(main(sys.argv[1:]))"
_RUN_MODULE = _OWN_CODE + ("mod = sys.argv.pop(1); sys.argv[0] = mod; "
                           "runpy.run_module(mod, run_name='__main__')")


def cli_command(*argv: str) -> list[str]:
    """``vision-artic ARGV`` in a child Python, from ``CODE``."""
    return [sys.executable, "-c", _RUN_CLI, CODE, *argv]


def module_command(module: str, *argv: str) -> list[str]:
    """``python -m MODULE ARGV`` in a child Python, with ``CODE`` first on the path."""
    return [sys.executable, "-c", _RUN_MODULE, CODE, module, *argv]
