"""Imports a module that a tool needs, or exits with one line naming the interpreter that lacks it.

The tools start /usr/bin/python3 (their first line), which has the Debian packages tools/setup.sh installs. Started
as `python3 tools/X.py`, they run under the first python3 on PATH instead, which may be another one (pyenv, a
virtualenv) without those packages: the message then says so and how to start the tool.
"""

import importlib
import os
import sys

DEBIAN_PYTHON = "/usr/bin/python3"


def need(module, debian_package):
    try:
        return importlib.import_module(module)
    except ImportError:
        script = sys.argv[0] or "the tool"
        tool = os.path.basename(script)
        if os.path.realpath(sys.executable) != os.path.realpath(DEBIAN_PYTHON) and os.path.exists(DEBIAN_PYTHON):
            sys.exit(f"{tool}: {sys.executable} has no {module}; start the tool as {script} or "
                     f"{DEBIAN_PYTHON} {script} (Debian's python3: tools/setup.sh installs {debian_package} there)")
        sys.exit(f"{tool}: {sys.executable} has no {module} (Debian: apt-get install {debian_package}, or run "
                 f"tools/setup.sh)")
