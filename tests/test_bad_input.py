"""Every fault in a robot file gives one line naming the file, the key and what is wrong."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

import flexjoint as fj
from flexjoint.cli import main


def error_of(path, **kw) -> str:
    with pytest.raises(fj.RobotFileError) as exc:
        fj.derive(fj.load_robot(path, **kw))
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(str(path))
    return msg


def test_not_toml(write_robot):
    p = write_robot("name = tomei\n[model\n")
    assert "not valid TOML" in error_of(p)


def test_unknown_key(write_robot, two_link):
    p = write_robot(two_link().replace("[model]", "[model]\nB4 = 1"))
    msg = error_of(p)
    assert "model.B4: unknown key" in msg


def test_unknown_key_suggests(write_robot, two_link):
    p = write_robot(two_link().replace("[parameters]", "[paramters]"))
    msg = error_of(p)
    assert "paramters: unknown key (did you mean 'parameters'?)" in msg


def test_missing_parameter_in_a_set(write_robot, tomei_text):
    text = tomei_text.replace("a5 = 11.743\n", "", 1)
    msg = error_of(write_robot(text))
    assert "parameter_sets.payload_0kg.values.a5: missing parameter" in msg


def test_expression_does_not_parse(write_robot, two_link):
    p = write_robot(two_link().replace('"m3 + m4*cos(q1_2)", "m3"]', '"m3 + m4*cos(q1_2", "m3"]'))
    msg = error_of(p)
    assert "model.B1[2][1]" in msg and "does not parse" in msg


def test_caret_is_not_power(write_robot, two_link):
    msg = error_of(write_robot(two_link().replace('B3 = ["j1", "j2"]', 'B3 = ["j1^2", "j2"]')))
    assert "model.B3[1]" in msg and "write '**'" in msg


def test_unknown_symbol(write_robot, two_link):
    p = write_robot(two_link().replace('U1 = "g1*sin(q1_1)', 'U1 = "g3*sin(q1_1)'))
    msg = error_of(p)
    assert "model.U1" in msg and "unknown symbol 'g3'" in msg


def test_unknown_function(write_robot, two_link):
    p = write_robot(two_link().replace('U1 = "g1*sin(q1_1)', 'U1 = "g1*sinh(q1_1)'))
    assert "unknown function 'sinh'" in error_of(p)


def test_B_not_symmetric(write_robot, two_link):
    p = write_robot(two_link().replace('["m3 + m4*cos(q1_2)", "m3"]', '["m3 + m2*cos(q1_2)", "m3"]'))
    msg = error_of(p)
    assert "model.B1[1][2]: B is not symmetric" in msg


def test_B_symmetric_up_to_trig_identity_is_accepted(write_robot, two_link):
    text = two_link().replace('["m3 + m4*cos(q1_2)", "m3"]',
                              '["m3*(sin(q1_2)**2 + cos(q1_2)**2) + m4*cos(q1_2)", "m3"]')
    fj.derive(fj.load_robot(write_robot(text)))  # no error: symmetric after simplification


def test_B_depends_on_q2(write_robot, two_link):
    p = write_robot(two_link().replace('"m1 + m2*cos(q1_2)"', '"m1 + m2*cos(q2_2)"'))
    msg = error_of(p)
    assert "model.B1[1][1]" in msg and "depends on 'q2_2'" in msg


def test_B3_not_constant(write_robot, two_link):
    msg = error_of(write_robot(two_link().replace('B3 = ["j1", "j2"]', 'B3 = ["j1*cos(q1_1)", "j2"]')))
    assert "model.B3[1]" in msg and "B3 must be constant" in msg


def test_B3_not_diagonal(write_robot, two_link):
    p = write_robot(two_link().replace('B3 = ["j1", "j2"]', 'B3 = [["j1", "c"], ["c", "j2"]]'))
    msg = error_of(p)
    assert "model.B3[1][2]" in msg and "B3 must be diagonal" in msg


def test_stiffness_not_positive(write_robot, two_link):
    msg = error_of(write_robot(two_link().replace("k2 = 100.0", "k2 = -5.0")))
    assert "model.Ke[2]" in msg and "must be positive" in msg


def test_wrong_matrix_shape(write_robot, two_link):
    msg = error_of(write_robot(two_link().replace('B2 = [["0", "c"], ["0", "0"]]', 'B2 = [["0", "c"]]')))
    assert "model.B2: expected 2 rows" in msg


def test_missing_key(write_robot, two_link):
    msg = error_of(write_robot(two_link().replace('Ke = ["k1", "k2"]', "")))
    assert "model.Ke: missing" in msg


def test_no_such_payload():
    with pytest.raises(fj.RobotFileError, match=r"no set with payload = 2 kg"):
        fj.load_robot("tomei1991", payload=2)


def test_no_such_variant():
    with pytest.raises(fj.RobotFileError, match=r"no variant 'b7'"):
        fj.load_robot("tomei1991", variant="b7")


def test_reserved_parameter_name(write_robot, two_link):
    text = two_link().replace("c = 0.1", "E = 0.1").replace('"0", "c"]', '"0", "E"]')
    assert "parameters.E: not usable as a symbol name" in error_of(write_robot(text))


def test_no_such_file():
    with pytest.raises(fj.RobotFileError, match="no such file"):
        fj.load_robot("does/not/exist.toml")


def test_cli_prints_one_line_and_exits_2(write_robot, two_link, capsys):
    p = write_robot(two_link().replace("k2 = 100.0", "k2 = 0"))
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(r"flexjoint: error: .*robot\.toml: model\.Ke\[2\]: .*must be positive.*", err)


def test_console_script_no_traceback(write_robot, two_link):
    p = write_robot(two_link().replace("[model]", "[model]\nfoo = 1"))
    proc = subprocess.run([sys.executable, "-m", "flexjoint", "derive", str(p)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "model.foo: unknown key" in proc.stderr
