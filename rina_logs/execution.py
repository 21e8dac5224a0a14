"""One execution layer for the batch verbs: map a task over inputs in-process or through dask.distributed.

- 1 worker and no scheduler: every task runs here, in order, in this process (deterministic, no cluster).
- ``jobs`` > 1: a LocalCluster of ``jobs`` worker processes with one thread each.
- ``scheduler`` (or ``RINA_LOGS_SCHEDULER``): an existing cluster, as ``tcp://HOST:PORT`` or a scheduler file
  (``dask scheduler --scheduler-file FILE``).

Tasks take and return paths and small records, never large arrays; each worker reads its inputs and writes its
outputs itself (atomically), so the data never passes through the scheduler. A task that fails for its own reasons
(``RinaLogsError`` or any exception in the task) comes back as an error naming it; the rest go on. A worker that
dies mid-task has its task rerun elsewhere by the scheduler, at most ``RETRIES`` times (``allowed-failures``).

Resume: a task that names an ``output`` records a sidecar ``<output folder>/.tasks/<output name>.json`` with the
sha256 of its inputs and its stage parameters; a rerun skips the tasks whose output exists and whose sidecar
matches (see ``is_current``). One hidden folder per output folder, so listings of the outputs stay as they were.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rina_logs import storage
from rina_logs.errors import ConfigError, OutputExists, RinaLogsError
from rina_logs.files import atomic_write, sha256_file
from rina_logs.run import JSONValue
from rina_logs.storage import Location
from rina_logs.threads import blas_threads

SCHEDULER_ENV = "RINA_LOGS_SCHEDULER"
JOBS_ENV = "RINA_LOGS_JOBS"  # default --jobs (e.g. 1 in a test suite that must not start clusters)
RETRIES = 3  # a task is rerun at most this many times after the worker running it died (or it raised outside run)
SIDECAR_DIR = ".tasks"


@dataclass(frozen=True)
class Task:
    """One unit of work: ``func(*args)`` run on a worker; ``name`` says which input it is in messages.

    ``output`` and ``inputs`` enable resume: the task is skipped when ``output`` exists and its sidecar records
    the same input hashes and ``params``. ``func`` must be a module-level function (workers import it by name).
    """

    name: str
    func: Callable[..., Any]
    args: tuple[Any, ...] = ()
    output: Location | None = None  # a str is a URL (rina_logs.storage): its resume record lives there too
    inputs: tuple[Location, ...] = ()
    params: dict[str, JSONValue] = field(default_factory=dict)
    force: bool = False  # replace an output that is not current (otherwise: error OutputExists)
    describe: Callable[[Exception], str] | None = None  # the error's text (the CLI adds the flag that fixes it)


@dataclass
class Outcome:
    """What became of one task: its value, or the error that names it, or that it was skipped as current."""

    name: str
    value: Any = None
    error: str | None = None
    skipped: bool = False
    wall_s: float = 0.0


@dataclass
class Batch:
    """Every task's outcome, in the order the tasks were given."""

    outcomes: list[Outcome]
    workers: int

    @property
    def failed(self) -> list[Outcome]:
        """Return the outcomes that failed."""
        return [o for o in self.outcomes if o.error is not None]

    @property
    def skipped(self) -> int:
        """Return how many tasks were skipped because their outputs were current."""
        return sum(o.skipped for o in self.outcomes)

    @property
    def done(self) -> int:
        """Return how many tasks ran and succeeded."""
        return sum(o.error is None and not o.skipped for o in self.outcomes)

    def exit_code(self) -> int:
        """Return 0 when nothing failed, 1 when some failed, 2 when every task failed."""
        n_failed = len(self.failed)
        if n_failed == 0:
            return 0
        return 2 if n_failed == len(self.outcomes) else 1


# --- resume ---------------------------------------------------------------------------------------------------


def input_digest(path: Path | str) -> str:
    """Return the sha256 of a file, or of a folder's files (relative names and contents, in sorted order).

    A str is a URL (``rina_logs.storage``): the sha256 of the file there, streamed.
    """
    if isinstance(path, str):
        return storage.sha256(path)
    if path.is_file():
        return sha256_file(path)
    if not path.is_dir():
        raise RinaLogsError("no such file or folder", path=path)
    h = hashlib.sha256()
    for child in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(str(child.relative_to(path)).encode())
        h.update(bytes.fromhex(sha256_file(child)))
    return h.hexdigest()


