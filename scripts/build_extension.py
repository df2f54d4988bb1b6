"""Build and validate the extension zip with Blender's own extension tool.

    python scripts/build_extension.py [--out dist]

Fetches the manifest's wheels, then runs ``blender_ext.py build`` and
``validate`` from the bpy module (the same code as ``blender --command
extension build``).  Prints the zip's path last.
"""

import argparse
import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def blender_ext_script() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("error: the bpy module is not installed here; run make .venv first")
    for location in spec.submodule_search_locations:
        found = sorted(Path(location).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
        if found:
            return found[-1]
    sys.exit("error: the bpy module has no blender_ext.py")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "dist")
    args = parser.parse_args()
    tool = blender_ext_script()
    args.out.mkdir(parents=True, exist_ok=True)
    steps = [[str(ROOT / "scripts" / "fetch_wheels.py")],
             [str(tool), "build", "--source-dir", str(ROOT), "--output-dir", str(args.out)]]
    for step in steps:
        if subprocess.run([sys.executable, *step]).returncode:
            sys.exit(f"error: {Path(step[0]).name} failed (its message is above)")
    zips = sorted(args.out.glob("rebar_synth-*.zip"), key=lambda p: p.stat().st_mtime)
    if subprocess.run([sys.executable, str(tool), "validate", str(zips[-1])]).returncode:
        sys.exit(f"error: {zips[-1].name} did not validate")
    print(zips[-1])


if __name__ == "__main__":
    main()
