# The master's settings file: a JSON object of master settings (master/config.py's keys), written by hand or by the
# host, read once at boot. A missing, unreadable or refused file means the defaults: never a crash.
import json

from master import config


def load(path):
    """The overrides in the JSON file at `path`, or None (the defaults) if it is missing, unreadable, not a JSON
    object, or config.merged refuses it (an unknown key, a value out of range). Never raises."""
    try:
        with open(path) as f:
            doc = json.loads(f.read())
        if not isinstance(doc, dict):
            return None
        config.merged(doc)  # raises ValueError naming the bad key
        return doc
    except Exception:  # whatever is wrong with the file (even nesting deep enough to exhaust the stack)
        return None