def sidecar_path(output: Location) -> Location:
    """Return the path (or URL) of the sidecar that records what produced ``output``."""
    return storage.join(storage.join(storage.parent(output), SIDECAR_DIR), f"{storage.name_of(output)}.json")


def _fingerprint(task: Task) -> dict[str, JSONValue]:
    inputs: dict[str, JSONValue] = {str(p): input_digest(p) for p in task.inputs}
    return {"inputs": inputs, "params": json.loads(json.dumps(task.params, sort_keys=True, default=str))}


def _read_sidecar(output: Location) -> dict[str, Any] | None:
    try:
        raw = json.loads(storage.read_bytes(sidecar_path(output)))
    except (OSError, ValueError, RinaLogsError):
        return None
    return raw if isinstance(raw, dict) else None


def is_current(task: Task, fingerprint: dict[str, JSONValue] | None = None) -> bool:
    """Return whether ``task.output`` exists and its sidecar says it was made, completely, from these inputs."""
    if task.output is None or not storage.exists(task.output):
        return False
    side = _read_sidecar(task.output)
    if side is None or side.get("state") != "done":
        return False
    fp = fingerprint if fingerprint is not None else _fingerprint(task)
    return bool(side.get("inputs") == fp["inputs"] and side.get("params") == fp["params"])


def _write_sidecar(output: Location, fingerprint: dict[str, JSONValue], state: str) -> None:
    body = json.dumps({"state": state, **fingerprint}, indent=1, sort_keys=True).encode()
    storage.write_bytes(sidecar_path(output), body)


def _drop_claim(task: Task) -> None:
    """Remove a failed task's "running" record (and an emptied .tasks folder) when it wrote no output."""
    with contextlib.suppress(OSError, RinaLogsError):
        if task.output is None or storage.exists(task.output):
            return
        side = sidecar_path(task.output)
        record = _read_sidecar(task.output)
        if record is not None and record.get("state") == "running":
            storage.remove(side)
        if storage.is_dir(storage.parent(side)) and not storage.entries(storage.parent(side)):
            storage.remove(storage.parent(side))


def execute(task: Task) -> Outcome:
    """Return the outcome of one task, run here; the function a worker runs (errors are returned, not raised).

    With an ``output``: skip it when current; refuse an existing output that is not ours unless ``force``;
    otherwise claim it ("running" sidecar: a rerun after this worker dies may replace it), run, mark it done.
    """
    start = time.perf_counter()
    try:
        fp: dict[str, JSONValue] | None = None
        if task.output is not None:
            fp = _fingerprint(task)
            if is_current(task, fp):
                return Outcome(task.name, skipped=True, wall_s=time.perf_counter() - start)
            side = _read_sidecar(task.output)
            ours = side is not None and side.get("state") == "running" and side.get("inputs") == fp["inputs"]
            if storage.exists(task.output) and not (task.force or ours):
                raise OutputExists(path=task.output)  # made from other inputs or parameters, or not by rina-logs
            _write_sidecar(task.output, fp, "running")
        # one BLAS/OpenMP thread, as dask's nanny gives its workers: a multi-threaded BLAS sums in another order,
        # and a twin trial amplifies that last-bit difference, so results would depend on where a task ran
        with blas_threads(1):
            value = task.func(*task.args)
        if task.output is not None and fp is not None:
            _write_sidecar(task.output, fp, "done")
        return Outcome(task.name, value=value, wall_s=time.perf_counter() - start)
    except RinaLogsError as err:
        _drop_claim(task)
        text = task.describe(err) if task.describe is not None else str(err)
        message = text if err.path is not None else f"{task.name}: {text}"
        return Outcome(task.name, error=message, wall_s=time.perf_counter() - start)
    except Exception as err:  # one damaged input must not stop the batch: report it by name
        _drop_claim(task)
        first = str(err).splitlines()[0] if str(err) else ""
        message = f"{task.name}: cannot process ({type(err).__name__}: {first})"
        return Outcome(task.name, error=message, wall_s=time.perf_counter() - start)


