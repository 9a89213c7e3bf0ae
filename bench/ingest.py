"""Ingest throughput and peak memory of the log readers, beside a baseline from the same run.

    .venv/bin/python bench/ingest.py                 # 10^7-row CSV, 10^6-message MCAPs
    .venv/bin/python bench/ingest.py --scale 0.1     # ten times smaller, for a quick look

Every measurement runs in a fresh subprocess, so peak RSS (VmHWM) belongs to that one
read. Baselines, measured in the same run on the same files:
- CSV: pyarrow's streaming CSV reader parsing the same columns as float64 and nothing else
  (the floor for any reader built on it);
- MCAP: the ``mcap`` package's own ``iter_decoded_messages`` with the same decoders, plus one
  ``attrgetter``/``itemgetter`` call per message for the fields (what a straightforward reader
  built on the library would do).
Rates are printed per wall-clock second and per CPU-second (all threads of the child), since
the machine is shared. Targets: CSV ≥ 1 M rows/s, protobuf MCAP ≥ 200 k messages/s, peak RSS
flat in the file size.
"""

from __future__ import annotations

import argparse
import json
import operator
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench._common import peak_rss_mib  # noqa: E402  (after the path insert)

STATE = ["drum_pressure", "drum_level", "steam_flow", "feedwater_temp"]
FIELDS = ["run_id", *STATE, "valve_step", "reward", "terminated"]
EPISODE_STEPS = 1000


def csv_spec() -> dict:
    return dict(
        format="csv",
        state=STATE,
        action="valve_step",
        reward="reward",
        episode="run_id",
        time="timestamp",
        terminated="terminated",
    )


def mcap_spec() -> dict:
    return dict(
        format="mcap",
        topic="/boiler/step",
        state=STATE,
        action="valve_step",
        reward="reward",
        episode="run_id",
        terminated="terminated",
    )


def columns(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    step = np.arange(n) % EPISODE_STEPS
    return {
        "run_id": np.arange(n) // EPISODE_STEPS,
        "timestamp": step * 0.5,
        "drum_pressure": np.round(rng.normal(110, 10, n), 3),
        "drum_level": np.round(rng.normal(0, 1, n), 4),
        "steam_flow": np.round(rng.uniform(0, 100, n), 2),
        "feedwater_temp": np.round(rng.normal(210, 5, n), 2),
        "valve_step": rng.integers(0, 3, n),
        "reward": np.round(rng.normal(0, 1, n), 4),
        "terminated": (step == EPISODE_STEPS - 1).astype(np.int8),
    }


def write_csv(path: Path, n: int) -> None:
    # Written block by block so that generating 10^7 rows does not need 10^7 rows in memory.
    block = 1_000_000
    with pacsv.CSVWriter(path, pa.schema([(k, _arrow_type(k)) for k in columns(1)])) as writer:
        for start in range(0, n, block):
            data = columns(min(block, n - start), seed=start)
            data["run_id"] = data["run_id"] + start // EPISODE_STEPS
            writer.write_table(pa.table(data))


def _arrow_type(name: str) -> pa.DataType:
    return {"run_id": pa.int64(), "valve_step": pa.int64(), "terminated": pa.int8()}.get(
        name, pa.float64()
    )


def protobuf_class():
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fdp = descriptor_pb2.FileDescriptorProto(
        name="boiler_step.proto", package="bench", syntax="proto3"
    )
    message = fdp.message_type.add(name="Step")
    field = descriptor_pb2.FieldDescriptorProto
    kinds = {"run_id": field.TYPE_INT64, "valve_step": field.TYPE_INT64}
    kinds["terminated"] = field.TYPE_BOOL
    for number, name in enumerate(FIELDS, start=1):
        message.field.add(
            name=name,
            number=number,
            type=kinds.get(name, field.TYPE_DOUBLE),
            label=field.LABEL_OPTIONAL,
        )
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("bench.Step"))


