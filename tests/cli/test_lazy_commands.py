"""`rocksight CMD` imports only CMD's module (rocksight.cli.COMMAND_MODULES): the map must match the registration."""

import subprocess
import sys

import rocksight.cli.commands  # noqa: F401  (every command registered)
from rocksight.cli import COMMAND_MODULES, app


def _module(command_info) -> str:
    return command_info.callback.__module__.rsplit(".", 1)[-1]


def test_every_command_is_registered_by_the_modules_its_name_maps_to():
    top = {info.name: _module(info) for info in app.registered_commands}
    groups = {info.name: {_module(c) for c in info.typer_instance.registered_commands} for info in app.registered_groups}
    assert set(top) | set(groups) == set(COMMAND_MODULES)
    for name, module in top.items():
        assert module in COMMAND_MODULES[name], name
    for name, modules in groups.items():
        assert modules and modules <= set(COMMAND_MODULES[name]), name


def test_segment_imports_no_other_command_and_nothing_heavy():
    code = ("import sys\nfrom rocksight.cli import main\nmain(['segment', '--help'])\n"
            "print(sorted(m for m in sys.modules if m.startswith('rocksight.cli.') "
            "or m.split('.')[0] in ('matplotlib', 'pinocchio', 'trimesh', 'rosbags', 'laspy', 'pypcd4')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "Usage: rocksight segment" in out
    # rocksight.cli.direct: the typer-free parser of plain calls, imported by every start
    assert out.strip().splitlines()[-1] == "['rocksight.cli.direct', 'rocksight.cli.segment']"
