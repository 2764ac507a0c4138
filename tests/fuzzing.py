"""How many examples the property-based input tests draw: the default suite
draws a few, always the same (derandomised); ``ORION_FUZZ_SCALE=K`` (the fuzz
benchmark, ``benchmarks/fuzz.py``) draws K times as many, new ones each run."""

import os

SCALE = max(1, int(os.environ.get("ORION_FUZZ_SCALE", "1")))


def examples(n: int) -> dict:
    """``hypothesis.settings`` keywords for a test of ``n`` examples in the default suite."""
    return {"max_examples": n * SCALE, "derandomize": SCALE == 1}
