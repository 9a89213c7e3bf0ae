"""Random logs: the vectorised, chunked reader against a row-by-row reading of the rules."""

import math
import tempfile
from pathlib import Path

import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from core.logs import read_log
from core.spec import LogSpec

SPEC = LogSpec(
    format="csv",
    state=["s"],
    action="a",
    reward="r",
    episode="run",
    terminated="term",
    truncated="trunc",
)

row = st.fixed_dictionaries(
    {
        "final": st.booleans(),
        "term": st.booleans(),
        "trunc": st.booleans(),
    }
)
episode = st.lists(row, min_size=1, max_size=6)
logs = st.lists(episode, min_size=1, max_size=5)


def build(episodes):
    rows = []
    for e, steps in enumerate(episodes):
        for flags in steps:
            final = flags["final"]
            rows.append(
                {
                    "run": f"E{e}",
                    "s": float(len(rows)),
                    "a": math.nan if final else 1.0,
                    "r": math.nan if final else 0.5,
                    "term": int(flags["term"]),
                    "trunc": int(flags["trunc"]),
                }
            )
    return rows


def reference(rows):
    """The rules of core.logs._assemble, applied one row at a time."""
    starts = []
    for i, r in enumerate(rows):
        if i == 0:
            starts.append(True)
            continue
        p = rows[i - 1]
        p_final = math.isnan(p["a"])
        r_final = math.isnan(r["a"])
        flagged = (p["term"] or p["trunc"]) and not p_final
        attach = r_final and r["run"] == p["run"]
        starts.append(r["run"] != p["run"] or p_final or (flagged and not attach))
    out = []
    ep, step = -1, 0
    for i, r in enumerate(rows):
        if starts[i]:
            ep, step = ep + 1, 0
        else:
            step += 1
        final = math.isnan(r["a"])
        successor = i + 1 < len(rows) and not starts[i + 1]
        if final:
            ns, term, trunc = None, False, False
        else:
            ns = rows[i + 1]["s"] if successor else None
            term = bool(r["term"])
            trunc = bool(r["trunc"]) or (not successor and not term)
        out.append((ep, step, r["s"], ns, term, trunc))
    return out


def plain(frame):
    def value(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    names = ["episode", "step", "s.s", "ns.s", "terminated", "truncated"]
    return [tuple(value(v) for v in t) for t in frame[names].itertuples(index=False)]


@settings(max_examples=30, deadline=None)
@given(logs, st.integers(min_value=1, max_value=7))
def test_the_reader_follows_the_rules_row_by_row_for_any_chunking(episodes, chunk_rows):
    rows = build(episodes)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.csv"
        pd.DataFrame(rows).to_csv(path, index=False)
        frame = pd.concat(list(read_log(path, SPEC, chunk_rows=chunk_rows)), ignore_index=True)
    assert plain(frame) == reference(rows)
