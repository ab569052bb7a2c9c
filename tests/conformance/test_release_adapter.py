"""``conformance/adapters/fpo_release.py`` against a stand-in of the released code's interface.

The released code is not part of fpo-ref (``tools/release_conformance.sh`` runs the adapter on a
checkout of it). Here a stand-in ``omnisafe`` package, written for this test from the interface
that docs/released_code.md describes and computing with ``fpo_ref.core``, has the classes and
methods the adapter calls: ``FPOAdapter.rollout`` (clipped stored values, a path finished at every
end with its bootstrap), ``VectorFPOBuffer`` (``store``, ``finish_path``, ``get`` with the
standardisation switches) and ``FPO._process_data`` / ``FPO._calculate_penalty_term``. With the
population std it passes every output the adapter reads; with the unbiased std (the release's
``torch.std``) exactly the standardised outputs fail, as in the report on the release.
"""

from __future__ import annotations

import importlib
import sys
import textwrap

import pytest

torch = pytest.importorskip("torch")

from fpo_ref.conformance.checker import load_adapter, load_vectors, run_cases  # noqa: E402

STAND_IN = {
    "omnisafe/__init__.py": "",
    "omnisafe/adapter/__init__.py": "",
    "omnisafe/common/__init__.py": "",
    "omnisafe/common/buffer/__init__.py": "",
    "omnisafe/algorithms/__init__.py": "",
    "omnisafe/algorithms/on_policy/__init__.py": "",
    "omnisafe/algorithms/on_policy/fpo/__init__.py": "",
    "omnisafe/adapter/fpo_adapter.py": '''
        import torch

        class FPOAdapter:
            def reset(self):
                return self._env.reset()

            def step(self, act):
                return self._env.step(act)

            def rollout(self, steps_per_epoch, agent, buffer, logger):
                g = self._cfgs.algo_cfgs.cost_gamma
                obs, _ = self.reset()
                for step in range(steps_per_epoch):
                    act, v, f, rc, logp = agent.step(obs)
                    nxt, r, cost, term, trunc, info = self.step(act)
                    f = torch.where(cost == 1, torch.ones_like(f), f.clamp(0.0, g))
                    rc = torch.where(cost == 0, torch.ones_like(rc), rc.clamp(0.0, g))
                    buffer.store(obs=obs, act=act, reward=r, cost=cost, value_r=v, value_c=f, value_rc=rc,
                                 logp=logp)
                    obs = nxt
                    for i in range(len(term)):
                        if not (step == steps_per_epoch - 1 or term[i] or trunc[i]):
                            continue
                        if term[i]:
                            last = (torch.zeros(1), torch.zeros(1), torch.ones(1))
                        else:
                            src = info["final_observation"][i] if trunc[i] else obs[i]
                            _, lv, lf, lrc, _ = agent.step(src)
                            last = (lv.reshape(1), lf.clamp(0, 1).reshape(1), lrc.clamp(0, 1).reshape(1))
                        buffer.finish_path(*last, idx=i)
    ''',
    "omnisafe/common/buffer/vector_fpo_buffer.py": '''
        import torch
        from fpo_ref import core

        DDOF = 0

        def _std(x):
            return (x - x.mean()) / (x.std(correction=DDOF) + 1e-8)

        class VectorFPOBuffer:
            def __init__(self, obs_space, act_space, size, gamma, cost_gamma, lam, lam_c, advantage_estimator,
                         penalty_coefficient, standardized_adv_r, standardized_adv_c, num_envs, device):
                self.k = dict(gamma=gamma, gamma_c=cost_gamma, lam=lam, lam_c=lam_c)
                self.std = standardized_adv_r
                self.rows = [[] for _ in range(num_envs)]
                self.ends = [{} for _ in range(num_envs)]

            def store(self, **data):
                for i, rows in enumerate(self.rows):
                    rows.append({k: v[i] for k, v in data.items()})

            def finish_path(self, last_r, last_c, last_rc, idx=0):
                self.ends[idx][len(self.rows[idx]) - 1] = (last_r, last_c, last_rc)

            def _env(self, i):
                rows, ends = self.rows[i], self.ends[i]
                col = {k: torch.stack([row[k] for row in rows]).double() for k in rows[0]}
                end = torch.tensor([t in ends for t in range(len(rows))], dtype=torch.float64)
                nxt = {}
                for j, key in enumerate(("value_r", "value_c", "value_rc")):
                    x = torch.cat([col[key][1:], col[key][-1:]])
                    for t, last in ends.items():
                        x[t] = float(last[j])
                    nxt[key] = x
                zero, k = torch.zeros_like(end), self.k
                c = col["cost"]
                col["adv_r"] = core.gae(col["reward"], col["value_r"], nxt["value_r"], zero, end, k["gamma"],
                                        k["lam"])
                col["adv_c"] = core.cdf_gae(c, col["value_c"], nxt["value_c"], zero, end, k["gamma_c"],
                                            k["lam_c"])
                col["adv_rc"] = core.cdf_gae(1 - c, col["value_rc"], nxt["value_rc"], zero, end, k["gamma_c"],
                                             k["lam_c"])
                for key, value in (("r", "value_r"), ("c", "value_c"), ("rc", "value_rc")):
                    col["target_value_" + key] = col[value] + col["adv_" + key]
                return col

            def get(self):
                cols = [self._env(i) for i in range(len(self.rows))]
                data = {k: torch.cat([c[k] for c in cols]) for k in cols[0]}
                if self.std:
                    data["unstandardized_adv_c"] = data["adv_c"]
                    for key in ("adv_r", "adv_c", "adv_rc"):
                        data[key] = _std(data[key])
                return {k: v.float() for k, v in data.items()}
    ''',
    "omnisafe/algorithms/on_policy/fpo/fpo.py": '''
        import torch
        from fpo_ref import core
        from omnisafe.common.buffer import vector_fpo_buffer

        class FPO:
            def _process_data(self, data):
                eps = self._feasibility_threshold
                beta = float(self._lagrange_in_region.lagrangian_multiplier)
                lam = float(self._lagrange_out_region.lagrangian_multiplier)
                vio = data["cost"] > 0
                fea = ~vio & (data["target_value_c"] < eps)
                adv = core.released_advantage(data["adv_r"], data["adv_c"], data["adv_rc"],
                                              data["target_value_c"], vio, eps, beta, lam)
                data.update(fea=fea, adv=vector_fpo_buffer._std(adv))
                return data

            def _calculate_penalty_term(self, data):
                self._actor_critic.actor(data["obs"])
                ratio = torch.exp(self._actor_critic.actor.log_prob(data["act"]) - data["logp"])
                return core.released_multiplier_terms(data["value_c"], data["unstandardized_adv_c"], ratio,
                                                      data["fea"], self._cfgs.algo_cfgs.cost_gamma,
                                                      self._feasibility_threshold)
    ''',
}

