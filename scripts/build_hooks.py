"""setuptools hooks of the build (pyproject.toml `[tool.setuptools.cmdclass]`), not shipped.

`BuildPyWithShippedFolders` copies the repository's top-level `configs/` and `datasets_cards/`
into the built package as `lerobot_drail/package_data/<folder>/`, so a wheel carries them while
git keeps one copy; `lerobot_drail.io.package_files` reads them there, or in the repository for a
source checkout or an editable install (which copies nothing).
"""

from __future__ import annotations

from pathlib import Path

from setuptools.command.build_py import build_py

SHIPPED_FOLDERS = ("configs", "datasets_cards")
PACKAGE_DATA = Path("lerobot_drail", "package_data")


class BuildPyWithShippedFolders(build_py):
    """setuptools' build_py, then the shipped folders copied into the build."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        for name in SHIPPED_FOLDERS:
            if not Path(name).is_dir():
                raise FileNotFoundError(f"{name}/ is missing from the source tree; the wheel ships it")
            self.copy_tree(name, str(Path(self.build_lib) / PACKAGE_DATA / name))
