"""auvplume.heap: the likelihood scans' temporaries stay in the heap (counted in page faults, in
a fresh interpreter each, since malloc cannot be untuned)."""
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow  # fresh interpreters

FAULTS = """
import resource, sys
import numpy as np
from auvplume.heap import keep_large_blocks
tuned = keep_large_blocks() if sys.argv[1] == "tuned" else None
def scan():  # a scan's temporaries: 4 MB blocks, a few alive at once
    a = np.ones((512, 1024))
    b = a * 2.0
    c = np.exp(-b) + a
    return float((c * b).sum())
scan()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    scan()
print(tuned, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def faults(mode: str, **env) -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", FAULTS, mode], capture_output=True, text=True, check=True,
                         env={**os.environ, **env}, timeout=60).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux") or not os.confstr("CS_GNU_LIBC_VERSION"),
                    reason="glibc's mallopt")
def test_freed_blocks_stay_in_the_heap_unless_the_environment_says_otherwise():
    tuned, tuned_faults = faults("tuned")
    _, plain_faults = faults("plain")
    assert tuned == "True"
    # each fresh 4 MB block mmapped anew faults in its 1024 pages; kept in the heap, none do
    assert plain_faults > 50 * 500 and tuned_faults < 50 * 20
    assert faults("tuned", MALLOC_MMAP_THRESHOLD_="131072")[0] == "False"  # the user's own setting wins
