"""Where configs come from: a file, or a config shipped inside the package, by name.

The shipped configs (the repository's top-level ``config/`` folder) travel in the wheel as
``exohil/configs/`` (``pyproject.toml`` maps the folder there); in a checkout (an editable
install, or running from the source tree) they are read where they are. Nothing is looked up
relative to the current folder: ``--config F`` is a file if ``F`` names one, else a shipped
name (``emulated``, ``emulated.yaml``, ``templates/mit_can0``); anything else is an error that
lists the shipped names. ``exohil init DIR`` copies the shipped set out to edit.
"""

import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from exohil.config_loader import show_path
from exohil.errors import ConfigError

_PACKAGE = Path(__file__).resolve().parent


def shipped_config_dir() -> Path:
    """The shipped configs: ``exohil/configs`` in an installed wheel, else the checkout's
    ``config/`` beside the package."""
    installed = _PACKAGE / "configs"
    return installed if installed.is_dir() else _PACKAGE.parent / "config"


def shipped_names() -> list[str]:
    """Every shipped config as ``--config`` takes it (``templates/mit_can0``), sorted; the
    motor presets are not configs."""
    root = shipped_config_dir()
    return sorted(
        p.relative_to(root).with_suffix("").as_posix()
        for p in root.rglob("*.yaml")
        if p.parent.name != "motors" and not p.name.endswith(".calibration.yaml")
    )


@dataclass(frozen=True, slots=True)
class ConfigSource:
    """A config as ``--config`` named it.

    Attributes:
        path: The file read.
        shipped: The shipped name when it is one of the shipped configs (None: a file).
    """

    path: Path
    shipped: str | None = None

    def describe(self) -> str:
        """``emulated (shipped: /…/emulated.yaml)`` or the file name, for summaries."""
        if self.shipped is None:
            return str(self.path)
        return f"{self.shipped} (shipped: {self.path})"


def find_config(name: str | Path) -> ConfigSource:
    """The config ``--config`` names: an existing file, else a shipped config by name.

    Raises:
        ConfigError: neither (the message lists the shipped names).
    """
    text = str(name)
    as_file = Path(text)
    if as_file.is_file():
        return ConfigSource(as_file)
    root = shipped_config_dir()
    stem = text.removesuffix(".yaml")
    candidate = root / f"{stem}.yaml"
    inside = stem and not Path(stem).is_absolute() and ".." not in Path(stem).parts
    if inside and candidate.is_file():
        return ConfigSource(candidate, stem)
    raise ConfigError(
        "--config",
        f"{show_path(text)} is neither a file nor a shipped config (shipped: "
        f"{', '.join(shipped_names())}; `exohil init DIR` copies them out to edit)",
    )


def _shipped_files() -> Iterator[Path]:
    """The configs, presets and calibrations, and the trajectory files a config names."""
    root = shipped_config_dir()
    yield from sorted(p for p in root.rglob("*") if p.suffix in (".yaml", ".csv"))


def init_config_dir(target: Path, force: bool = False) -> list[Path]:
    """Copy the shipped configs (emulated, hardware templates, motor presets, the
    templates' starter calibration files) into ``target``; return the files written.

    Raises:
        ConfigError: a file is already there (without ``force``), or ``target`` cannot be
            written.
    """
    root = shipped_config_dir()
    pairs = [(src, target / src.relative_to(root)) for src in _shipped_files()]
    existing = [dst for _, dst in pairs if dst.exists()]
    if existing and not force:
        raise ConfigError(
            "init",
            f"{show_path(existing[0])} exists ({len(existing)} of the {len(pairs)} files are "
            "there already): choose an empty folder, or --force to overwrite",
        )
    written = []
    try:
        for src, dst in pairs:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
            written.append(dst)
    except OSError as exc:
        raise ConfigError("init", f"cannot write {show_path(target)}: {exc.strerror}") from exc
    return written
