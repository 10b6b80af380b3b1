"""Gesture XML reader: malformed files give one line naming file and point; unsafe XML is refused; fuzzing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from retarget.cli.main import main
from retarget.errors import InputError, RetargetError, UnknownNameError
from retarget.motion.path import JointPath
from retarget.formats.qtrobot_gesture import Gesture, parse, to_xml
from retarget.robot import QT_PARTS, stock_robot

HYP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

GOOD = """<gesture>
    <name>happy</name>
    <parts><part>left_arm</part><part>right_arm</part></parts>
    <duration>0.10</duration>
    <waypoints count="3">
        <point time="1549893042577720547">
            <LeftElbowRoll>-35.50</LeftElbowRoll><LeftShoulderPitch>88.30</LeftShoulderPitch>
            <LeftShoulderRoll>-60.60</LeftShoulderRoll><RightElbowRoll>-34.20</RightElbowRoll>
            <RightShoulderPitch>-87.60</RightShoulderPitch><RightShoulderRoll>-58.60</RightShoulderRoll>
        </point>
        <point time="1549893042627720547">
            <LeftElbowRoll>-35.40</LeftElbowRoll><LeftShoulderPitch>88.30</LeftShoulderPitch>
            <LeftShoulderRoll>-60.60</LeftShoulderRoll><RightElbowRoll>-34.20</RightElbowRoll>
            <RightShoulderPitch>-87.60</RightShoulderPitch><RightShoulderRoll>-58.60</RightShoulderRoll>
        </point>
        <point time="1549893042677720547">
            <LeftElbowRoll>-35.30</LeftElbowRoll><LeftShoulderPitch>88.30</LeftShoulderPitch>
            <LeftShoulderRoll>-60.60</LeftShoulderRoll><RightElbowRoll>-34.20</RightElbowRoll>
            <RightShoulderPitch>-87.60</RightShoulderPitch><RightShoulderRoll>-58.60</RightShoulderRoll>
        </point>
    </waypoints>
