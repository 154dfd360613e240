# Persisted settings under both interpreters: canonical text, atomic replace, every kind of bad file.
import os

from slave.store import Store, canonical, gains_from_e4, gains_to_e4

DIR = "/tmp" if "tmp" in os.listdir("/") else "."


def fresh(name):
    path = DIR + "/ddr-store-" + name + ".json"
    for p in (path, path + ".tmp"):
        try:
            os.remove(p)
        except OSError:
            pass
    return Store(os, path), path


def test_canonical_text_sorts_keys_at_every_level():
    assert canonical({"b": 1, "a": {"d": [1, 2], "c": "x"}}) == '{"a":{"c":"x","d":[1,2]},"b":1}'


def test_save_then_load_is_exact():
    s, _ = fresh("exact")
    gains = {"l": [519001, 8650003, 299999], "r": [1, 2, 3]}
    s.save({"decode": 2, "estimator": "pll"}, gains)
    body, ok = s.load()
    assert ok and body["gains_e4"] == gains and body["config"] == {"decode": 2, "estimator": "pll"}


def test_missing_file_is_not_ok():
    s, _ = fresh("missing")
    assert s.load() == (None, False)


def test_corrupt_and_foreign_files_are_not_ok():
    s, path = fresh("corrupt")
    s.save({}, {"l": [1, 2, 3], "r": [4, 5, 6]})
    with open(path) as f:
        text = f.read()
    for bad in (text.replace("[1,2,3]", "[1,2,4]"), text[:-5], "", "[]", text.replace('"version":1', '"version":2'),
                text.replace("[1,2,3]", "[1,2]")):
        with open(path, "w") as f:
            f.write(bad)
        assert s.load()[1] is False, bad


def test_an_interrupted_replace_recovers_from_the_temporary_file():
    s, path = fresh("interrupted")
    s.save({"decode": 4}, {"l": [1, 2, 3], "r": [4, 5, 6]})
    os.rename(path, path + ".tmp")  # power lost after the old file was removed, before the rename
    body, ok = s.load()
    assert ok and body["config"]["decode"] == 4


def test_gain_scaling_round_trips_the_defaults():
    g = {"kp": 51.9, "ki": 865.0, "awc_gain": 30.0}
    assert gains_to_e4(g) == [519000, 8650000, 300000]
    assert gains_from_e4([519000, 8650000, 300000]) == g
