"""The planner-agent base every planning method shares: domain from the harness, one plan per
primitive shared by ``plan`` and ``act``, the actor that fits the plan, subgoal images resized."""

from __future__ import annotations

import numpy as np
import pytest

from peria_agents.base import AGENT_INFO_KEYS, Plan
from peria_agents.planner import ACTOR_FOR, PlannerAgent, actor_checkpoint, resize_image
from peria_bench import harness

BOWLS = "PERIA/PutBlockInMatchingBowl-v0"


class EchoPlanner(PlannerAgent):
    """Plans a fixed sentence and a tiny copy of the observation; counts its calls."""

    name = "echo"
    plans_in = "both"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.calls = 0
        self.domains: list[str] = []

    def load_planner(self, folder: str) -> str:
        return folder

    def planner_checkpoint(self, domain: str) -> str:
        self.domains.append(domain)
        return f"<{domain}>"

    def propose(self, planner, obs, info) -> Plan:
        self.calls += 1
        small = obs["top_rgb"][::4, ::4]
        return Plan(subinstruction="put the red block in the red bowl", subgoal_image=small)


def test_actor_names_and_resize():
    assert actor_checkpoint("blocks_bowls", "goal") == "cliport/goal"
    assert actor_checkpoint("letters", "both") == "cliport/letters/both"
    assert actor_checkpoint("blocks_bowls", "language") == "cliport/language_objects"  # DEFAULT_ACTORS
    assert actor_checkpoint("letters", "language") == "cliport/letters/language_roles"
    assert actor_checkpoint("vima", "language") == "cliport/vima/language"
    assert ACTOR_FOR == {"language": "language", "image": "goal", "both": "both"}
    img = np.random.default_rng(0).random((24, 32, 3)).astype(np.float32)
    out = resize_image(img, (128, 96))
    assert out.shape == (96, 128, 3) and out.dtype == np.uint8
    assert "domain" in AGENT_INFO_KEYS


def test_plan_and_act_share_one_plan_and_domain_reaches_the_agent():
    agent = EchoPlanner()
    _, results = harness.evaluate(agent, [BOWLS], 1, [0], progress=False, workers=0, env_kwargs={"level": "L1"})
    r = results[0]
    assert r.error is None, r.error
    assert agent.domains == ["blocks_bowls"]  # loaded once, for the harness's domain
    assert agent.calls == r.steps  # plan() and act() of a step share one proposal
    assert len(r.plan_steps) == r.steps and all("ssim" in s for s in r.plan_steps)
    assert agent.history == ["put the red block in the red bowl"] * r.steps
    assert agent.actor.cfg.variant == "both"
    # the learned plan metrics of the domain's committed frozen encoder (issue 16 item 6)
    step = r.plan_steps[0]
    assert step["encoder"].startswith("components/blocks_bowls/vision@")
    assert -1 <= step["text_cosine"] <= 1 and -1 <= step["image_text_cosine"] <= 1
    assert len(step["enc_pred"]) == len(step["enc_gt"]) == 128


def test_learned_frechet_of_steps_known_answers():
    from peria_bench.learned_metrics import frechet_of_steps

    rng = np.random.default_rng(0)
    feats = rng.normal(size=(40, 8)).tolist()
    same = [{"enc_pred": f, "enc_gt": f} for f in feats]
    assert frechet_of_steps(same) == pytest.approx(0.0, abs=1e-9)
    shifted = [{"enc_pred": [v + 1.0 for v in f], "enc_gt": f} for f in feats]
    assert frechet_of_steps(shifted) == pytest.approx(8.0, rel=1e-6)  # a mean shift c in D dims: D c^2
    assert frechet_of_steps(same[:1]) is None and frechet_of_steps([{"enc_pred": feats[0]}] * 3) is None


def test_a_planner_without_a_checkpoint_says_so():
    class Missing(EchoPlanner):
        planner_checkpoint = PlannerAgent.planner_checkpoint
        name = "no-such-method"

    agent = Missing()
    with pytest.raises(Exception, match="no-such-method/blocks_bowls"):
        agent.reset("x", {}, {"domain": "blocks_bowls"})
        _ = agent.planner
