import numpy as np

from bullseye.tracers import TracerSet


def test_number_density_is_count_over_volume():
    position = np.zeros((1000, 3), np.float32)
    tracers = TracerSet(position, position.copy(), box_size=100.0, provenance={"kind": "x"})
    assert tracers.n_tracers == 1000
    assert tracers.number_density == 1000 / 100.0**3
