"""Files written by Windows editors start with a UTF-8 byte-order mark: parameter files and mission files read the
same with it as without it (before, the BOM became part of the first parameter's name, and a .plan failed to
parse); a mission file too large to be one is refused by name."""
from pathlib import Path

import pytest

from flightstack.parameters import ParameterRegistry
from flightstack.parameters.files import parse_param_file
from tools.gcs.mission_files import MAX_FILE_BYTES, MissionFileError, read_mission

REPO = Path(__file__).resolve().parents[1]
BOM = b"\xef\xbb\xbf"


def test_a_parameter_file_with_a_bom_reads_as_without(tmp_path):
    text = b"POS_KP_X 4.5\r\nPOS_KP_Y,3.25\r\n"
    plain, marked = tmp_path / "plain.parm", tmp_path / "bom.parm"
    plain.write_bytes(text)
    marked.write_bytes(BOM + text)
    assert [(e.name, e.value) for e in parse_param_file(marked)] == [(e.name, e.value) for e in parse_param_file(plain)]
    reg = ParameterRegistry()
    reg.load_file(marked)
    assert reg.get("POS_KP_X") == pytest.approx(4.5) and reg.get("POS_KP_Y") == pytest.approx(3.25)


@pytest.mark.parametrize("name", ["square.plan", "square.waypoints"])
def test_a_mission_file_with_a_bom_reads_as_without(tmp_path, name):
    src = REPO / "tools" / "sitl" / "missions" / name
    marked = tmp_path / name
    marked.write_bytes(BOM + src.read_bytes())
    items = read_mission(src)
    assert len(items) > 1 and read_mission(marked) == items


def test_a_mission_file_past_the_size_limit_is_refused(tmp_path):
    huge = tmp_path / "huge.waypoints"
    with open(huge, "wb") as f:
        f.write(b"QGC WPL 110\n")
        f.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(MissionFileError, match="larger than 16 MiB; not a mission file"):
        read_mission(huge)
