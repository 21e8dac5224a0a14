"""import, catalog, dataset build and ``--where`` with inputs and outputs at fsspec URLs.

Two kinds of URL: ``file://`` (the local file system, used in place) and ``dir://SUB::file:///ROOT``, fsspec's
DirFileSystem over a local folder. The latter is not the 'file' protocol, so it goes the way an object store or
sftp:// would (get to a temporary copy, put under a temporary name, rename), yet it lives on disk, so a real
cluster's worker processes see it. No s3 (no s3fs, no network here).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from rina_logs.catalog import select_runs
from rina_logs.cli import main
from rina_logs.execution import SIDECAR_DIR
from rina_logs.run import PARQUET_META_KEY
from rina_logs.storage import runs_at

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import make_logs, write_runs
from test_cluster import strip_times
from test_dataset_batch import _residual_runs


def url(root: Path, sub: str) -> str:
    """Return the dir:: URL of ``root/sub``."""
    return f"dir://{sub}::{root.as_uri()}"


def assert_same_runs_from(a: Path, b: Path, source_of: dict[str, str]) -> None:
    """Assert the Runs in ``b`` hold the data and metadata of those in ``a``, their sources named as ``source_of``."""
    names = sorted(p.name for p in a.glob("*.parquet"))
    assert names and names == sorted(p.name for p in b.glob("*.parquet"))
    for name in names:
        ta, tb = pq.read_table(a / name), pq.read_table(b / name)
        assert ta.schema.remove_metadata() == tb.schema.remove_metadata()
        for col in ta.column_names:
            ca, cb = ta.column(col).combine_chunks(), tb.column(col).combine_chunks()
            assert ca.buffers()[1].to_pybytes() == cb.buffers()[1].to_pybytes(), (name, col)
        ma: dict[str, Any] = strip_times(ta.schema.metadata[PARQUET_META_KEY])
        mb: dict[str, Any] = strip_times(tb.schema.metadata[PARQUET_META_KEY])
        src_a, src_b = ma.pop("sources"), mb.pop("sources")
        assert ma == mb
        assert [s["path"] for s in src_b] == [source_of[name]]  # the log it came from, as the user named it
        assert [{**s, "path": ""} for s in src_a] == [{**s, "path": ""} for s in src_b]


def test_import_between_urls_equals_serial_resumes_and_leaves_nothing_partial(tmp_path: Path, capsys) -> None:
    logs = tmp_path / "logs"
    make_logs(logs, 3)
    (logs / "bad.mcap").write_bytes(b"this is not an MCAP file")  # fails for its own reasons; the others finish
    assert main(["import", str(logs), "--out", str(tmp_path / "serial"), "--jobs", "1"]) == 1
    capsys.readouterr()
    argv = ["import", url(tmp_path, "logs"), "--out", url(tmp_path, "out"), "--jobs", "1"]
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert f"error: {url(tmp_path, 'logs/bad.mcap')}: " in cap.err  # named by its URL, not the worker's copy
    assert f"{url(tmp_path, 'out/log0.parquet')}: 75 samples" in cap.out
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == [SIDECAR_DIR, "log0.parquet", "log1.parquet", "log2.parquet"]
    assert sorted(p.name for p in (out / SIDECAR_DIR).iterdir()) == [f"log{i}.parquet.json" for i in range(3)]
    sources = {f"log{i}.parquet": url(tmp_path, f"logs/log{i}.mcap") for i in range(3)}
    assert_same_runs_from(tmp_path / "serial", out, sources)
    # what a worker killed mid-put leaves (a temporary name beside the output or its record) goes with the next run
    (out / ".log0.parquet.999-upload").write_bytes(b"half a Run")
    (out / SIDECAR_DIR / ".log0.parquet.json.999-upload").write_bytes(b"{")
    # resume: the inputs' sha256 streamed at their URL, the records read at the output's
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert "samples" not in cap.out and "import: skipped 3 of 4" in cap.err
    assert not [p for p in [*out.iterdir(), *(out / SIDECAR_DIR).iterdir()] if p.name.endswith("-upload")]
    (logs / "log1.mcap").write_bytes((logs / "log0.mcap").read_bytes())  # an input changed where it lies
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert f"error: {url(tmp_path, 'out/log1.parquet')}: output exists; pass --force" in cap.err
    assert main([*argv, "--force"]) == 1
    assert f"{url(tmp_path, 'out/log1.parquet')}: 75 samples" in capsys.readouterr().out


def test_import_file_urls_are_the_local_paths(tmp_path: Path) -> None:
    make_logs(tmp_path / "logs", 2)
    assert main(["import", str(tmp_path / "logs"), "--out", str(tmp_path / "a"), "--jobs", "1"]) == 0
    assert main(["import", (tmp_path / "logs").as_uri(), "--out", (tmp_path / "b").as_uri(), "--jobs", "1"]) == 0
    sources = {f"log{i}.parquet": str(tmp_path / "logs" / f"log{i}.mcap") for i in range(2)}
    assert_same_runs_from(tmp_path / "a", tmp_path / "b", sources)


def test_catalog_at_a_url_and_where_over_urls(tmp_path: Path, capsys) -> None:
    chosen = write_runs(tmp_path / "runs", 20)
    where = "payload_label = '5lb-F' AND terrain = 'grass'"
    expect = [url(tmp_path, f"runs/{p.name}") for p in chosen]
    assert len(expect) == 1  # runs 1 and 21, ... of the cycle: r001 only among 20
    cat = url(tmp_path, "cat/c.parquet")
    assert main(["catalog", url(tmp_path, "runs"), "--out", cat, "--where", where, "--jobs", "1"]) == 0
    cap = capsys.readouterr()
    assert cap.out.splitlines() == [f"{cat}: 20 Run(s), 0 file(s) not catalogued", *expect]
    table = pq.read_table(tmp_path / "cat" / "c.parquet")
    assert sorted(table.column("path").to_pylist()) == [url(tmp_path, f"runs/r{i:03d}.parquet") for i in range(20)]
    assert not [p for p in (tmp_path / "cat").iterdir() if p.name != "c.parquet"]  # no temporary name left
    # --where over the catalog at its URL, and over the Runs' own footers read at theirs
    assert select_runs([], where, cat) == expect
    assert select_runs(runs_at(url(tmp_path, "runs")), where, None) == expect
    assert select_runs(runs_at(url(tmp_path, "runs")), "n_gaps > 0", cat) == [
        url(tmp_path, f"runs/r{i:03d}.parquet") for i in (0, 10)
    ]
    assert main(["catalog", url(tmp_path, "runs"), "--out", cat, "--jobs", "1"]) == 2
    assert capsys.readouterr().err == f"error: {cat}: output exists; pass --force to replace it\n"


def _dataset_files(folder: Path) -> dict[str, object]:
    """Return train/val bytes and dataset.json with each Run's name left out (a URL there, a path here)."""
    doc = json.loads((folder / "dataset.json").read_text())
    for run in doc["runs"]:
        run.pop("path")
    return {"train": (folder / "train.parquet").read_bytes(), "val": (folder / "val.parquet").read_bytes(), "doc": doc}


