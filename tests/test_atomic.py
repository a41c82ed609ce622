"""The one atomic-write helper (signloc.atomic) every command writes through."""

from __future__ import annotations

import os
import stat

import pytest

from signloc.atomic import atomic_open, atomic_path, check_writable, ensure_dir, write_text
from signloc.errors import SignlocError
from signloc.sequence import ResultWriter


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    p = tmp_path / "out.jsonl"
    write_text(p, "good\n")
    with pytest.raises(RuntimeError), atomic_open(p) as fh:
        fh.write("partial")
        raise RuntimeError("crash half-way")
    assert p.read_text() == "good\n"
    assert os.listdir(tmp_path) == ["out.jsonl"]
    with ResultWriter(p) as w:  # the result writer commits on a clean close only
        w.write({"event": 0, "node": 1})
    assert p.read_text() == '{"event": 0, "node": 1}\n'
    with pytest.raises(KeyError), ResultWriter(p) as w:
        w.write({"event": 5, "node": 2})
        raise KeyError("boom")
    assert p.read_text() == '{"event": 0, "node": 1}\n'
    assert os.listdir(tmp_path) == ["out.jsonl"]


def test_new_files_get_the_usual_permissions_and_keep_their_suffix(tmp_path):
    with atomic_path(tmp_path / "sub" / "fig.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path / "sub"
        tmp.write_bytes(b"png")
    mode = stat.S_IMODE((tmp_path / "sub" / "fig.png").stat().st_mode)
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask


def test_unwritable_paths_are_bad_input(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    for bad, why in ((f / "out.json", "a parent of it is a file"), (tmp_path, "it is a folder")):
        with pytest.raises(SignlocError, match=why):
            check_writable(bad, what="metrics")
    with pytest.raises(SignlocError, match="a file exists where a folder is needed"):
        ensure_dir(f)
    with pytest.raises(SignlocError, match="cannot write results"):
        ResultWriter(f / "r.jsonl")
    assert f.read_text() == "x"


def test_a_fifo_is_written_in_place_and_a_link_keeps_pointing_to_the_new_file(tmp_path):
    """A rename over a device or FIFO replaced the node itself (as root, `--out /dev/full`
    turned /dev/full into a plain file); a rename over a link replaced the link."""
    import threading

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    write_text(fifo, "streamed\n")
    reader.join(10)
    assert got == ["streamed\n"] and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(os.listdir(tmp_path)) == ["pipe"]  # no temp file left beside it
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    assert sorted(os.listdir(tmp_path)) == ["link.json", "pipe", "real.json"]


def test_a_device_that_refuses_the_write_is_bad_input(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    with pytest.raises(SignlocError, match="cannot write metrics"):
        write_text("/dev/full", "x" * 100, what="metrics")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_a_replaced_file_keeps_its_mode(tmp_path):
    out = tmp_path / "secret.json"
    out.write_text("old")
    os.chmod(out, 0o600)
    write_text(out, "new")
    assert out.read_text() == "new"
    assert stat.S_IMODE(out.stat().st_mode) == 0o600


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0,
                    reason="planting a link owned by another user needs root")
def test_a_link_owned_by_another_user_is_not_followed(tmp_path):
    target = tmp_path / "victim.txt"
    target.write_text("precious")
    link = tmp_path / "out.jsonl"
    link.symlink_to(target)
    os.lchown(link, 12345, 12345)
    with pytest.raises(SignlocError, match="owned by another user"):
        write_text(link, "overwritten")
    assert target.read_text() == "precious"


def test_a_stream_is_never_the_same_path_as_an_input(tmp_path):
    from signloc.atomic import check_not_input

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    check_not_input(fifo, "results", {"--sequence": fifo})  # one tty both ways: fine
    f = tmp_path / "a.jsonl"
    f.write_text("x")
    with pytest.raises(SignlocError, match="same path"):
        check_not_input(f, "results", {"--sequence": f})
