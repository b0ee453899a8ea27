"""rocksight.cli.direct: plain `rocksight segment` calls parsed without typer give what typer gives, or go to typer."""

import subprocess
import sys
from pathlib import Path

import pytest
import typer.main

import rocksight.cli.segment as segment_module
from rocksight.cli import app, direct


def _typer_params(name: str) -> dict:
    group = typer.main.get_command(app)
    return {p.name: p for p in group.commands[name].params}


@pytest.mark.parametrize("command", sorted(direct.COMMANDS))
def test_spec_matches_the_typer_command(command):
    params = _typer_params(command)
    spec = {p.name: p for p in direct.COMMANDS[command][0]}
    assert set(spec) == set(params)
    for name, p in spec.items():
        click_param = params[name]
        assert set(p.flags) == set(click_param.opts) | set(click_param.secondary_opts) if p.flags \
            else click_param.param_type_name == "argument", name
        assert p.nargs == click_param.nargs, name
        assert p.required == click_param.required, name
        assert p.default == click_param.default, name


def _through_typer(argv, monkeypatch) -> dict:
    seen = {}
    monkeypatch.setattr(segment_module, "run_segment",
                        lambda *args: seen.update(zip(("cloud", "output", "config", "method", "center", "radius",
                                                       "summary"), args)))
    app(args=argv, prog_name="rocksight", standalone_mode=False)
    return seen


@pytest.mark.parametrize("argv", [
    ["segment", "in.ply", "-o", "out.ply"],
    ["segment", "-o", "out.ply", "in.ply"],
    ["segment", "a b/in.ply", "--output=o.ply", "--summary", "s.json", "--config", "c.toml"],
    ["segment", "in.ply", "-o", "o.ply", "--center", "1", "2.5", "3e-1", "--radius", "1.2"],
    ["segment", "in.ply", "-c", "x.toml", "-o", "o.ply", "--method", "region-growing", "--radius", ".5"],
    ["segment", "in.ply", "-o", "o.ply", "--method=magic", "--center", "+1", "0.", "2E2"],
    ["segment", "dossier/écarté.ply", "-o", "o.ply", "--radius", "1e400", "--center", "1e400", "0", "0"],
])
def test_plain_calls_parse_as_typer_parses_them(argv, monkeypatch):
    ours = direct.parse(argv[1:], direct.SEGMENT)
    assert ours is not None
    theirs = _through_typer(argv, monkeypatch)
    assert ours == theirs
    assert {k: type(v) for k, v in ours.items()} == {k: type(v) for k, v in theirs.items()}
    if ours["center"] is not None:
        assert [type(v) for v in ours["center"]] == [type(v) for v in theirs["center"]]


@pytest.mark.parametrize("argv", [
    [], ["--help"], ["in.ply"], ["in.ply", "-o"], ["in.ply", "-o", "o.ply", "--help"],
    ["in.ply", "-o", "o.ply", "-o", "p.ply"],  # repeated
    ["in.ply", "other.ply", "-o", "o.ply"],  # two positionals
    ["in.ply", "-o", "o.ply", "--center", "1", "2"],  # too few values
    ["in.ply", "-o", "o.ply", "--center", "-1", "2", "3"],  # a leading dash: typer decides
    ["in.ply", "-o", "o.ply", "--radius", "nan"], ["in.ply", "-o", "o.ply", "--radius", "1_0"],
    ["in.ply", "-o", "o.ply", "--radius", " 1"], ["in.ply", "-o", ""], ["in.ply", "-o=o.ply"],
    ["in.ply", "-oo.ply"], ["in.ply", "--", "-o", "o.ply"], ["in.ply", "-o", "o.ply", "--unknown", "1"],
    ["in.ply", "-o", "o.ply", "--center=1"],
])
def test_anything_else_goes_to_typer(argv):
    assert direct.parse(argv, direct.SEGMENT) is None


def test_direct_run_is_the_typer_run(tmp_path, boulders, capsys):
    from rocksight.cli import main
    from rocksight.io import read_cloud, write_cloud

    src = tmp_path / "in.ply"
    write_cloud(src, boulders[0])
    assert main(["segment", str(src), "-o", str(tmp_path / "a.ply")]) == 0  # direct
    # the same call in a form only typer parses (the short option's value attached): the same labels
    assert direct.parse([str(src), f"-o{tmp_path / 'b.ply'}"], direct.SEGMENT) is None
    assert main(["segment", str(src), f"-o{tmp_path / 'b.ply'}"]) == 0
    a, b = read_cloud(tmp_path / "a.ply"), read_cloud(tmp_path / "b.ply")
    assert (a.attributes["label"] == b.attributes["label"]).all()
    assert (a.attributes["cluster"] == b.attributes["cluster"]).all()
    capsys.readouterr()


def test_a_plain_segment_process_imports_no_typer(tmp_path, boulders):
    from rocksight.io import write_cloud

    src = tmp_path / "in.ply"
    write_cloud(src, boulders[0])
    code = ("import sys\nfrom rocksight.cli import main\n"
            f"assert main(['segment', {str(src)!r}, '-o', {str(tmp_path / 'o.ply')!r}]) == 0\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('typer', 'click', 'rich', 'pydantic')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
    assert Path(tmp_path / "o.ply").exists()
