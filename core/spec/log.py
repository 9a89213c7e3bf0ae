"""How to read a log: the CSV and MCAP options, and MCAP topic alignment."""

from __future__ import annotations

from typing import Literal, Self

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    model_validator,
)

from core.spec._base import SpecModel

__all__ = ["DEFAULT_RECORD_SIZE_LIMIT", "AlignSpec", "LogSpec", "split_reference"]


# Largest MCAP record the reader accepts by default. A corrupt length field would otherwise make
# the reader try to allocate up to 2**64 bytes; 256 MiB is far above the chunk sizes that
# writers use (1–64 MiB) and small enough to fail cleanly.
DEFAULT_RECORD_SIZE_LIMIT = 256 * 1024 * 1024


class _Spec(BaseModel):
    """Base of every specification model: unknown keys and non-finite numbers are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def split_reference(key: str) -> tuple[str | None, str]:
    """Split an MCAP field reference ``"topic:path"`` into its topic and field path.

    Args:
        key: A field path (``"pose.position[2]"``) or a topic-qualified one
            (``"/imu:linear_acceleration.x"``). Field paths never contain ``:``, topics may not
            either (ROS 2 forbids it), so the first ``:`` separates them.

    Returns:
        ``(topic, path)``; ``topic`` is ``None`` for an unqualified path.
    """
    topic, sep, path = key.partition(":")
    if not sep:
        return None, key
    return topic, path


# --------------------------------------------------------------------------------------------
# Log
# --------------------------------------------------------------------------------------------


class AlignSpec(SpecModel):
    """As-of alignment of several MCAP topics onto the step clock of ``LogSpec.topic``.

    Each message on the step topic is one step at its log time ``t``. A key written as
    ``"topic:path"`` takes its value from the latest message on ``topic`` with log time in
    ``[t - tolerance, t]`` (a backward as-of join, so no value comes from the future of the
    step); when that window holds no message the step has no value for the key, which the
    reader treats like a missing value (rejected, or dropped with ``invalid: drop``).
    """

    tolerance: float = Field(
        ge=0.0,
        description=(
            "Largest age, in seconds, of a message on another topic that may still supply a "
            "value for a step (log time of the step minus log time of that message)."
        ),
        examples=[0.05],
    )


class LogSpec(SpecModel):
    """How to read one log (CSV, MCAP or Parquet) into the canonical transition table.

    The keys ``state``, ``next_state``, ``action``, ``reward``, ``episode``, ``time``,
    ``terminated`` and ``truncated`` name CSV columns, or, for MCAP, dotted field paths into the
    decoded message with array indices (``"pose.position[2]"``); with ``align`` they may be
    topic-qualified (``"/imu:angular_velocity.z"``).
    """

    format: Literal["csv", "mcap", "parquet"] = Field(
        description=(
            "File format of the log. Parquet keys name columns; 'name[i]' is element i of a "
            "list column (d3rlpy/Minari 'observations')."
        ),
        examples=["csv"],
    )
    layout: Literal["timeseries", "transitions"] = Field(
        default="timeseries",
        description=(
            "'timeseries': one row per step, the successor is the next row of the same episode. "
            "'transitions': every row carries its own successor in the next_state keys."
        ),
        examples=["timeseries"],
    )
    state: list[str] = Field(
        min_length=1,
        description="Keys of the state dimensions, in order; they name the grid dimensions.",
        examples=[["drum_pressure", "drum_level"]],
    )
    next_state: list[str] | None = Field(
        default=None,
        description=(
            "Keys of the successor state, in the order of 'state'. Required for, and only for, "
            "the 'transitions' layout."
        ),
        examples=[["drum_pressure_next", "drum_level_next"]],
    )
    action: str = Field(description="Key of the action.", examples=["valve_step"])
    reward: str = Field(description="Key of the reward.", examples=["reward"])
    episode: str | None = Field(
        default=None,
        description=(
            "Key of an episode identifier (any value; an episode's rows must be contiguous). "
            "Without it, episodes are split by terminated/truncated flags and episode_gap only."
        ),
        examples=["run_id"],
    )
    time: str | None = Field(
        default=None,
        description=(
            "Key of the time: seconds, ISO 8601 text (no zone = UTC) or a ROS time (sec, "
            "nanosec). CSV without it: time is NaN. MCAP without it: the log time of the step "
            "message."
        ),
        examples=["timestamp"],
    )
    terminated: str | None = Field(
        default=None,
        description=(
            "Key of a flag (true/false or 1/0): the successor of this step is a terminal state. "
            "The next row starts a new episode."
        ),
        examples=["terminated"],
    )
    truncated: str | None = Field(
        default=None,
        description=(
            "Key of a flag (true/false or 1/0): the episode was cut after this step (time limit). "
            "The next row starts a new episode."
        ),
        examples=["truncated"],
    )
    action_labels: list[str] | None = Field(
        default=None,
        min_length=1,
        description=(
            "For categorical actions logged as text: the allowed labels; the canonical action is "
            "the label's index. Without it, actions must be numeric."
        ),
        examples=[["close", "hold", "open"]],
    )
    delimiter: str = Field(
        default=",",
        min_length=1,
        max_length=1,
        description="CSV field delimiter (one character).",
        examples=[",", ";"],
    )
    decimal: str = Field(
        default=".",
        min_length=1,
        max_length=1,
        description="CSV decimal separator (one character).",
        examples=[".", ","],
    )
    header: bool = Field(
        default=True,
        description="Whether the first CSV line holds the column names.",
        examples=[True],
    )
    columns: list[str] | None = Field(
        default=None,
        min_length=1,
        description=(
            "CSV column names, in file order; required when, and only when, header is false."
        ),
        examples=[["t", "s", "a", "r"]],
    )
    episode_gap: float | None = Field(
        default=None,
        gt=0.0,
        description="A time gap larger than this many seconds starts a new episode (needs 'time').",
        examples=[60.0],
    )
    invalid: Literal["reject", "drop"] = Field(
        default="reject",
        description=(
            "Rows with NaN, infinite, missing or non-numeric values: 'reject' fails the read "
            "naming the first one; 'drop' removes them and counts them in the log statistics."
        ),
        examples=["reject"],
    )
    topic: str | None = Field(
        default=None,
        description="MCAP: the topic whose messages are the steps (one message per step).",
        examples=["/boiler/step"],
    )
    align: AlignSpec | None = Field(
        default=None,
        description=(
            "MCAP: join other topics onto the step clock; keys may then be written 'topic:path'."
        ),
        examples=[{"tolerance": 0.05}],
    )
    record_size_limit: int = Field(
        default=DEFAULT_RECORD_SIZE_LIMIT,
        ge=1,
        description=(
            "MCAP: largest record, in bytes, that the reader accepts (guards corrupt files)."
        ),
        examples=[DEFAULT_RECORD_SIZE_LIMIT],
    )

    def source_keys(self) -> list[str]:
        """Every key the log spec refers to, in role order, without repeats."""
        roles: list[str | None] = [
            *self.state,
            *(self.next_state or []),
            self.action,
            self.reward,
            self.episode,
            self.time,
            self.terminated,
            self.truncated,
        ]
        return list(dict.fromkeys(k for k in roles if k is not None))

    @model_validator(mode="after")
    def _check_consistency(self) -> Self:
        """Check the options against each other (layout, CSV options, MCAP options)."""
        problems: list[str] = []
        if len(set(self.state)) != len(self.state):
            problems.append(f"state keys must be unique, got {self.state!r}")
        if self.layout == "transitions":
            if self.next_state is None:
                problems.append("next_state is required for the 'transitions' layout")
            elif len(self.next_state) != len(self.state):
                problems.append(
                    f"next_state must have one key per state key ({len(self.state)}), "
                    f"got {len(self.next_state)}"
                )
        elif self.next_state is not None:
            problems.append("next_state is only allowed with the 'transitions' layout")
        if self.episode_gap is not None and self.time is None:
            problems.append("episode_gap needs a time key")
        if self.action_labels is not None and len(set(self.action_labels)) != len(
            self.action_labels
        ):
            problems.append(f"action_labels must be unique, got {self.action_labels!r}")
        if self.format == "csv":
            problems.extend(self._csv_problems())
        elif self.format == "parquet":
            problems.extend(self._parquet_problems())
        else:
            problems.extend(self._mcap_problems())
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def _is_set(self, name: str) -> bool:
        """Whether an option differs from its default (a full dump of a spec validates again)."""
        return bool(getattr(self, name) != type(self).model_fields[name].get_default())

    def _csv_problems(self) -> list[str]:
        problems = [
            f"{name} is an MCAP option; this log is csv"
            for name in ("topic", "align", "record_size_limit")
            if self._is_set(name)
        ]
        if self.delimiter == self.decimal:
            problems.append(f"delimiter and decimal must differ, got {self.delimiter!r} for both")
        if not self.header and self.columns is None:
            problems.append("columns is required when header is false")
        if self.header and self.columns is not None:
            problems.append("columns is only allowed when header is false")
        if self.columns is not None:
            missing = [k for k in self.source_keys() if k not in self.columns]
            if missing:
                problems.append(f"keys {missing!r} are not in columns {self.columns!r}")
        return problems

    def _parquet_problems(self) -> list[str]:
        return [
            f"{name} is a {kind} option; this log is parquet"
            for name, kind in (
                ("delimiter", "CSV"),
                ("decimal", "CSV"),
                ("header", "CSV"),
                ("columns", "CSV"),
                ("topic", "MCAP"),
                ("align", "MCAP"),
                ("record_size_limit", "MCAP"),
            )
            if self._is_set(name)
        ]

    def _mcap_problems(self) -> list[str]:
        problems = [
            f"{name} is a CSV option; this log is mcap"
            for name in ("delimiter", "decimal", "header", "columns")
            if self._is_set(name)
        ]
        if self.topic is None:
            problems.append("topic is required for mcap logs")
        qualified = [k for k in self.source_keys() if split_reference(k)[0] is not None]
        if qualified and self.align is None:
            problems.append(f"topic-qualified keys {qualified!r} need 'align'")
        for key in self.source_keys():
            topic, path = split_reference(key)
            if topic == "" or path == "":
                problems.append(f"key {key!r} must be 'path' or 'topic:path'")
        return problems