STANDARDISED = {"adv_r_std", "adv_f_std", "adv_rc_std", "adv_mixed"}
READ = {"adv_r", "adv_f", "adv_rc", "f_stored", "rc_stored", "target_v", "target_f", "target_rc", "feasible",
        "beta_objective", "lam_out_objective"} | STANDARDISED


@pytest.fixture
def stand_in(tmp_path, monkeypatch):
    pytest.importorskip("gymnasium")
    for name, text in STAND_IN.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    monkeypatch.setenv("FPO_RELEASE", str(tmp_path))
    saved = {k: v for k, v in sys.modules.items() if k == "omnisafe" or k.startswith("omnisafe.")}
    for k in saved:
        del sys.modules[k]
    yield tmp_path
    for k in [k for k in sys.modules if k == "omnisafe" or k.startswith("omnisafe.")]:
        del sys.modules[k]
    sys.modules.update(saved)
    if str(tmp_path) in sys.path:
        sys.path.remove(str(tmp_path))


def _failing(ddof: int) -> tuple[dict[str, int], set[str]]:
    adapter = load_adapter("conformance/adapters/fpo_release.py:adapter")
    adapter.classes()  # imports the stand-in from $FPO_RELEASE
    importlib.import_module("omnisafe.common.buffer.vector_fpo_buffer").DDOF = ddof
    (res,) = run_cases(adapter, load_vectors(), ["released_epoch_update"], float32=True)
    failing: dict[str, int] = {}
    provided = set()
    for case in res.cases:
        provided |= set(case.outputs)
        for name, o in case.outputs.items():
            failing[name] = failing.get(name, 0) + (not o.passed)
    return {k: v for k, v in failing.items() if v}, provided


def test_the_adapter_reads_the_release_interface_and_passes_with_the_population_std(stand_in):
    failing, provided = _failing(0)
    assert provided == READ and failing == {}


def test_with_the_unbiased_std_exactly_the_standardised_outputs_fail(stand_in):
    failing, _ = _failing(1)
    assert set(failing) == STANDARDISED
    assert failing["adv_rc_std"] == 4  # no-violation: A_R = 0 everywhere, standardised to 0 either way


def test_without_a_checkout_the_adapter_says_what_is_missing(monkeypatch, tmp_path):
    cls = type(load_adapter("conformance/adapters/fpo_release.py:adapter"))
    with pytest.raises(RuntimeError, match="set FPO_RELEASE"):
        cls(None).classes()
    with pytest.raises(RuntimeError, match="has no omnisafe package"):
        cls(tmp_path).classes()
