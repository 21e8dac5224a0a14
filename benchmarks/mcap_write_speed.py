"""Print JSON: CPU time to write a twin log as MCAP, bulk (``replay/twin/mcap_file.py``) against the mcap library.

    .venv/bin/python benchmarks/mcap_write_speed.py [--duration 60] [--twin go1] [--repeat 3]

Simulates one ``mount`` log of ``--duration`` s with twin preset ``--twin``, then, alternating in this process,
writes its streams as a bare MCAP with the twin's writer (``writers._write_mcap``: CDR columns, schema texts,
``mcap_file.write_mcap``) and with the way it wrote them before (rosbags' typestore and ``serialize_cdr`` for the
low-rate streams, the mcap library's ``Writer.add_message`` once per message), and reports the least CPU time of
each, their ratio and whether the two files are byte for byte the same.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from rina_logs.replay.twin.cdr_columns import stream_rows  # noqa: E402
from rina_logs.replay.twin.scenarios import get_scenario  # noqa: E402
from rina_logs.replay.twin.sim import simulate  # noqa: E402
from rina_logs.replay.twin.writers import LogStreams, _merged, _messages, _stamps, _write_mcap  # noqa: E402


def library_write(path: Path, s: LogStreams) -> None:
    """Write ``s`` as the twin did before mcap_file: the high-rate streams as CDR rows, one add_message each."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    topics = _messages(ts, s, ros1=False)
    stamps = _stamps(s)
    for topic, rows in stream_rows(s).items():
        if topic != "/cmd_vel":  # serialised by rosbags before
            topics[topic] = (topics[topic][0], zip(stamps[topic].tolist(), rows, strict=True))  # type: ignore[union-attr]
    with open(path, "wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="rina-logs")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, (mt, _) in topics.items():
            if mt not in schemas:
                msgdef = ts.generate_msgdef(mt, ros_version=2)[0].encode()
                schemas[mt] = writer.register_schema(name=mt, encoding="ros2msg", data=msgdef)
            channels[topic] = writer.register_channel(topic=topic, message_encoding="cdr", schema_id=schemas[mt])
        types = {topic: mt for topic, (mt, _) in topics.items()}
        for seq, (topic, tn, msg) in enumerate(_merged(topics)):
            data = msg if isinstance(msg, bytes) else bytes(ts.serialize_cdr(msg, types[topic]))
            writer.add_message(channels[topic], log_time=tn, data=data, publish_time=tn, sequence=seq & 0xFFFFFFFF)
        writer.finish()  # type: ignore[no-untyped-call]


def main() -> None:
    """Run the benchmark and print its JSON."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the log (default 60)")
    parser.add_argument("--twin", default="go1", help="twin preset of the simulated log (default go1)")
    parser.add_argument("--repeat", type=int, default=3, help="writes of each kind; the least CPU time is kept")
    args = parser.parse_args()
    streams = simulate(get_scenario("mount").with_overrides(twin=args.twin), duration=args.duration).streams()
    get_typestore(Stores.ROS2_HUMBLE)  # the typestore's import and build out of the first timing
    times: dict[str, list[float]] = {"bulk": [], "library": []}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"bulk": Path(tmp) / "bulk.mcap", "library": Path(tmp) / "library.mcap"}
        for _ in range(args.repeat):
            for name, write in (("bulk", _write_mcap), ("library", library_write)):
                start = time.process_time()
                write(paths[name], streams)
                times[name].append(time.process_time() - start)
        identical = paths["bulk"].read_bytes() == paths["library"].read_bytes()
        size = paths["bulk"].stat().st_size
        with open(paths["bulk"], "rb") as fh:
            summary = make_reader(fh).get_summary()
        messages = summary.statistics.message_count if summary and summary.statistics else None
    bulk, library = min(times["bulk"]), min(times["library"])
    print(json.dumps({
        "benchmark": "mcap_write_speed", "twin": args.twin, "simulated_s": args.duration, "messages": messages,
        "bytes": size,
        "bulk_cpu_s": round(bulk, 3), "library_cpu_s": round(library, 3),
        "ratio_bulk_vs_library": round(bulk / library, 3), "identical_bytes": identical,
        "load_average_1min": round(os.getloadavg()[0], 2),
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
