"""The extension runs where ``resource`` (POSIX only) does not exist, and measures peak memory right.

Windows has no ``resource`` module: the tests make it unimportable (``sys.modules["resource"] = None``)
in a fresh process, as it is there, and run the command line and every module's import.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from test_layering import IMPORT_EACH, NOT_IMPORTABLE, PACKAGE, package_modules

WITHOUT_RESOURCE = "import sys\nsys.modules['resource'] = None  # as on Windows: import resource raises ImportError\n"


def _run(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", WITHOUT_RESOURCE + code, *args], capture_output=True, text=True,
                          timeout=300, cwd=REPO.parent)


def test_resource_is_really_unimportable_in_these_processes():
    result = _run("import resource")
    assert result.returncode == 1 and "ModuleNotFoundError" in result.stderr  # what Windows raises


def test_python_m_rebar_synth_help_runs_without_resource():
    result = _run(f"import runpy; sys.argv = ['{PACKAGE}', '--help']; runpy.run_module('{PACKAGE}', run_name='__main__')")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: rebar_synth")


def test_every_parser_is_built_and_every_subcommand_help_runs_without_resource():
    code = (f"import json\nfrom {PACKAGE}.cli.main import main\nfrom {PACKAGE}.cli.parser import build_parser\n"
            "parser = build_parser()\n"
            "commands = next(a for a in parser._actions if a.dest == 'command').choices\n"
            "codes = {}\n"
            "for name in commands:\n"
            "    try:\n"
            "        main([name, '--help'])\n"
            "        codes[name] = 'returned'\n"
            "    except SystemExit as exit:\n"
            "        codes[name] = exit.code\n"
            "print(json.dumps(codes))\n")
    result = _run(code)
    assert result.returncode == 0, result.stderr
    codes = json.loads(result.stdout.splitlines()[-1])
    assert codes == {name: 0 for name in codes}
    assert {"generate", "sample", "dataset", "sweep", "inspect", "bench", "validate"} <= set(codes)


def test_every_module_of_the_package_imports_without_resource():
    modules = [m for m in package_modules() if m and m not in NOT_IMPORTABLE]
    result = _run(IMPORT_EACH, *modules)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.splitlines()[-1]) == {}
    assert len(modules) > 60  # every folder's modules, the Blender side included


@pytest.mark.skipif(sys.platform != "linux", reason="/proc/self/status is Linux's")
def test_peak_rss_agrees_with_the_kernels_high_water_mark():
    """A child of this process that touches 300 MiB: peak_rss_mb is its own peak, in MiB (not KiB, not bytes).

    Run under pytest (over 1 GiB with bpy loaded), ru_maxrss gave the parent's 1,682 MiB: Linux carries it
    across fork and exec.  The kernel's VmHWM is the child's own.
    """
    code = (f"from {PACKAGE}.common.memory import peak_rss_mb\nimport numpy as np\n"
            "block = np.ones(300 * 2**20 // 8)  # every page written, so resident\n"
            "ours = peak_rss_mb()\n"
            "status = open('/proc/self/status').read()\n"
            "hwm_kib = int(next(l for l in status.splitlines() if l.startswith('VmHWM:')).split()[1])\n"
            "print(ours, hwm_kib / 1024)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    ours, kernel = map(float, result.stdout.split())
    assert kernel > 300
    assert ours == pytest.approx(kernel, rel=0.01)  # measured 0.01 %: only what the two reads allocate between them
