"""The FFT wrapper: round trip, wavenumbers, identical results for any worker count."""

import numpy as np
import pytest

from bullseye import _fft


@pytest.fixture
def restore_workers():
    saved = _fft.workers()
    yield
    _fft.set_workers(saved)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_workers_give_identical_results(restore_workers, dtype):
    field = np.random.default_rng(0).standard_normal((32, 32, 32)).astype(dtype)
    out = []
    for workers in (1, 2):
        _fft.set_workers(workers)
        fk = _fft.rfftn(field)
        out.append((fk, _fft.irfftn(fk * 1j, field.shape)))
    assert np.array_equal(out[0][0], out[1][0])
    assert np.array_equal(out[0][1], out[1][1])


def test_round_trip_and_plane_wave():
    n, box = 16, 40.0
    x = (np.arange(n) + 0.5) * box / n
    k = _fft.wavenumbers(n, box)
    # A plane wave of integer wavenumber 3 lands in bin 3 with amplitude n^3 / 2.
    field = np.cos(2 * np.pi * 3 * x / box)[:, None, None] * np.ones((n, n, n))
    fk = _fft.rfftn(field)
    assert abs(fk[3, 0, 0]) == pytest.approx(n**3 / 2)
    assert k[3] == pytest.approx(2 * np.pi * 3 / box)
    np.testing.assert_allclose(_fft.irfftn(fk, field.shape), field, atol=1e-12)
    kr = _fft.wavenumbers(n, box, real=True)
    assert len(kr) == n // 2 + 1 and kr[-1] == pytest.approx(np.pi * n / box)


@pytest.mark.parametrize("shape, axes", [((16, 16, 16), None), ((12, 10, 8), None),
                                         ((9, 7, 5), None), ((4, 16, 16), (1, 2))])  # fmt: skip
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_in_place_inverse_equals_plain_inverse(restore_workers, shape, axes, dtype):
    # The overwrite path runs the complex passes in the input's memory; it is the
    # same transform, rounded differently only by the per-pass 1/N (none for powers of 2).
    field = np.random.default_rng(1).standard_normal(shape).astype(dtype)
    fk = _fft.rfftn(field, axes=axes)
    plain = _fft.irfftn(fk, field.shape if axes is None else shape[1:], axes=axes)
    results = []
    for workers in (1, 2):
        _fft.set_workers(workers)
        work = fk.copy()
        results.append(_fft.irfftn(work, field.shape if axes is None else shape[1:],
                                   axes=axes, overwrite=True))  # fmt: skip
    assert np.array_equal(results[0], results[1])
    assert results[0].dtype == plain.dtype
    eps = np.finfo(dtype).eps
    np.testing.assert_allclose(results[0], plain, rtol=0, atol=8 * eps * np.abs(field).max())
    if all(n & (n - 1) == 0 for n in shape):
        assert np.array_equal(results[0], plain)
