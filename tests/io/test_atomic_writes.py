"""Files written whole (phaserkit._atomic): a temporary name beside the target, renamed into place
when complete; a failed or interrupted write leaves the earlier file and no temporary."""

from __future__ import annotations

import os
import signal
import stat
from pathlib import Path

import pytest

from phaserkit import _atomic


def leftovers(root: Path) -> list[str]:
    """Temporaries of _atomic anywhere under `root` ('.<name>.<8 hex>.tmp' or '.old')."""
    return sorted(str(p.relative_to(root)) for p in root.rglob(".*") if p.name.endswith((".tmp", ".old")))


def test_a_failed_write_leaves_the_earlier_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "r.json"
    target.write_text("earlier\n")
    with pytest.raises(RuntimeError):
        with _atomic.replacing(target) as fh:
            fh.write("a part of the new one")
            fh.flush()
            assert leftovers(tmp_path), "the part goes to a temporary beside the target"
            raise RuntimeError("stop")
    assert target.read_text() == "earlier\n"
    assert leftovers(tmp_path) == []
    _atomic.write_text(target, "new\n")
    assert target.read_text() == "new\n" and leftovers(tmp_path) == []


def test_a_replaced_file_keeps_its_mode_and_a_link_is_followed(tmp_path: Path) -> None:
    real = tmp_path / "real.csv"
    real.write_text("earlier")
    os.chmod(real, 0o640)
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    _atomic.write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640


def test_an_interrupt_during_the_write_removes_the_temporary(tmp_path: Path) -> None:
    target = tmp_path / "p.csv"
    target.write_text("earlier")
    with pytest.raises(KeyboardInterrupt):
        with _atomic.replacing(target) as fh:
            fh.write("1,2,3\n")
            os.kill(os.getpid(), signal.SIGINT)  # the default handler raises KeyboardInterrupt here
            fh.write("4,5,6\n")
    assert target.read_text() == "earlier" and leftovers(tmp_path) == []


def test_deferred_interrupts_hold_a_sigint_until_the_block_ends() -> None:
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with _atomic.deferred_interrupts():
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # many bytecodes: the handler would have run by now
                pass
            reached.append(True)
    assert reached == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_batch_puts_everything_in_place_together_or_nothing(tmp_path: Path) -> None:
    a, b, rep = tmp_path / "a.json", tmp_path / "b.csv", tmp_path / "rep"
    a.write_text("earlier a")
    with pytest.raises(RuntimeError):
        with _atomic.Batch() as out:
            out.write_text(a, "new a")
            out.write_text(b, "new b")
            (out.folder(rep) / "index.html").write_text("new page")
            raise RuntimeError("a later step failed")
    assert a.read_text() == "earlier a" and not b.exists() and not rep.exists()
    assert leftovers(tmp_path) == []
    with _atomic.Batch() as out:
        out.write_text(a, "new a")
        out.write_text(b, "new b")
        (out.folder(rep) / "index.html").write_text("new page")
        assert a.read_text() == "earlier a" and not b.exists() and not rep.exists()  # not before the end
    assert (a.read_text(), b.read_text(), (rep / "index.html").read_text()) == ("new a", "new b", "new page")
    assert leftovers(tmp_path) == []


def test_a_report_folder_is_swapped_whole(tmp_path: Path) -> None:
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "index.html").write_text("earlier page")
    (rep / "stale.png").write_text("a figure the new report does not draw")
    with _atomic.Batch() as out:
        (out.folder(rep) / "index.html").write_text("new page")
        assert (rep / "stale.png").exists()  # the earlier folder stays whole until the end
    assert sorted(p.name for p in rep.iterdir()) == ["index.html"]
    assert (rep / "index.html").read_text() == "new page" and leftovers(tmp_path) == []


def test_a_folder_holding_other_files_keeps_them(tmp_path: Path) -> None:
    """A folder with files no report writes (or the batch's own outputs) is not swapped away:
    the report's files are moved into it and nothing else is touched."""
    rep = tmp_path / "results"
    rep.mkdir()
    (rep / "notes.txt").write_text("the user's")
    (rep / "index.html").write_text("earlier page")
    with _atomic.Batch() as out:
        out.write_text(rep / "r.json", "new json")
        (out.folder(rep) / "index.html").write_text("new page")
    assert (rep / "notes.txt").read_text() == "the user's"
    assert (rep / "index.html").read_text() == "new page" and (rep / "r.json").read_text() == "new json"
    assert leftovers(tmp_path) == []


def test_a_batch_removes_the_parent_folders_it_made_when_it_fails(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError):
        with _atomic.Batch() as out:
            out.folder(tmp_path / "new" / "deeper" / "rep")
            assert (tmp_path / "new" / "deeper").is_dir()
            raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []


def test_discard_pending_removes_what_an_interrupted_cleanup_left(tmp_path: Path) -> None:
    out = _atomic.Batch()
    out.write_text(tmp_path / "a.json", "new")
    (out.folder(tmp_path / "rep") / "index.html").write_text("new page")
    assert len(leftovers(tmp_path)) == 2  # as if the batch's own clean-up had been cut short
    _atomic.discard_pending()
    assert list(tmp_path.iterdir()) == []
