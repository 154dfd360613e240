# The master's settings file (master.json): read once at boot; whatever is wrong with it means the defaults.
import os

from master import config, store

DIR = "/tmp" if "tmp" in os.listdir("/") else "."


def written(name, text):
    path = DIR + "/ddr-master-" + name + ".json"
    if text is None:
        try:
            os.remove(path)
        except OSError:
            pass
    else:
        with open(path, "w") as f:
            f.write(text)
    return path


def test_a_good_file_gives_its_overrides():
    path = written("good", '{"controller": "kanayama", "w_max_rad_s": 30.0, "loop_hz": 50}')
    ov = store.load(path)
    assert ov == {"controller": "kanayama", "w_max_rad_s": 30.0, "loop_hz": 50}
    assert config.merged(ov)["controller"] == "kanayama"


def test_an_empty_object_is_the_defaults():
    assert store.load(written("empty", "{}")) == {}


def test_a_missing_file_is_the_defaults():
    assert store.load(written("missing", None)) is None


def test_every_kind_of_bad_file_is_the_defaults():
    bad = (
        "", "{", "not json", "[1, 2]", '"text"', "42", "null", '["controller"]',
        '{"nonsense": 1}',  # an unknown key
        '{"w_max_rad_s": 1000}',  # out of range
        '{"controller": "magic"}',
        '{"w_max_rad_s": "fast"}',
        '{"loop_hz": true}',
        '{"loop_hz": 30}',  # does not divide 1000
        '{"loop_hz": 50.0}',  # integer settings must be ints: the node cannot run its ticks on a float period
        '{"ttl_ms": 100.5}',  # ... nor pack a float into SET_SPEED's u16
        '{"encoder_lines": 390.5}',
        "[" * 2000 + "]" * 2000,  # nesting deep enough to exhaust the parser's stack
        "\xff\xfe{}",
    )
    for k, text in enumerate(bad):
        assert store.load(written("bad%d" % k, text)) is None, text[:40]
