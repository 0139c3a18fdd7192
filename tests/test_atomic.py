import pytest

from servoid.atomic import atomic_paths
from servoid.errors import ServoidError


def test_atomic_paths_writes_every_file_or_none(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.png"
    with pytest.raises(RuntimeError):
        with atomic_paths([a, b]) as (ta, tb):
            ta.write_text("a")
            raise RuntimeError("the figure failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    with atomic_paths([a, b]) as (ta, tb):
        ta.write_text("a")
        tb.write_text("b")
    assert a.read_text() == "a" and b.read_text() == "b"
    with atomic_paths([]) as tmps:
        assert tmps == []


def test_atomic_paths_refuses_a_target_given_twice(tmp_path):
    # the two temporary files of one target were renamed in turn: the empty one replaced the written one
    x = tmp_path / "x.json"
    with pytest.raises(ServoidError, match=r"output '.*x\.json' is given twice .*give each output its own file name"):
        atomic_paths([str(x), str(tmp_path / "." / "x.json")])
    assert not x.exists() and list(tmp_path.iterdir()) == []


def test_atomic_paths_checks_every_target_before_the_first_rename(tmp_path):
    # the members were renamed one by one, last first: a first target that turned into a folder while the block ran
    # failed after the others had been renamed into place (a partial set)
    a, b = tmp_path / "a.json", tmp_path / "b.png"
    with pytest.raises(ServoidError, match=r"a\.json"):
        with atomic_paths([a, b]) as (ta, tb):
            ta.write_text("a")
            tb.write_text("b")
            a.mkdir()
    assert not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"] and a.is_dir()


def test_a_ctrl_c_between_the_renames_waits_for_the_last(tmp_path, monkeypatch):
    """An interrupt that arrives while the set is renamed into place is raised after the last rename: the whole set
    is there (it was raised from the first rename, leaving part of the set)."""
    import os
    import signal

    import pytest

    import servoid.atomic as atomic

    real = os.replace
    calls = []

    def replace_and_interrupt(src, dst):
        real(src, dst)
        calls.append(dst)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)

    import threading

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach the main thread only")
    monkeypatch.setattr(atomic.os, "replace", replace_and_interrupt)
    # Python's own Ctrl-C handler, whatever the test runner's worker installed
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    a, b = tmp_path / "a.json", tmp_path / "b.png"
    try:
        with pytest.raises(KeyboardInterrupt):
            with atomic.atomic_paths([a, b]) as (ta, tb):
                ta.write_text("1")
                tb.write_text("2")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(calls) == 2 and a.read_text() == "1" and b.read_text() == "2"


def _disk_full_after(monkeypatch, calls: int):
    """``Path.write_bytes`` as on a disk that fills up: the first ``calls - 1`` writes succeed, the next writes
    half of its bytes and fails as the kernel's ENOSPC does, with no file name."""
    import errno
    from pathlib import Path

    real = Path.write_bytes
    count = []

    def write_bytes(self, data):
        count.append(self)
        if len(count) < calls:
            return real(self, data)
        real(self, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", write_bytes)


def test_a_disk_that_fills_while_an_output_is_written_names_the_output_and_keeps_the_old_one(tmp_path, monkeypatch):
    # the write's OSError names no file: "servoid: error: No space left on device (output)" named neither the file
    # nor its folder
    from servoid.atomic import atomic_write_text

    target = tmp_path / "result.json"
    target.write_text("the complete result of the last run")
    _disk_full_after(monkeypatch, 1)
    with pytest.raises(OSError) as info:
        atomic_write_text(target, "x" * 1000)
    assert info.value.filename == str(target) and "No space left" in str(info.value)
    assert target.read_text() == "the complete result of the last run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_a_disk_that_fills_while_a_set_is_written_names_the_member_and_writes_none(tmp_path, monkeypatch):
    from servoid.atomic import atomic_write_text

    a, b = tmp_path / "summary.csv", tmp_path / "rows.csv"
    _disk_full_after(monkeypatch, 2)
    with pytest.raises(OSError) as info:
        with atomic_paths([a, b]) as (ta, tb):
            atomic_write_text(ta, "a" * 100)
            atomic_write_text(tb, "b" * 100)
    assert info.value.filename == str(b)
    assert list(tmp_path.iterdir()) == []


def test_an_unnamed_error_in_the_block_of_a_set_is_not_pinned_on_a_member(tmp_path):
    # several files are written in the block: an error that names none may come from any of them
    import errno

    with pytest.raises(OSError) as info:
        with atomic_paths([tmp_path / "a.csv", tmp_path / "b.png"]):
            raise OSError(errno.EIO, "Input/output error")
    assert info.value.filename is None and list(tmp_path.iterdir()) == []
