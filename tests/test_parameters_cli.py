"""`dragon param docs|defaults|check` through tools.cli.main, and clean printing of ParameterError."""
import sys
import types

import pytest

import tools.cli as cli
from flightstack.parameters import ParameterError, defaults_parm_text, parameter_docs_markdown
from params.robot_description import DescriptionError


@pytest.fixture
def dragon(monkeypatch):
    """tools.cli.main with only the `param` subcommand registered (other rooms' subcommands may not exist yet)."""
    monkeypatch.setattr(cli, "COMMANDS", {"param": "tools.cmd_param"})
    return cli.main


def test_docs_to_stdout_and_file(dragon, capsys, tmp_path):
    assert dragon(["param", "docs"]) == 0
    assert capsys.readouterr().out == parameter_docs_markdown()
    out = tmp_path / "params.md"
    assert dragon(["param", "docs", "--out", str(out)]) == 0
    assert out.read_text() == parameter_docs_markdown()
    assert capsys.readouterr().out == ""


def test_defaults_to_stdout_and_file(dragon, capsys, tmp_path):
    assert dragon(["param", "defaults"]) == 0
    assert capsys.readouterr().out == defaults_parm_text()
    out = tmp_path / "d.parm"
    assert dragon(["param", "defaults", "--out", str(out)]) == 0
    assert out.read_text() == defaults_parm_text()


def test_unwritable_output_is_a_clean_error(dragon, capsys, tmp_path):
    assert dragon(["param", "docs", "--out", str(tmp_path / "no" / "such" / "dir.md")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dragon: cannot write ") and "Traceback" not in err


def test_check_good_file(dragon, capsys, tmp_path):
    path = tmp_path / "ok.params"
    path.write_text("1\t1\tPOS_KP_X\t4\t9\n1\t1\tLOOP_RATE_HZ\t200\t6\n")
    assert dragon(["param", "check", str(path)]) == 0
    assert "OK, 2 parameter(s) valid" in capsys.readouterr().out


def test_check_bad_file_prints_every_problem(dragon, capsys, tmp_path):
    path = tmp_path / "bad.parm"
    path.write_text("POS_KP_X 4\nATT_KP_R 75\nNOPE 1\n")
    assert dragon(["param", "check", str(path)]) == 1
    out = capsys.readouterr()
    lines = out.out.splitlines()
    assert lines == [f"{path}:2: ATT_KP_R = 75 is out of range [0, 50] 1/s^2",
                     f"{path}:3: unknown parameter NOPE (value 1)"]
    assert "2 problem(s)" in out.err

    malformed = tmp_path / "malformed.parm"
    malformed.write_text("POS_KP_X 4 5\npos_kp_y 1\n")
    assert dragon(["param", "check", str(malformed)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"{malformed}:1: malformed line")
    assert lines[1].startswith(f"{malformed}:2: parameter name 'pos_kp_y'")


def test_check_missing_file(dragon, capsys, tmp_path):
    assert dragon(["param", "check", str(tmp_path / "absent.parm")]) == 1
    assert "cannot read parameter file" in capsys.readouterr().out


@pytest.mark.parametrize("error", [ParameterError, DescriptionError])
def test_main_prints_user_errors_from_handlers(monkeypatch, capsys, error):
    # a handler's ParameterError/DescriptionError becomes 'dragon: <message>' with exit status 2, not a traceback
    def register(sub):
        def handler(args):
            raise error("POS_KP_X = 99 is out of range [0, 50] 1/s^2")
        sub.add_parser("boom").set_defaults(handler=handler)
    monkeypatch.setitem(sys.modules, "fake_cmd_boom", types.SimpleNamespace(register=register))
    monkeypatch.setattr(cli, "COMMANDS", {"boom": "fake_cmd_boom"})
    assert cli.main(["boom"]) == 2
    assert capsys.readouterr().err == "dragon: POS_KP_X = 99 is out of range [0, 50] 1/s^2\n"


def test_param_requires_an_action(dragon, capsys):
    with pytest.raises(SystemExit) as info:
        dragon(["param"])
    assert info.value.code == 2