def test_dataset_build_between_urls_equals_local(tmp_path: Path, capsys) -> None:
    runs = _residual_runs(tmp_path / "runs")
    opts = ["--block-s", "1.0", "--seed", "4", "--jobs", "1"]
    assert main(["dataset", "build", *map(str, runs), "--out", str(tmp_path / "local"), *opts]) == 0
    cat = url(tmp_path, "cat.parquet")
    assert main(["catalog", url(tmp_path, "runs"), "--out", cat, "--jobs", "1"]) == 0
    capsys.readouterr()
    ds = url(tmp_path, "ds")
    assert main(["dataset", "build", "--catalog", cat, "--where", "payload_label LIKE '%lb_C'", "--out", ds,
                 *opts]) == 0  # fmt: skip
    assert f"wrote {ds} (" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "ds").iterdir()) == ["dataset.json", "train.parquet", "val.parquet"]
    assert _dataset_files(tmp_path / "ds") == _dataset_files(tmp_path / "local")
    names = [r["path"] for r in json.loads((tmp_path / "ds" / "dataset.json").read_text())["runs"]]
    assert names == [url(tmp_path, f"runs/{p.name}") for p in runs]  # the Runs as given, not temporary copies
    assert main(["dataset", "build", url(tmp_path, "runs"), "--out", ds, *opts]) == 2
    assert capsys.readouterr().err == f"error: {ds}: output folder exists; pass --force to replace it\n"
    assert main(["dataset", "build", url(tmp_path, "runs"), "--out", ds, *opts, "--force"]) == 0
    assert _dataset_files(tmp_path / "ds") == _dataset_files(tmp_path / "local")
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # nothing set aside is left


