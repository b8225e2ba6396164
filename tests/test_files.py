"""Atomic writes and the output folder's lock, manifest and checks (robustmbs._files)."""

from __future__ import annotations

import errno
import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from robustmbs import _files
from robustmbs._files import LOCK_NAME, OutputError, OutputFolder, atomic_path, write_bytes, write_text
from robustmbs.errors import InputError


def test_write_text_replaces_the_file_and_leaves_no_temporary(tmp_path):
    f = tmp_path / "summary.json"
    write_text(f, "old")
    write_text(f, "new é")
    assert f.read_text("utf-8") == "new é"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_disk_full_leaves_the_previous_file_and_names_it(tmp_path, monkeypatch):
    f = tmp_path / "summary.json"
    write_text(f, '{"ok": true}')
    real_fsync = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(_files.os, "fsync", full)
    with pytest.raises(OutputError, match=r"could not write '.*summary.json': the disk is full \(ENOSPC\)"):
        write_text(f, "x" * 1000)
    monkeypatch.setattr(_files.os, "fsync", real_fsync)
    assert f.read_text() == '{"ok": true}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
    assert issubclass(OutputError, InputError)


def test_a_file_size_limit_leaves_the_previous_file_intact(tmp_path):
    # A real write beyond RLIMIT_FSIZE (EFBIG once SIGXFSZ is ignored), in a subprocess.
    f = tmp_path / "study.nc"
    write_bytes(f, b"previous good output")
    code = textwrap.dedent(f"""
        import resource, signal, sys
        from robustmbs._files import OutputError, write_bytes, atomic_path
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        for how in ("bytes", "path"):
            try:
                if how == "bytes":
                    write_bytes({str(f)!r}, b"y" * 100000)
                else:
                    with atomic_path({str(f)!r}) as tmp:
                        with open(tmp, "wb") as fh:
                            fh.write(b"z" * 100000)
            except OutputError as exc:
                print(how, exc)
            else:
                sys.exit("no error for " + how)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("exceeds the size limit (EFBIG)") == 2, out.stdout
    assert f.read_bytes() == b"previous good output"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.nc"]


def test_atomic_path_serves_writers_that_take_a_path(tmp_path):
    f = tmp_path / "fig.png"
    with atomic_path(f) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp.name.startswith(".")
        tmp.write_bytes(b"png")
    assert f.read_bytes() == b"png"
    with pytest.raises(OutputError, match=r"fig.png.*ValueError: writer broke"):
        with atomic_path(f) as tmp:
            tmp.write_bytes(b"partial")
            raise ValueError("writer broke")
    assert f.read_bytes() == b"png" and sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]


def test_a_second_owner_is_refused_naming_the_holder(tmp_path):
    with OutputFolder(tmp_path / "out", run_id="first") as first:
        assert json.loads(first.lock_path.read_text())["pid"] == os.getpid()
        # a live process (this one, seen from another run: a different PID in the lock)
        lock = json.loads(first.lock_path.read_text())
        assert lock["host"] == socket.gethostname() and lock["run_id"] == "first"
        code = f"from robustmbs._files import OutputFolder; OutputFolder({str(tmp_path / 'out')!r}).acquire()"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
        assert out.returncode != 0
        assert f"in use by run first (PID {os.getpid()} on host {socket.gethostname()}" in out.stderr
    assert not (tmp_path / "out" / LOCK_NAME).exists()  # released
    OutputFolder(tmp_path / "out").acquire().release()


def test_a_stale_lock_is_taken_over(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)  # that process has exited
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text(json.dumps({"pid": pid, "host": socket.gethostname(), "run_id": "old"}))
    with OutputFolder(out, run_id="new") as folder:
        assert folder.holder()["run_id"] == "new"
    # a lock from another host is never taken over; an unreadable one is refused too
    (out / LOCK_NAME).write_text(json.dumps({"pid": pid, "host": "elsewhere", "run_id": "remote"}))
    with pytest.raises(OutputError, match=r"in use by run remote .* on host elsewhere"):
        OutputFolder(out).acquire()
    (out / LOCK_NAME).write_text("garbage")
    with pytest.raises(OutputError, match=r"lock file that cannot be read"):
        OutputFolder(out).acquire()


def test_a_run_deletes_only_what_it_wrote(tmp_path):
    out = tmp_path / "out"
    with OutputFolder(out) as folder:
        folder.write_text("summary.json", "{}")
        folder.subfolder("figures")
        folder.write_text("figures/fig2.csv", "x")
        with folder.atomic_path("study.nc") as tmp:
            tmp.write_bytes(b"nc")
    (out / "my_notes.txt").write_text("the user's")
    (out / "figures" / "mine.png").write_bytes(b"user")
    with OutputFolder(out) as folder:
        assert folder.written() == {"summary.json", "figures/fig2.csv", "study.nc"}
        assert folder.remove_written("figures") == ["figures/fig2.csv"]
        assert sorted(folder.remove_written()) == ["study.nc", "summary.json"]
        assert folder.written() == set()
    assert (out / "my_notes.txt").read_text() == "the user's" and (out / "figures" / "mine.png").exists()
    assert not (out / "summary.json").exists()


def test_output_paths_that_cannot_serve_are_refused(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(OutputError, match=r"`out` must be a folder, got the file"):
        OutputFolder(f)
    out = tmp_path / "out"
    out.mkdir()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "samples").symlink_to(elsewhere)
    with pytest.raises(OutputError, match=r"samples' is a link to .*elsewhere.*outside the output folder"):
        OutputFolder(out).subfolder("samples")
    (out / "inside").mkdir()
    (out / "alias").symlink_to(out / "inside")
    assert OutputFolder(out).subfolder("alias").resolve() == (out / "inside").resolve()
    (out / "plain").write_text("x")
    with pytest.raises(OutputError, match=r"must be a folder, got a file"):
        OutputFolder(out).subfolder("plain")
    with pytest.raises(InputError, match=r"relative folder name"):
        OutputFolder(out).subfolder("../x")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_an_unwritable_folder_is_refused(tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        with pytest.raises(OutputError, match=r"is not writable: permission denied"):
            OutputFolder(out)
    finally:
        out.chmod(0o700)


def test_the_store_clears_only_its_own_files(tmp_path):
    from robustmbs.stochastic import BlockResult, SerialExecutor, run_monte_carlo
    from robustmbs.stochastic._store import BlockStore

    def ev(block):
        return BlockResult({"x": block.indices.astype(float)})

    store = tmp_path / "samples"
    run_monte_carlo(ev, n_samples=6, seed=1, block_size=3, executor=SerialExecutor(), store=store)
    (store / "README.txt").write_text("the user's")
    (store / "block-0000000000-0000000003.nc.damaged").write_bytes(b"x")
    assert BlockStore(store).clear() == ["README.txt"]
    assert sorted(p.name for p in Path(store).iterdir()) == ["README.txt"]
