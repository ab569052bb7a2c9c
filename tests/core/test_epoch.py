"""``core.fpo_epoch_update`` / ``core.released_epoch_update``: entry checks, both backends, and the
standardisation against its definition (their values are checked by the conformance cases,
``tests/conformance/test_pipeline.py``, against per-step loops in exact rationals)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fpo_ref import core

SCALARS = dict(gamma=0.99, gamma_c=0.95, lam=0.95, lam_c=0.95, eps=0.1, beta=0.5, clip=0.2)


def _rollout(seed: int = 0, T: int = 6, n: int = 2) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"r": rng.normal(size=(T, n)), "c": (rng.random((T, n)) < 0.3).astype(float),
            "terminated": (rng.random((T, n)) < 0.2).astype(float),
            "truncated": (rng.random((T, n)) < 0.2).astype(float), "v": rng.normal(size=(T, n)),
            "v_next": rng.normal(size=(T, n)), "f": rng.uniform(-0.2, 1.2, (T, n)),
            "f_next": rng.uniform(-0.2, 1.2, (T, n)), "ratio": rng.uniform(0.5, 1.5, (T, n))}


def _paper(**arrays):
    return core.fpo_epoch_update(**arrays, **SCALARS, beta_lr=0.035)


def _released(**arrays):
    rng = np.random.default_rng(1)
    shape = arrays["r"].shape
    rc = {"rc": rng.uniform(-0.2, 1.2, shape), "rc_next": rng.uniform(-0.2, 1.2, shape)}
    if isinstance(arrays["r"], torch.Tensor):
        rc = {k: torch.as_tensor(v) for k, v in rc.items()}
    return core.released_epoch_update(**arrays, **rc, **SCALARS, lam_out=0.3)


def test_standardize_is_its_definition():
    x = np.array([1.0, 2.0, 4.0, -3.0])
    expected = (x - x.sum() / 4) / (np.sqrt(np.sum((x - x.sum() / 4) ** 2) / 4) + 1e-8)
    np.testing.assert_allclose(core.standardize(x), expected, rtol=1e-15)
    with pytest.raises(ValueError, match="standardize: x must hold at least one sample"):
        core.standardize(np.zeros(0))


@pytest.mark.parametrize("fn", [_paper, _released])
def test_torch_gives_the_numpy_values(fn):
    ro = _rollout()
    a = fn(**ro)
    b = fn(**{k: torch.as_tensor(v) for k, v in ro.items()})
    for name, value in vars(a).items():
        got = vars(b)[name]
        got = got.numpy() if isinstance(got, torch.Tensor) else got
        np.testing.assert_allclose(np.asarray(got, dtype=float), np.asarray(value, dtype=float), rtol=0,
                                   atol=1e-12, err_msg=name)


def test_bad_inputs_name_the_argument():
    ro = _rollout()
    with pytest.raises(ValueError, match=r"fpo_epoch_update: the rollout arrays must have shape \(T, n_envs"):
        _paper(**{k: v[:, 0] for k, v in ro.items()})
    with pytest.raises(ValueError, match="fpo_epoch_update: arguments must have the same shape"):
        _paper(**{**ro, "ratio": ro["ratio"][:-1]})
    with pytest.raises(ValueError, match="fpo_epoch_update: ratio must be >= 0"):
        _paper(**{**ro, "ratio": -ro["ratio"]})
    with pytest.raises(ValueError, match="fpo_epoch_update: c must hold only 0 and 1"):
        _paper(**{**ro, "c": ro["c"] * 2})
    with pytest.raises(ValueError, match="gamma_c must lie in the open interval"):
        core.fpo_epoch_update(**ro, **{**SCALARS, "gamma_c": 1.0}, beta_lr=0.1)
    with pytest.raises(ValueError, match="beta_lr must be >= 0"):
        core.fpo_epoch_update(**ro, **SCALARS, beta_lr=-1.0)
    with pytest.raises(ValueError, match="released_epoch_update: lam_out must be >= 0"):
        core.released_epoch_update(**ro, rc=ro["f"], rc_next=ro["f_next"], **SCALARS, lam_out=-0.1)
    with pytest.raises(TypeError, match="must be a numpy array or a torch tensor"):
        _paper(**{**ro, "r": ro["r"].tolist()})
    with pytest.raises(ValueError, match="released_stored_values: kind must be"):
        core.released_stored_values(ro["f"], ro["f_next"], ro["c"], ro["terminated"], ro["truncated"], 0.97,
                                    "cost")
