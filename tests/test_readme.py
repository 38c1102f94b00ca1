"""The README's API example runs as written and prints what the README says it printed.

The example's code block is run in this process, unchanged (the full 4.8 s rollout, float32,
the session's two host devices, as the README's run had).  Its printed lines must be the
README's printed block: the same words, and each number within 2 units of its last printed
digit (float32 round-off differs a little between XLA builds and CPUs: the README's Y_d read
232.0 mm on one device and 232.1 mm on two).  So the test fails when a name, a signature or a
field of the example goes away, and when the README's figures stop being what its code prints.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

README = Path(__file__).parents[1] / "README.md"
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), re.S)


def _split(line):
    """``(words, numbers)`` of a printed line: its text with each number as ``#``, and the
    numbers with their last printed digit's unit, ``[(232.1, 0.1), ...]``."""
    words = _NUMBER.sub("#", " ".join(line.split()))
    nums = [(float(m), 10.0 ** -len(m.partition(".")[2])) for m in _NUMBER.findall(line)]
    return words, nums


@pytest.mark.slow
def test_the_readme_api_example_prints_the_readme_figures():
    (code,) = [b for b in _blocks("python") if "make_evaluator" in b]
    printed = next(b for b in _blocks("text") if "walked forward" in b).strip().splitlines()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {"__name__": "readme_example"})
    got = out.getvalue().strip().splitlines()
    assert len(got) == len(printed)
    for line, want in zip(got, printed, strict=True):
        (words, nums), (want_words, want_nums) = _split(line), _split(want)
        assert words == want_words, (line, want)
        for (x, _), (y, unit) in zip(nums, want_nums, strict=True):
            assert abs(x - y) <= 2 * unit + 1e-9, (line, want)
