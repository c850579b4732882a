"""Test-wide settings.

Hypothesis explores new random examples on every local run; on CI (``CI`` set) it uses the
``ci`` profile, derandomized, so a CI run is reproducible and a red CI is a real failure,
not a draw. Any example that ever failed locally is replayed from the local database.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
