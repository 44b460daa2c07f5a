"""which_task: the instructed task's credit against its scene partner's, on the same trajectory."""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")   # before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from eval.imitate.credit import partial_credit, with_hand_to_obj  # noqa: E402
from eval.imitate.inputs import open_sim  # noqa: E402
from eval.imitate.scenes import reset_shared  # noqa: E402
from eval.imitate.which_task import Scored, Shadow, credit_or_zero, which_task  # noqa: E402


def _infos(o2t, near, success):
    return [{"obj_to_target": d, "near_object": n, "grasp_success": 0, "success": s}
            for d, n, s in zip(o2t, near, success)]


def test_which_task_on_synthetic_infos():
    # the drawer opened: drawer-open completes, while under drawer-close the handle only moved away
    opened = _infos([0.11, 0.08, 0.04, 0.02], [1, 1, 1, 1], [0, 0, 0, 1])
    as_close = [dict(i, hand_to_obj=0.03) for i in _infos([0.10, 0.12, 0.15, 0.17], [0] * 4, [0] * 4)]
    own, other = partial_credit(opened, "drawer-open").score, partial_credit(as_close, "drawer-close").score
    assert (own, other) == (1.0, 0.25)
    assert which_task(own, [other]) == 1.0 and which_task(other, [own]) == 0.0
    assert which_task(0.25, [0.25]) == 0.5 and which_task(0.0, [0.0]) == 0.5     # ties, both 0 included
    assert which_task(0.5, [0.25, 0.75]) == 0.0 and which_task(1.0, []) is None   # no partner: not counted
    assert credit_or_zero([], "drawer-open") == 0.0


@pytest.mark.filterwarnings("ignore:Constant\\(s\\) may be too high")
def test_shadow_reports_what_the_partner_env_would():
    """The partner's infos from copied states equal those of a partner env stepped with the same actions."""
    sim, partner, lockstep = open_sim("drawer-open", 16), open_sim("drawer-close", 16), open_sim("drawer-close", 16)
    try:
        obs = reset_shared(sim, 5)
        for s in (partner, lockstep):
            reset_shared(s, 5)
        shadow = Shadow(partner)
        env, infos, expected = Scored(sim.env, [shadow]), [], []
        for _ in range(80):
            action = np.clip(sim.policy.get_action(obs), -1, 1).astype(np.float32)
            obs, _, _, _, info = env.step(action)
            infos.append(info)
            o, _, _, _, i = lockstep.env.step(action)
            expected.append(with_hand_to_obj(i, o))
        assert len(shadow.infos) == len(expected) == 80 and "hand_to_obj" in infos[0]
        for got, want in zip(shadow.infos, expected):
            assert got.keys() == want.keys()
            assert all(got[k] == pytest.approx(want[k], abs=1e-9) for k in want)
        assert partial_credit(infos, "drawer-open").score == 1.0
        assert credit_or_zero(shadow.infos, "drawer-close") < 1.0
    finally:
        for s in (sim, partner, lockstep):
            s.close()
