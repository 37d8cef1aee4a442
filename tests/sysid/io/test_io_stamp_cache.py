"""Fields of one channel share their stamps: cleaning them once gives what cleaning each gives."""

import numpy as np

from sysid.io.timebase import clean_channel


def test_shared_stamps_cleaned_once_give_identical_channels_and_warnings():
    rng = np.random.default_rng(3)
    t = np.arange(1000, dtype=np.int64) * 1_000_000 + 1_700_000_000_000_000_000
    t[[10, 11]] = t[[11, 10]]  # out of order
    t[500] = t[499]  # duplicate stamp
    a, b = rng.standard_normal(1000), rng.standard_normal(1000)
    plain_w: list[str] = []
    plain = [clean_channel(n, t, v, where=f"f: {n}", sort=True, warnings=plain_w)
             for n, v in (("a", a), ("b", b))]
    cache: dict = {}
    cached_w: list[str] = []
    cached = [clean_channel(n, t, v, where=f"f: {n}", sort=True, warnings=cached_w,
                            stamp_cache=cache) for n, v in (("a", a), ("b", b))]
    assert len(cache) == 1
    for p, c in zip(plain, cached, strict=True):
        np.testing.assert_array_equal(p.t_ns, c.t_ns)
        np.testing.assert_array_equal(p.values, c.values)
        assert (p.period_ns, p.jitter_s) == (c.period_ns, c.jitter_s)
    assert plain_w == cached_w and len(plain_w) == 4


def test_cache_keyed_on_the_array_itself():
    t1 = np.arange(10, dtype=np.int64) * 1000
    t2 = t1.copy()
    t2[5] = t2[4]
    cache: dict = {}
    c1 = clean_channel("x", t1, np.ones(10), where="f", sort=True, warnings=[], stamp_cache=cache)
    c2 = clean_channel("y", t2, np.ones(10), where="f", sort=True, warnings=[], stamp_cache=cache)
    assert c1.t_ns.size == 10 and c2.t_ns.size == 9
