"""Run the Rebar Synth command line inside real Blender:

    blender --background --python scripts/blender_entry.py -- generate --layout slab --seed 0 --out DIR

Arguments after ``--`` are the same as for ``python -m rebar_synth``, plus ``export``, which writes a
labelled sample of the scene Blender opened, with its cameras (pipeline/scene_export.py):

    blender --background scene.blend --python scripts/blender_entry.py -- export --out DIR [--mode depth]

The
installed extension is used when Blender has it (its wheels come with it);
otherwise the package is loaded from the folder above this script, which
then needs numpy, scipy and tqdm importable.
"""

import importlib
import importlib.util
import pkgutil
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent.parent


def installed_extension():
    try:
        import bl_ext
    except ImportError:
        return None
    # Blender's extension repositories are the subpackages of bl_ext; the bpy module's bl_ext, before any
    # repository is set up, is a plain module without them.
    for repo in pkgutil.iter_modules(getattr(bl_ext, "__path__", ())):
        try:
            return importlib.import_module(f"bl_ext.{repo.name}.rebar_synth")
        except ImportError:
            continue
    return None


def package_beside_this_script():
    spec = importlib.util.spec_from_file_location("rebar_synth", PACKAGE_DIR / "__init__.py",
                                                  submodule_search_locations=[str(PACKAGE_DIR)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["rebar_synth"] = module
    spec.loader.exec_module(module)
    return module


def main() -> int:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    package = installed_extension() or package_beside_this_script()
    if argv[:1] == ["export"]:
        return importlib.import_module(f"{package.__name__}.pipeline.scene_export").main(argv[1:])
    cli = importlib.import_module(f"{package.__name__}.cli.main")
    return cli.main(argv)


if __name__ == "__main__":
    sys.exit(main())
