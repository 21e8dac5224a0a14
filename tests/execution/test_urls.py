"""fsspec URLs as inputs and outputs: file:// on a real cluster, another protocol's put path, a missing package."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import fsspec
import pytest

from rina_logs.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import make_logs
from test_cluster import assert_same_runs


@pytest.fixture
def runs(tmp_path: Path) -> Path:
    """Return a folder of two imported Runs (small twin-like logs, imported in this process)."""
    make_logs(tmp_path / "logs", 2)
    assert main(["import", str(tmp_path / "logs"), "--out", str(tmp_path / "runs"), "--jobs", "1"]) == 0
    return tmp_path / "runs"


def test_estimate_reads_and_writes_file_urls_on_a_cluster(cluster, runs: Path, tmp_path: Path) -> None:
    assert main(["estimate", str(runs), "--out", str(tmp_path / "serial"), "--jobs", "1"]) == 0
    out_url = (tmp_path / "dask").as_uri()
    assert out_url.startswith("file:///")
    argv = ["estimate", runs.as_uri(), "--out", out_url, "--scheduler", str(cluster.scheduler_file)]
    assert main(argv) == 0
    assert_same_runs(tmp_path / "serial", tmp_path / "dask")
    assert main(argv) == 0  # file:// is the local file system: resume records work there as for paths


def test_estimate_through_another_protocol_puts_whole_files(runs: Path, tmp_path: Path, capsys) -> None:
    # memory:// lives in this process only, so --jobs 1; it goes through the same get / put / rename as sftp:// would
    mem = fsspec.filesystem("memory")
    for p in sorted(runs.glob("*.parquet")):
        mem.pipe_file(f"/in/{p.name}", p.read_bytes())
    assert main(["estimate", str(runs), "--out", str(tmp_path / "serial"), "--jobs", "1"]) == 0
    assert main(["estimate", "memory://in", "--out", "memory://out", "--jobs", "1"]) == 0
    assert "memory://in/log0.parquet -> memory://out/log0.parquet" in capsys.readouterr().out
    listed = sorted(Path(p).name for p in mem.ls("/out", detail=False))
    assert listed == [".tasks", "log0.parquet", "log1.parquet"]  # no temporary name left beside them
    names = listed[1:]
    # the resume records live at the URL too: a rerun does no work
    assert sorted(Path(p).name for p in mem.ls("/out/.tasks", detail=False)) == [f"{n}.json" for n in names]
    assert main(["estimate", "memory://in", "--out", "memory://out", "--jobs", "1"]) == 0
    cap = capsys.readouterr()
    assert "->" not in cap.out and "estimate: skipped 2 of 2" in cap.err
    for name in names:
        (tmp_path / "back").mkdir(exist_ok=True)
        (tmp_path / "back" / name).write_bytes(mem.cat_file(f"/out/{name}"))
    assert_same_runs(tmp_path / "serial", tmp_path / "back")
    mem.rm("/in", recursive=True)
    mem.rm("/out", recursive=True)


@pytest.mark.skipif(importlib.util.find_spec("s3fs") is not None, reason="s3fs is installed here")
def test_a_protocol_without_its_package_is_one_line_naming_it(runs: Path, tmp_path: Path, capsys) -> None:
    assert main(["estimate", str(runs), "--out", "s3://bucket/runs", "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: s3://bucket/runs: protocol 's3' is not available here") and "s3fs" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["diagnose", "s3://bucket/r.parquet", "--out", str(tmp_path / "d")]) == 2
    assert "s3fs" in capsys.readouterr().err


def test_runs_read_from_a_url_resume_by_their_streamed_sha256(runs: Path, tmp_path: Path, capsys) -> None:
    mem = fsspec.filesystem("memory")
    files = sorted(runs.glob("*.parquet"))
    for p in files:
        mem.pipe_file(f"/resume/{p.name}", p.read_bytes())
    out = tmp_path / "est"
    try:
        assert main(["estimate", "memory://resume", "--out", str(out), "--jobs", "1"]) == 0
        capsys.readouterr()
        assert main(["estimate", "memory://resume", "--out", str(out), "--jobs", "1"]) == 0
        cap = capsys.readouterr()
        assert "->" not in cap.out and "estimate: skipped 2 of 2" in cap.err  # no work done: both current
        mem.pipe_file(f"/resume/{files[0].name}", files[1].read_bytes())  # the input changed at its URL
        assert main(["estimate", "memory://resume", "--out", str(out), "--jobs", "1"]) == 1
        cap = capsys.readouterr()
        assert f"error: {out / files[0].name}: output exists; pass --force" in cap.err
        assert "skipped 1 of 2" in cap.err
    finally:
        mem.rm("/resume", recursive=True)
