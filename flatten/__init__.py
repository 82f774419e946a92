"""flatten: robotic cloth-flattening experiments (README.md; docs/architecture.md is the map).

Importing it registers the trial as the Gymnasium environment `flatten/Flatten-v0`
(flatten/env.py, built only when `gymnasium.make` asks for it).
"""

import gymnasium

ENV_ID = "flatten/Flatten-v0"

if ENV_ID not in gymnasium.registry:  # (a second interpreter-wide import, e.g. a test's reload)
    gymnasium.register(id=ENV_ID, entry_point="flatten.env:make_env")
