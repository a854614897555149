"""Where the library's data files live: inside the installed package, found with ``importlib.resources``.

The repository's top-level ``configs/`` (Meta-World folds, maze layouts) is the place you edit; the package
sees it through the symlink ``lerobot_dcrl/configs -> ../configs``, which a wheel build copies as plain files
(``[tool.setuptools.package-data]`` in ``pyproject.toml``). So an editable checkout and ``pip install .``
read the same files from the same place in the package. (The PPO experts are the build tools' data:
``datasets_build/experts -> ../experts``, see ``datasets_build.expert_store``.)
"""

from importlib.resources import files
from pathlib import Path


def package_data(package: str, name: str) -> Path:
    """The data folder ``name`` of the installed ``package``, as a path (wheels install unzipped)."""
    path = Path(str(files(package).joinpath(name)))
    if not path.is_dir():
        raise FileNotFoundError(
            f"{package} is installed without its data folder {name}/ (looked at {path}); reinstall it from a "
            "checkout or a wheel built by `pip wheel .` (the folder is package data)"
        )
    return path


CONFIGS_DIR = package_data("lerobot_dcrl", "configs")
