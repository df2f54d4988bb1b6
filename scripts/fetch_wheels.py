"""Download the wheels blender_manifest.toml lists into ./wheels/, unmodified from the registry.

    python scripts/fetch_wheels.py

Each file name says its package, version and platform tag; pip fetches that
exact file for Python 3.11 (Blender 4.2 to 5.0).
"""

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def wanted() -> list[Path]:
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    return [ROOT / w for w in manifest.get("wheels", [])]


def fetch(path: Path) -> None:
    name, version, python_tag, abi, platform = path.stem.split("-")
    command = [sys.executable, "-m", "pip", "download", f"{name}=={version}", "--no-deps", "--only-binary=:all:",
               "--dest", str(path.parent), "--quiet", "--disable-pip-version-check"]
    if platform != "any":
        command += ["--python-version", "3.11", "--implementation", "cp", "--abi", abi]
        command += [arg for tag in platform.split(".") for arg in ("--platform", tag)]
    subprocess.run(command, check=True)
    if not path.is_file():
        sys.exit(f"error: pip did not produce {path.name}; the manifest's wheel name is wrong")


def main() -> None:
    for path in wanted():
        path.parent.mkdir(exist_ok=True)
        if not path.is_file():
            fetch(path)
    print(f"{len(wanted())} wheels in {ROOT / 'wheels'}")


if __name__ == "__main__":
    main()
