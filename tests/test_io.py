"""Save/load of shooting solutions (fmus.openloop.io): exact round trip, hash over every parameter."""
import json

import numpy as np
import pytest

from fmus.openloop.io import cache_stem, load_or_solve, load_result, parameter_hash, save_result
from fmus.openloop.shooting import STATUS_OK, ShootingOptions, ShootingProblem

P = ShootingProblem()


@pytest.fixture(scope="session")
def cached_default(tmp_path_factory):
    cache = tmp_path_factory.getbasetemp() / "openloop_cache"
    res, _ = load_or_solve(P, cache)
    assert res.status == STATUS_OK, res.message
    return cache, res


def test_round_trip_is_exact(cached_default, tmp_path):
    _, res = cached_default
    js, npz = save_result(res, tmp_path / "sol")
    back = load_result(js)
    assert back.t_f_s == res.t_f_s and back.weight_f_lb == res.weight_f_lb
    np.testing.assert_array_equal(back.lam0, res.lam0)
    for name in ("t_s", "stage", "states", "costates", "alpha_rad", "H", "H_alpha", "H_alpha_alpha"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.problem == res.problem and back.residuals == res.residuals
    assert back.alpha_mean(100.0, 100.5) == res.alpha_mean(100.0, 100.5)


def test_hash_covers_every_parameter_to_the_last_bit():
    h = parameter_hash(P)
    assert parameter_hash(ShootingProblem()) == h
    assert parameter_hash(P.replace(h0_ft=np.nextafter(P.h0_ft, 1e9))) != h
    assert parameter_hash(P.replace(data=P.data.replace(cd0=np.nextafter(P.data.cd0, 1.0)))) != h
    assert parameter_hash(P.replace(data=P.data.replace(spherical_earth=False))) != h
    assert parameter_hash(P, ShootingOptions(rtol=1e-11)) != h


def test_a_tampered_or_foreign_cache_entry_is_not_used(cached_default, tmp_path):
    _, res = cached_default
    js, _ = save_result(res, cache_stem(tmp_path, P))
    meta = json.loads(js.read_text())
    meta["problem"]["h0_ft"] = 9407.0  # parameters no longer match the stored hash
    js.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="hash"):
        load_result(js)
    # The right file name but another case asked for: rejected as well.
    js2, _ = save_result(res, tmp_path / "other")
    with pytest.raises(ValueError, match="differs"):
        load_result(js2, parameter_hash(P.replace(h0_ft=9407.0)))