</gesture>
"""


def test_the_published_example_reads_as_degrees_and_nanoseconds() -> None:
    g = parse(GOOD, file="happy.xml")
    assert g.name == "happy" and g.parts == ("left_arm", "right_arm") and g.duration_s == 0.1
    assert g.joint_names == QT_PARTS["right_arm"] + QT_PARTS["left_arm"]
    np.testing.assert_allclose(g.times_s, [0.0, 0.05, 0.1])
    assert g.readings_deg[2, g.joint_names.index("LeftElbowRoll")] == -35.3


@pytest.mark.parametrize("edit, match", [
    (lambda s: s[:s.index("<waypoints")] + "</gesture>", "missing <waypoints>"),
    (lambda s: s.replace("<LeftShoulderPitch>88.30", "<LeftShoulderPitch>eighty", 1),
     r"point 1 \(time 1549893042577720547\): LeftShoulderPitch: 'eighty' is not a number"),
    (lambda s: s.replace("<RightElbowRoll>-34.20", "<RightElbowRoll>nan", 1), "point 1 .* not finite"),
    (lambda s: s.replace('time="1549893042677720547"', 'time="1549893042600000000"'),
     r"point 3 \(time 1549893042600000000\): time does not increase"),
    (lambda s: s.replace('time="1549893042627720547"', 'time="later"'), "point 2: time 'later' is not a number"),
    (lambda s: s.replace("LeftElbowRoll>-35.40</LeftElbowRoll", "LeftElbow>-35.40</LeftElbow", 1),
     r"unknown joint at .*happy.xml point 2 .*'LeftElbow'; valid: HeadYaw"),
    (lambda s: s.replace("<LeftShoulderRoll>-60.60</LeftShoulderRoll>", "", 1),
     "point 1 .* no value for LeftShoulderRoll"),
    (lambda s: s.replace("<LeftShoulderRoll>-60.60</LeftShoulderRoll>", "<HeadYaw>1</HeadYaw>", 1),
     "point 1 .* HeadYaw belongs to part head"),
    (lambda s: s.replace('count="3"', 'count="97"'), "count=\"97\" but 3 <point>"),
    (lambda s: s.replace("<part>left_arm</part>", "<part>tail</part>"),
     "unknown part in .*happy.xml 'tail'; valid: head, right_arm, left_arm"),
    (lambda s: s.replace("<duration>0.10</duration>", "<duration>long</duration>"),
     "<duration>: 'long' is not a number"),
    (lambda s: s.replace("<gesture>", "<motion>").replace("</gesture>", "</motion>"), "root element is <motion>"),
    (lambda s: s[: len(s) // 2], "malformed XML"),
])
def test_malformed_files_give_one_line_naming_file_and_point(tmp_path: Path, capsys, edit, match) -> None:
    p = tmp_path / "happy.xml"
    p.write_text(edit(GOOD))
    with pytest.raises(RetargetError, match=match) as err:
        JointPath.load(p, stock_robot("v1"))
    assert str(p) in str(err.value) or "happy.xml" in str(err.value)
    # the CLI: one line, exit 2, no traceback
    assert main(["time", str(p), "--out", str(tmp_path / "o.json")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "happy.xml" in lines[0] and "Traceback" not in lines[0]


def test_entity_expansion_and_external_entities_are_refused(tmp_path: Path) -> None:
    bomb = ('<?xml version="1.0"?><!DOCTYPE g [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;">'
            '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;">]><gesture><name>&c;</name></gesture>')
    with pytest.raises(InputError, match="unsafe XML refused"):
        parse(bomb, file="bomb.xml")
    secret = tmp_path / "secret.txt"
    secret.write_text("secret")
    ext = (f'<?xml version="1.0"?><!DOCTYPE g [<!ENTITY x SYSTEM "file://{secret}">]>'
           "<gesture><name>&x;</name></gesture>")
    with pytest.raises(InputError, match="unsafe XML refused"):
        parse(ext, file="ext.xml")


joint_value = st.floats(-140, 140, allow_nan=False).map(lambda v: round(v, 2))


@st.composite
def gestures(draw) -> Gesture:
    parts = draw(st.lists(st.sampled_from(list(QT_PARTS)), min_size=1, max_size=3, unique=True))
    joints = tuple(j for p in QT_PARTS if p in parts for j in QT_PARTS[p])
    n = draw(st.integers(2, 12))
    steps = draw(st.lists(st.integers(1, 10**9), min_size=n - 1, max_size=n - 1))
    t0 = draw(st.integers(0, 2**62))
    times = tuple(int(t) for t in np.cumsum([t0] + steps))
    values = np.array(draw(st.lists(st.lists(joint_value, min_size=len(joints), max_size=len(joints)),
                                    min_size=n, max_size=n)))
    name = draw(st.text("abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=12))
    return Gesture(name, tuple(parts), (times[-1] - times[0]) * 1e-9, times, joints, values)


@HYP
@given(g=gestures())
def test_random_valid_gestures_round_trip(g: Gesture) -> None:
    back = parse(to_xml(g), file="g.xml")
    assert back.name == g.name and set(back.parts) == set(g.parts) and back.times_ns == g.times_ns
    assert back.joint_names == g.joint_names
    np.testing.assert_allclose(back.readings_deg, g.readings_deg, atol=0.0051)


@HYP
@given(cut=st.integers(0, len(GOOD)), junk=st.text(max_size=20), where=st.integers(0, len(GOOD)))
def test_damaged_files_only_raise_retarget_errors(cut: int, junk: str, where: int) -> None:
    text = GOOD[:cut] if cut % 2 else GOOD[:where] + junk + GOOD[where:]
    try:
        parse(text, file="d.xml")
    except (InputError, UnknownNameError):
        pass


def test_values_beyond_one_turn_are_caught() -> None:
    with pytest.raises(InputError, match=r"point 2 .*LeftElbowRoll -3540 is beyond one turn"):
        parse(GOOD.replace("-35.40", "-3540"), file="rad.xml")
