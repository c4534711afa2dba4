"""YAML through libyaml's parser where PyYAML was built with it (the pinned wheel is): the same documents as
`yaml.safe_load` (the resolver and constructors are PyYAML's own Python in both), ~10x faster. A robot
description took 30 ms with the pure-Python parser and 3 ms with libyaml's, and every SITL flight loads it and the
profile in three processes (and a campaign spec checks each of its worlds with them)."""
from __future__ import annotations

import yaml

_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def safe_load(stream):
    """yaml.safe_load's result for `stream` (str, bytes or a file); yaml.YAMLError as it raises them."""
    return yaml.load(stream, Loader=_LOADER)