# --- clusters -------------------------------------------------------------------------------------------------


def usable_cores() -> int:
    """Return the number of CPU cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def default_jobs(n_tasks: int) -> int:
    """Return the default worker count: ``RINA_LOGS_JOBS``, else min(tasks, usable cores)."""
    env = os.environ.get(JOBS_ENV)
    if env:
        try:
            jobs = int(env)
        except ValueError:
            raise ConfigError(f"environment {JOBS_ENV}={env!r} is not a whole number") from None
        if jobs < 1:
            raise ConfigError(f"environment {JOBS_ENV}={env!r} must be >= 1")
        return jobs
    return max(1, min(n_tasks, usable_cores()))


def scheduler_address(scheduler: str | None) -> str | None:
    """Return the scheduler to use: ``scheduler``, else ``RINA_LOGS_SCHEDULER``, else None (no cluster given)."""
    return scheduler or os.environ.get(SCHEDULER_ENV) or None


@contextmanager
def _client(jobs: int, scheduler: str | None) -> Iterator[Any]:
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": RETRIES, "distributed.worker.daemon": False}):
        if scheduler is not None:
            kw = {"scheduler_file": scheduler} if Path(scheduler).is_file() else {"address": scheduler}
            try:
                client = Client(timeout="20s", **kw)  # type: ignore[no-untyped-call]
            except (OSError, TimeoutError, ValueError) as err:
                raise ConfigError(f"cannot reach dask scheduler {scheduler!r}: {err}") from None
            try:
                yield client
            finally:
                client.close()  # type: ignore[no-untyped-call]
            return
        with (
            LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,  # type: ignore[no-untyped-call]
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,  # type: ignore[no-untyped-call]
        ):
            yield client


def _progress(total: int, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="task", file=sys.stderr, disable=None, leave=False)


def run_tasks(
    tasks: Sequence[Task],
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    desc: str = "tasks",
    on_outcome: Callable[[Outcome], None] | None = None,
) -> Batch:
    """Return every task's outcome (in task order), run here (1 worker) or on a dask cluster.

    ``on_outcome`` is called here, in this process, as each task finishes (to print its line).
    """
    address = scheduler_address(scheduler)
    if jobs is not None and jobs < 1:
        raise ConfigError(f"the number of workers must be >= 1, got {jobs}", parameter="jobs")
    n = len(tasks)
    names = [t.name for t in tasks]
    if len(set(names)) != n:
        raise ConfigError("two tasks have the same name: " + next(x for x in names if names.count(x) > 1))
    workers = jobs if jobs is not None else default_jobs(n)
    outcomes: list[Outcome | None] = [None] * n
    bar = _progress(n, desc)
    n_failed = 0

    def finish(i: int, outcome: Outcome) -> None:
        nonlocal n_failed
        outcomes[i] = outcome
        n_failed += outcome.error is not None
        bar.update(1)
        bar.set_postfix(failed=n_failed, refresh=False)
        if on_outcome is not None:
            on_outcome(outcome)

    try:
        todo: list[int] = []
        for i, task in enumerate(tasks):  # current outputs are skipped here: no cluster is started for them
            if task.output is not None and _current_here(task):
                finish(i, Outcome(task.name, skipped=True))
            else:
                todo.append(i)
        if address is None and (workers == 1 or len(todo) <= 1):
            workers = 1
            for i in todo:
                finish(i, execute(tasks[i]))
        elif todo:
            workers = _distributed([tasks[i] for i in todo], workers, address, lambda j, o: finish(todo[j], o))
    finally:
        bar.close()
    _sweep_partial(tasks)
    return Batch([o for o in outcomes if o is not None], workers)


class TasksFailed(RinaLogsError):
    """Some tasks of a ``map_values`` batch failed; the message has one line per failed task."""


def map_values(
    func: Callable[..., Any],
    items: Sequence[tuple[Any, ...]],
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    desc: str = "tasks",
) -> list[Any]:
    """Return ``func(*item)`` for every item, in order, run through ``run_tasks`` (here, or on a dask cluster).

    For scripts that need every value (a benchmark's sweep): any failure raises ``TasksFailed`` naming each
    failed task (``desc[i]``) once the rest have finished. Seeds belong in the items, so that a value does not
    depend on the worker that made it.
    """
    tasks = [Task(f"{desc}[{i}]", func, tuple(item)) for i, item in enumerate(items)]
    batch = run_tasks(tasks, jobs=jobs, scheduler=scheduler, desc=desc)
    if batch.failed:
        raise TasksFailed("\n".join(str(o.error) for o in batch.failed))
    return [o.value for o in batch.outcomes]


def _current_here(task: Task) -> bool:
    try:
        return is_current(task)
    except (RinaLogsError, OSError):  # an unreadable input: the task itself reports it
        return False


def _distributed(tasks: Sequence[Task], jobs: int, address: str | None, finish: Callable[[int, Outcome], None]) -> int:
    from distributed import as_completed
    from distributed.client import FutureCancelledError

    with _client(jobs, address) as client:
        # pure=False with explicit keys: a task's name is its identity; nothing is shared between tasks' results
        futures = {
            client.submit(execute, t, key=f"rina-{i}-{hashlib.sha1(t.name.encode()).hexdigest()[:12]}", pure=False,
                          retries=RETRIES): i
            for i, t in enumerate(tasks)
        }  # fmt: skip
        for future in as_completed(futures):  # type: ignore[no-untyped-call]
            i = futures[future]
            try:
                outcome: Outcome = future.result()
            except (FutureCancelledError, Exception) as err:  # KilledWorker: it died more than RETRIES times
                outcome = Outcome(tasks[i].name, error=f"{tasks[i].name}: {type(err).__name__}: {err}")
            finish(i, outcome)
        return len(client.scheduler_info(n_workers=-1)["workers"]) if address else jobs


def _sweep_partial(tasks: Sequence[Task]) -> None:
    """Remove temporary files a killed worker left beside the outputs (atomic writes name them ``.<name>.*``).

    Each output folder (and its ``.tasks``) is listed once, however many outputs it holds.
    """
    folders: dict[str, tuple[Location, set[str]]] = {}
    for task in tasks:
        if task.output is None:
            continue
        for loc in (task.output, sidecar_path(task.output)):
            folder = storage.parent(loc)
            folders.setdefault(str(folder), (folder, set()))[1].add(f".{storage.name_of(loc)}.")
    for folder, prefixes in folders.values():
        with contextlib.suppress(OSError, RinaLogsError):
            if not storage.is_dir(folder):
                continue
            for child, _ in storage.entries(folder):
                name = storage.name_of(child)
                if name.startswith(".") and any(name.startswith(p) for p in prefixes):
                    storage.remove(child, recursive=True)


# --- reporting ------------------------------------------------------------------------------------------------


def echo(outcome: Outcome) -> None:
    """Print a finished task: its error line on stderr, or its value's lines (a str or a list of str) on stdout.

    A value's lines starting with ``warning:`` go to stderr.
    """
    if outcome.error is not None:
        print(f"error: {outcome.error}", file=sys.stderr)
        return
    lines = outcome.value if isinstance(outcome.value, list) else [outcome.value] if outcome.value else []
    for line in lines:
        print(line, file=sys.stderr if str(line).startswith("warning:") else sys.stdout)


def report(batch: Batch, *, verb: str) -> None:
    """Print how many tasks were skipped because their outputs are current (stderr)."""
    if batch.skipped:
        print(
            f"{verb}: skipped {batch.skipped} of {len(batch.outcomes)} input(s) whose outputs are current",
            file=sys.stderr,
        )


def probe_task(seconds: float, target: Path | None = None, size: int = 1 << 20) -> float:
    """Return the seconds a task of known length took: sleep ``seconds``, then write ``size`` bytes to ``target``.

    The output is written atomically in small steps over the sleep, so a worker killed mid-task leaves a
    temporary file (which the batch removes) and never a partial ``target``. For benchmarks and fault checks.
    """
    start = time.perf_counter()
    if target is None:
        time.sleep(seconds)
        return time.perf_counter() - start
    steps = 10
    chunk = b"\x5a" * (size // steps)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            for _ in range(steps):
                fh.write(chunk)
                fh.flush()
                time.sleep(seconds / steps)

    atomic_write(target, write, overwrite=True)
    return time.perf_counter() - start
