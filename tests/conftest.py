"""Suite-wide settings.

Under CI (``CI`` set, as `.ci/run` is called) hypothesis runs derandomized, so a red
build always replays the same examples; on a developer's machine it keeps exploring.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
