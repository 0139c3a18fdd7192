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
