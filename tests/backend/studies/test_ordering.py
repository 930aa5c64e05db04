"""Item ids sort the way people number them."""
from backend.studies.ordering import natural_key


def test_numbers_inside_ids_sort_as_numbers():
    ids = ["synth_10", "synth_2", "synth_1", "synth_0", "Synth_3", "b", "a10b", "a9c", "002"]
    assert sorted(ids, key=natural_key) == ["002", "a9c", "a10b", "b", "synth_0", "synth_1", "synth_2", "Synth_3",
                                           "synth_10"]
