"""The shipped configs: found by name, copied out by ``exohil init``, and inside the wheel.

The wheel test builds the wheel (``pip wheel --no-deps``), installs it with ``--no-deps`` into
a fresh venv in a temporary folder whose dependencies come from this checkout's environment
(a ``.pth`` line: offline, nothing downloaded), and runs the README's main job from another
folder: the run must read the configs inside the installed package, not this checkout's.
"""

import json
import os
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from exohil_support import REPO_ROOT

from exohil.config import load_config
from exohil.config_lookup import find_config, init_config_dir, shipped_config_dir, shipped_names
from exohil.errors import ConfigError


def test_shipped_names_resolve_with_or_without_suffix() -> None:
    assert "emulated" in shipped_names() and "templates/mit_can0" in shipped_names()
    assert "motors/mit" not in shipped_names()
    src = find_config("emulated")
    assert src.path == shipped_config_dir() / "emulated.yaml" and src.shipped == "emulated"
    assert find_config("templates/cia402_can0.yaml").shipped == "templates/cia402_can0"


def test_a_file_wins_and_nothing_is_read_from_the_current_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    mine = tmp_path / "emulated"
    mine.write_text("description: mine\n", encoding="utf-8")
    assert find_config(str(mine)).shipped is None
    monkeypatch.chdir(tmp_path)
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "only_here.yaml").write_text("description: x\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"neither a file nor a shipped config .*emulated"):
        find_config("only_here")
    with pytest.raises(ConfigError, match="neither a file"):
        find_config("../config/emulated")


def test_init_writes_a_starter_set_that_checks(tmp_path: Path) -> None:
    from exohil.app import check_config

    written = init_config_dir(tmp_path / "lab")
    names = {p.relative_to(tmp_path / "lab").as_posix() for p in written}
    assert {"emulated.yaml", "templates/mit_can0.yaml", "motors/mit.yaml"} <= names
    assert "templates/mit_can0.calibration.yaml" in names
    assert "trajectories/reach_to_mouth.csv" in names  # emulated_human_arm_file.yaml's motion
    path = tmp_path / "lab" / "emulated.yaml"
    check_config(load_config(path), path.parent)
    path = tmp_path / "lab" / "emulated_human_arm_file.yaml"
    check_config(load_config(path), path.parent)
    with pytest.raises(ConfigError, match=r"exists .*--force"):
        init_config_dir(tmp_path / "lab")
    assert init_config_dir(tmp_path / "lab", force=True) == written


@pytest.mark.slow
def test_the_wheel_runs_the_main_job_outside_the_checkout(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), "."],
        cwd=REPO_ROOT,
        check=True,
        capture_output=True,
    )
    (wheel,) = wheels.glob("exohil-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
    )
    # the dependencies from this environment, after the venv's own site-packages
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    deps = [sysconfig.get_paths()["purelib"], *site.getsitepackages()]
    (Path(purelib) / "exohil_test_deps.pth").write_text("\n".join(deps) + "\n", encoding="utf-8")
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    proc = subprocess.run(
        [str(venv / "bin" / "exohil"), "run", "--duration", "2", "--no-telemetry"],
        cwd=work,
        env=env,
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (summary_path,) = (work / "runs").glob("*/summary.json")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    config_file = Path(summary["config_file"])
    assert config_file.name == "emulated.yaml"
    assert config_file.is_relative_to(Path(purelib)), config_file
    assert summary["config_shipped"] is True
    assert "IAE" in proc.stdout


def test_cli_takes_shipped_names_and_refuses_to_write_into_the_package(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from exohil.cli import main

    assert main(["check", "emulated"]) == 0
    assert capsys.readouterr().out.startswith(f"{shipped_config_dir() / 'emulated.yaml'}: OK")
    with pytest.raises(SystemExit) as info:
        main(["check", "no_such_config"])
    assert info.value.code == 2
    assert "neither a file nor a shipped config" in capsys.readouterr().err
    assert main(["zero", "--config", "emulated_bringup", "--joint", "1"]) == 2
    assert "is a shipped config: `exohil init DIR`" in capsys.readouterr().err
    assert main(["init", str(tmp_path / "lab")]) == 0
    assert "exohil init: " in capsys.readouterr().out
    assert main(["init", str(tmp_path / "lab")]) == 2
    assert "--force" in capsys.readouterr().err