def write_mcap(path: Path, n: int, encoding: str) -> None:
    data = columns(n)
    rows = [
        {k: (bool(v) if k == "terminated" else v) for k, v in zip(FIELDS, values, strict=True)}
        for values in zip(*(data[k].tolist() for k in FIELDS), strict=True)
    ]
    times = (np.arange(n, dtype=np.int64) * 10_000_000).tolist()  # 100 Hz
    with open(path, "wb") as f:
        if encoding == "protobuf":
            from mcap_protobuf.writer import Writer

            step = protobuf_class()
            writer = Writer(f)
            for t, row in zip(times, rows, strict=True):
                writer.write_message("/boiler/step", step(**row), log_time=t, publish_time=t)
            writer.finish()
            return
        from mcap.writer import Writer as McapWriter

        writer = McapWriter(f)
        writer.start()
        schema = writer.register_schema("Step", "jsonschema", b'{"type": "object"}')
        channel = writer.register_channel("/boiler/step", "json", schema)
        for t, row in zip(times, rows, strict=True):
            writer.add_message(channel, log_time=t, publish_time=t, data=json.dumps(row).encode())
        writer.finish()


# ------------------------------------------------------------------------------------------
# Children: one measured read each
# ------------------------------------------------------------------------------------------


def child(kind: str, path: str) -> dict:
    # Imports happen before the clock starts: the figures are for reading, not start-up.
    from mcap.decoder import DecoderFactory
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

    from core.logs import read_log
    from core.spec import LogSpec

    start = time.perf_counter()
    cpu = time.process_time()
    count = 0
    marks: list[float] = []
    if kind in ("csv", "mcap"):
        spec = LogSpec(**(csv_spec() if kind == "csv" else mcap_spec()))
        for chunk in read_log(path, spec):
            count += len(chunk)
            marks.append(peak_rss_mib())
    elif kind == "csv-baseline":
        options = pacsv.ConvertOptions(
            include_columns=list(columns(1)),
            column_types={k: pa.float64() for k in columns(1)},
        )
        for batch in pacsv.open_csv(path, convert_options=options):
            count += batch.num_rows
    elif kind == "mcap-baseline":

        class JsonDecoderFactory(DecoderFactory):
            def decoder_for(self, message_encoding, schema):
                return json.loads if message_encoding == "json" else None

        get = operator.attrgetter(*FIELDS)
        pick = operator.itemgetter(*FIELDS)
        factories = [ProtobufDecoderFactory(), JsonDecoderFactory()]
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=factories)
            for item in reader.iter_decoded_messages(topics=["/boiler/step"]):
                decoded = item.decoded_message
                pick(decoded) if isinstance(decoded, dict) else get(decoded)
                count += 1
    elif kind != "noop":
        raise SystemExit(f"unknown child kind {kind!r}")
    seconds = time.perf_counter() - start
    peak = peak_rss_mib()
    # CPU time of all threads: on a shared machine it says what the work costs, wall time
    # says what the user waits.
    cpu_seconds = time.process_time() - cpu
    # The high-water mark after a quarter, half and all of the file: flat means bounded.
    progress = [marks[max(0, len(marks) * k // 4 - 1)] for k in (1, 2, 4)] if marks else []
    return {
        "count": count,
        "seconds": seconds,
        "cpu_seconds": cpu_seconds,
        "peak_rss_mib": peak,
        "peak_by_progress": progress,
    }


def measure(kind: str, path: Path | str) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", kind, str(path)],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def rate(result: dict) -> float:
    return result["count"] / result["seconds"]


def cpu_rate(result: dict) -> float:
    return result["count"] / result["cpu_seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scale", type=float, default=1.0, help="size factor (default 1)")
    parser.add_argument(
        "--part", choices=["all", "csv", "mcap", "rss"], default="all", help="what to measure"
    )
    parser.add_argument("--child", nargs=2, metavar=("KIND", "PATH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(*args.child)))
        return
    big = int(10_000_000 * args.scale)
    small = big // 10
    messages = int(1_000_000 * args.scale)
    print(f"load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print("(the machine is shared: wall-clock rates fall with the load, CPU-second rates less)")
    with tempfile.TemporaryDirectory(prefix="sigmaq-bench-") as tmp:
        tmpdir = Path(tmp)
        t0 = time.perf_counter()
        part = args.part
        if part in ("all", "csv", "rss"):
            write_csv(tmpdir / "big.csv", big)
        if part in ("all", "rss"):
            write_csv(tmpdir / "small.csv", small)
            write_mcap(tmpdir / "protobuf_small.mcap", messages // 10, "protobuf")
        if part in ("all", "mcap", "rss"):
            write_mcap(tmpdir / "protobuf.mcap", messages, "protobuf")
        if part in ("all", "mcap"):
            write_mcap(tmpdir / "json.mcap", messages, "json")
        print(f"generated the files in {time.perf_counter() - t0:.1f} s")
        if part in ("all", "csv"):
            bench_csv(tmpdir, big)
        if part in ("all", "mcap"):
            bench_mcap(tmpdir, messages)
        if part in ("all", "rss"):
            bench_rss(tmpdir, big, small, messages)
        print(f"load average at end: {os.getloadavg()[0]:.1f}")


def bench_csv(tmpdir: Path, big: int) -> None:
    size = (tmpdir / "big.csv").stat().st_size / 2**20
    print(f"\nCSV, {big:,} rows ({size:.0f} MiB)")
    ours = measure("csv", tmpdir / "big.csv")
    base = measure("csv-baseline", tmpdir / "big.csv")
    print("                      wall M rows/s   per CPU-second")
    print(
        f"  read_log            {rate(ours) / 1e6:8.2f}   {cpu_rate(ours) / 1e6:8.2f}"
        "   (target ≥ 1.00 wall)"
    )
    print(
        f"  pyarrow parse only  {rate(base) / 1e6:8.2f}   {cpu_rate(base) / 1e6:8.2f}   (baseline)"
    )
    print(
        f"  read_log / baseline {rate(ours) / rate(base):8.2f}   "
        f"{cpu_rate(ours) / cpu_rate(base):8.2f}"
    )


def bench_mcap(tmpdir: Path, messages: int) -> None:
    for encoding, target in (("protobuf", "(target ≥ 200)"), ("json", "(no target)")):
        path = tmpdir / f"{encoding}.mcap"
        mib = path.stat().st_size / 2**20
        print(f"\nMCAP {encoding}, {messages:,} messages ({mib:.0f} MiB, zstd chunks)")
        ours = measure("mcap", path)
        base = measure("mcap-baseline", path)
        print("                      wall k msg/s    per CPU-second")
        print(
            f"  read_log            {rate(ours) / 1e3:8.0f}   {cpu_rate(ours) / 1e3:8.0f}"
            f"   {target}"
        )
        print(
            f"  mcap library path   {rate(base) / 1e3:8.0f}   {cpu_rate(base) / 1e3:8.0f}"
            "   (baseline)"
        )
        print(
            f"  read_log / baseline {rate(ours) / rate(base):8.2f}   "
            f"{cpu_rate(ours) / cpu_rate(base):8.2f}"
        )


def bench_rss(tmpdir: Path, big: int, small: int, messages: int) -> None:
    print("\nPeak RSS (fresh process each)")
    idle = measure("noop", "-")["peak_rss_mib"]
    print(f"  interpreter + imports          {idle:7.0f} MiB")
    for label, kind, path in (
        (f"CSV {small:,} rows", "csv", tmpdir / "small.csv"),
        (f"CSV {big:,} rows", "csv", tmpdir / "big.csv"),
        (f"MCAP {messages // 10:,} messages", "mcap", tmpdir / "protobuf_small.mcap"),
        (f"MCAP {messages:,} messages", "mcap", tmpdir / "protobuf.mcap"),
    ):
        result = measure(kind, path)
        quarter, half, _ = result["peak_by_progress"]
        print(
            f"  {label:<30} {result['peak_rss_mib']:7.0f} MiB"
            f"   (peak after 1/4 of the file {quarter:.0f}, after 1/2 {half:.0f})"
        )


if __name__ == "__main__":
    main()
