"""An evaluation results folder (``evaluate``): ``config.json`` and the rows
of ``trials.jsonl``."""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import Field

from orion_drake.errors import OrionError
from orion_drake.schemas.common import (
    Open,
    Strict,
    _reject_constant,
    load_validated,
    validated,
)


class ResultsConfig(Strict):
    """``config.json``: what the trials were run with (a resumed run must match)."""

    tasks: list[str] = Field(min_length=1)
    policy: str
    axes: list[str] = Field(min_length=1)
    perception: str
    demo_settings: list[str] = Field(min_length=1)
    first_seed: int = Field(ge=0)
    policy_config: str | None = None
    severities: list[float] | None = None
    """The lab axes' severities swept (absent: 1 only)."""


class TrialRow(Open):
    """One line of ``trials.jsonl``: a finished trial (more keys are kept)."""

    task: str
    seed: int = Field(ge=0)
    policy: str
    success: bool
    failure_mode: str | None
    reason: str | None = None
    trajectory_digest: str | None = None
    severity: float | None = None
    """The lab axes' severity of the trial (absent: 1)."""


def load_results_config(path: Path) -> dict:
    """``config.json`` of a results folder, validated, as a dict."""
    return load_validated(ResultsConfig, path).model_dump(exclude_none=True)


def read_trial_rows(path: Path) -> tuple[list[dict], int]:
    """(the rows of ``trials.jsonl``, the byte length of its whole lines).

    Only a torn *last* line (one without its newline: a crash while it was
    written) is tolerated and left out; any other line that is not a valid
    row is an ``OrionError`` naming the file and line."""
    raw = Path(path).read_bytes()
    rows, good = [], 0
    lines = raw.split(b"\n")
    for number, line in enumerate(lines, start=1):
        last = number == len(lines)
        if last and line:  # No newline after it: torn by a crash.
            break
        good += len(line) + (0 if last else 1)
        if not line.strip():
            continue
        try:
            value = json.loads(line.decode("utf-8"), parse_constant=_reject_constant)
        except (UnicodeDecodeError, ValueError) as e:
            raise OrionError(f"{path}: line {number}: not a JSON row ({e}); "
                             "the folder is damaged, use another --out") from None
        rows.append(validated(TrialRow, value, f"{path}: line {number}")
                    .model_dump(exclude_unset=True))
    return rows, good
