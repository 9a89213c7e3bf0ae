"""A fitted model through its storage format (npz without pickle, JSON), for the tests."""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from core.fitted import FittedModel


def stored_parts(model: FittedModel) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """The model's arrays after ``numpy.savez``/``load`` and its metadata after JSON."""
    buf = io.BytesIO()
    np.savez(buf, **model.to_arrays())
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return arrays, json.loads(json.dumps(model.to_metadata()))
