"""The order the workers take the test files in (`tests/file_order.py`): longest first, a file's
tests together and in their order, a file without recorded seconds first."""

from __future__ import annotations

import json
from types import SimpleNamespace

from tests import file_order


def test_files_go_longest_first_and_unknown_files_before_them(tmp_path, monkeypatch):
    durations = tmp_path / "durations.json"
    durations.write_text(json.dumps({"tests/test_a.py": 1.0, "tests/test_b.py": 30.0}))
    monkeypatch.setattr(file_order, "DURATIONS", durations)
    ids = ["tests/test_a.py::one", "tests/test_b.py::one", "tests/test_new.py::x", "tests/test_b.py::two"]
    items = [SimpleNamespace(nodeid=i) for i in ids]
    file_order.longest_first(items)
    assert [i.nodeid for i in items] == [
        "tests/test_new.py::x",
        "tests/test_b.py::one",
        "tests/test_b.py::two",
        "tests/test_a.py::one",
    ]


def test_recorded_seconds_are_summed_per_file_and_merged(tmp_path, monkeypatch):
    durations = tmp_path / "durations.json"
    durations.write_text(json.dumps({"tests/test_old.py": 5.0, "tests/test_a.py": 1.0}))
    monkeypatch.setattr(file_order, "DURATIONS", durations)
    recorder = file_order.Recorder()
    for nodeid, seconds in [("tests/test_a.py::x", 2.0), ("tests/test_a.py::y", 0.5), ("tests/test_c.py::z", 1.25)]:
        recorder.add(SimpleNamespace(nodeid=nodeid, duration=seconds))
    recorder.save()
    merged = json.loads(durations.read_text())
    assert merged == {"tests/test_a.py": 2.5, "tests/test_c.py": 1.25, "tests/test_old.py": 5.0}


def test_the_shipped_list_names_only_test_files_that_exist():
    from pathlib import Path

    root = Path(file_order.__file__).resolve().parents[1]
    assert file_order.recorded(), "tests/durations.json is empty or unreadable"
    missing = [name for name in file_order.recorded() if not (root / name).is_file()]
    assert not missing, f"tests/durations.json names files that are gone: {missing}"