@pytest.mark.parametrize(
    ("argv", "named", "protocol"),
    [
        (["import", "xyz://logs", "--out", "{tmp}/o"], "xyz://logs", "xyz"),
        (["import", "{tmp}/logs", "--out", "nope::file:///{tmp}/o"], "nope::file:///{tmp}/o", "nope"),
        (["catalog", "{tmp}/runs", "--out", "xyz://bucket/c.parquet"], "xyz://bucket/c.parquet", "xyz"),
        (["dataset", "build", "{tmp}/runs", "--out", "xyz://bucket/ds"], "xyz://bucket/ds", "xyz"),
        (["estimate", "--catalog", "xyz://c.parquet", "--where", "true", "--out", "{tmp}/e"], "xyz://c.parquet",
         "xyz"),
    ],
)  # fmt: skip
def test_a_bad_protocol_is_one_line_naming_it_exit_2(
    tmp_path: Path, capsys, argv: list[str], named: str, protocol: str
) -> None:
    make_logs(tmp_path / "logs", 1)
    write_runs(tmp_path / "runs", 2)
    tmp = str(tmp_path).lstrip("/")
    argv = [a.replace("{tmp}", tmp if a.startswith("nope::") else str(tmp_path)) for a in argv]
    assert main([*argv, "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    name = named.replace("{tmp}", tmp)
    assert err == f"error: {name}: protocol {protocol!r} is not known to fsspec\n"
    assert not (tmp_path / "o").exists() and not (tmp_path / "e").exists()


@pytest.mark.parametrize("kind", ["dir", "file"])
def test_url_pipeline_on_a_cluster_equals_serial(cluster, tmp_path: Path, capsys, kind: str) -> None:
    """import -> estimate -> catalog -> dataset build, every input and output at a URL, on two worker processes."""
    make_logs(tmp_path / "logs", 4)

    def at(sub: str) -> str:
        return url(tmp_path, sub) if kind == "dir" else (tmp_path / sub).as_uri()

    serial, sched = ["--jobs", "1"], ["--scheduler", str(cluster.scheduler_file)]
    assert main(["import", str(tmp_path / "logs"), "--out", str(tmp_path / "runs1"), *serial]) == 0
    assert main(["estimate", str(tmp_path / "runs1"), "--out", str(tmp_path / "est1"), *serial]) == 0
    assert main(["dataset", "build", str(tmp_path / "est1"), "--out", str(tmp_path / "ds1"), *serial]) == 0
    assert main(["import", at("logs"), "--out", at("runs2"), *sched]) == 0
    assert main(["estimate", at("runs2"), "--out", at("est2"), *sched]) == 0
    assert main(["catalog", at("est2"), "--out", at("cat.parquet"), *sched]) == 0
    assert main(["dataset", "build", "--catalog", at("cat.parquet"), "--where", "payload_label <> '10lb'",
                 "--out", at("ds2"), *sched]) == 0  # fmt: skip
    capsys.readouterr()
    logs = {f"log{i}.parquet": at(f"logs/log{i}.mcap") if kind == "dir" else str(tmp_path / "logs" / f"log{i}.mcap")
            for i in range(4)}  # fmt: skip
    assert_same_runs_from(tmp_path / "runs1", tmp_path / "runs2", logs)
    assert_same_runs_from(tmp_path / "est1", tmp_path / "est2", logs)  # the source is the log the Run came from
    # the same Runs by path, in this process: the same dataset (log2 is the 10 lb one)
    assert main(["dataset", "build", *(str(tmp_path / "est2" / f"log{i}.parquet") for i in (0, 1, 3)),
                 "--out", str(tmp_path / "ds3"), *serial]) == 0  # fmt: skip
    assert _dataset_files(tmp_path / "ds2") == _dataset_files(tmp_path / "ds3")
    assert _dataset_files(tmp_path / "ds1")["train"] != _dataset_files(tmp_path / "ds3")["train"]  # 4 Runs, not 3
    for folder in ("runs2", "est2", "ds2"):
        assert not [p for p in (tmp_path / folder).iterdir() if p.name.startswith(".") and p.name != SIDECAR_DIR]


def _tree(folder: Path) -> dict[str, bytes]:
    """Return every file under ``folder`` by its relative name (the resume records left out: they name inputs)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and SIDECAR_DIR not in p.parts}  # fmt: skip


def test_diagnose_into_a_url_equals_local_resumes_and_leaves_nothing_partial(tmp_path: Path, capsys) -> None:
    from test_diagnose_batch import _weak_motor_runs

    _weak_motor_runs(tmp_path / "runs", 2)
    (tmp_path / "runs" / "broken.parquet").write_bytes(b"PAR1 this is not a Parquet file")
    names = ["s0.parquet", "broken.parquet", "s1.parquet"]
    common = ["--bootstrap", "10", "--effects", "motor_scale", "--jobs", "1"]
    local = tmp_path / "local"
    assert main(["diagnose", *(str(tmp_path / "runs" / n) for n in names), "--out", str(local), *common]) == 1
    out = url(tmp_path, "diag")
    argv = ["diagnose", *(url(tmp_path, f"runs/{n}") for n in names), "--out", out, *common]
    capsys.readouterr()
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert f"report: {url(tmp_path, 'diag/report.md')}" in cap.out
    assert f"error: {url(tmp_path, 'runs/broken.parquet')}: " in cap.err
    at = tmp_path / "diag"
    got, want = _tree(at), _tree(local)
    assert sorted(got) == sorted(want) and "s0/augmented.xml" in got and "s1/residual_heldout.png" in got
    assert sorted(p.name for p in at.iterdir()) == [SIDECAR_DIR, "report.md", "results.json", "s0", "s1"]
    assert sorted(p.name for p in (at / SIDECAR_DIR).iterdir()) == ["s0.json", "s1.json"]  # the failed one's: gone

    def seen(text: str, folder: str, inputs: str) -> str:  # the paths each run names, one placeholder each
        return text.replace(f"::{tmp_path.as_uri()}", "").replace(folder, "OUT").replace(inputs, "RUNS")

    for name in want:
        if name.endswith((".md", ".json", ".xml")):
            assert seen(got[name].decode(), "dir://diag", "dir://runs") == seen(
                want[name].decode(), str(local), str(tmp_path / "runs")
            ), name
        else:
            assert got[name] == want[name], name
    report = (at / "report.md").read_text()
    assert f"--robot {url(tmp_path, 'diag/s0/augmented.xml')} --out DIR" in report  # the URL, not a temporary copy
    assert f"--out {out} " in report
    assert "rina-logs-" not in report and "rina-logs-" not in (at / "results.json").read_text()
    # resume at the URL: the records read back there, nothing diagnosed again, the same report
    before = (at / "results.json").read_bytes()
    assert main(argv) == 1
    cap = capsys.readouterr()
    assert "motor_scale[RL_thigh]" not in cap.out and "diagnose: skipped 2 of 3" in cap.err
    assert (at / "results.json").read_bytes() == before
    assert not [p for p in at.rglob("*") if p.name.startswith(".") and p.name != SIDECAR_DIR]  # no temporary names
    assert main([*argv[:4], "--out", out, "--bootstrap", "11", "--jobs", "1"]) == 2  # other options
    assert capsys.readouterr().err == f"error: {out}: the output folder already holds a diagnosis; pass --force " \
                                      "to replace it\n"  # fmt: skip
    # every Run failing: nothing at a fresh URL, not even its folder
    assert main(["diagnose", url(tmp_path, "runs/broken.parquet"), "--out", url(tmp_path, "none"), *common]) == 2
    assert not (tmp_path / "none").exists()


@pytest.mark.parametrize("verb", [["estimate"], ["diagnose"], ["dataset", "build"], ["compare", "--open-loop"]])
def test_a_url_folder_without_runs_is_the_local_error(tmp_path: Path, capsys, verb: list[str]) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no Runs here")
    make_logs(tmp_path / "logs", 1)
    extra = ["--methods", "physics:p.json"] if verb[0] == "compare" else []  # checked after the Runs
    for folder in ("empty", "logs"):
        errs = []
        for given in (str(tmp_path / folder), url(tmp_path, folder)):
            assert main([*verb, given, "--out", str(tmp_path / "o"), *extra, "--jobs", "1"]) == 2
            errs.append(capsys.readouterr().err.replace(given, "FOLDER"))
        what = "no Runs (.parquet files)" if folder == "empty" else "raw logs, not Runs; import them first"
        assert errs[0] == errs[1] and errs[0].startswith(f"error: FOLDER: folder holds {what}"), errs
        assert len(errs[0].splitlines()) == 1 and not (tmp_path / "o").exists()


def test_compare_into_a_url_equals_local_resumes_and_leaves_nothing_partial(tmp_path: Path, capsys) -> None:
    from test_cluster import comparable

    argv = ["compare", "--conditions", "5lb-F", "--seeds", "0", "--duration", "1.2", "--oracle", "--jobs", "1"]
    local, out = tmp_path / "local", url(tmp_path, "cmp")
    assert main([*argv, "--out", str(local)]) == 0
    capsys.readouterr()
    assert main([*argv, "--out", out]) == 0
    assert f"wrote {url(tmp_path, 'cmp/report.md')}" in capsys.readouterr().out
    at = tmp_path / "cmp"
    got, want = _tree(at), _tree(local)
    assert sorted(got) == sorted(want) == ["radar.png", "report.md", "results.json",
                                           "trials/concrete_5lb-F_none_seed0_indoor_ideal_1.2s.json",
                                           "trials/concrete_5lb-F_oracle_seed0_indoor_ideal_1.2s.json"]  # fmt: skip
    assert got["radar.png"] == want["radar.png"]
    assert got["report.md"].decode().replace(out, "OUT") == want["report.md"].decode().replace(str(local), "OUT")
    assert comparable(at / "results.json") == comparable(local / "results.json")
    # interrupted after one of two trials, the report not written: the rerun at the URL runs only the other
    (at / "trials" / "concrete_5lb-F_oracle_seed0_indoor_ideal_1.2s.json").unlink()
    (at / "report.md").unlink()
    assert main([*argv, "--out", out]) == 0
    cap = capsys.readouterr()
    assert "compare: skipped 1 of 2" in cap.err and f"wrote {url(tmp_path, 'cmp/report.md')}" in cap.out
    assert _tree(at).keys() == want.keys() and comparable(at / "results.json") == comparable(local / "results.json")
    assert not [p for p in at.rglob("*") if p.name.startswith(".") and p.name != SIDECAR_DIR]  # no temporary names
    assert main([*argv, "--out", out]) == 2  # a finished report is not replaced without --force
    assert capsys.readouterr().err == f"error: {url(tmp_path, 'cmp/report.md')}: output exists; pass --force to " \
                                      "replace it\n"  # fmt: skip
    (tmp_path / "file").write_text("not a folder")
    assert main([*argv, "--out", url(tmp_path, "file")]) == 2
    assert "--out names an existing file, but it must be a folder" in capsys.readouterr().err
