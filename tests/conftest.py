"""Test-suite configuration.

Hypothesis explores new examples on every local run (and keeps failures in .hypothesis/). In CI
(``CI`` set; .ci/run sets it) the examples are derandomised, so a submission's
CI result depends on the code, not on which examples a fresh clone happens to draw.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
