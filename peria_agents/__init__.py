"""PERIA-Bench agents: the Agent interface and reference agents (PERIA itself lands here too).

Importing this package is cheap (numpy only): model code lives in submodules that the registry
imports only when an agent is built.
"""

from peria_agents.base import AGENT_INFO_KEYS, PLANS_IN, Agent, AgentSpec, Plan, exposes_plans

__all__ = ["AGENT_INFO_KEYS", "PLANS_IN", "Agent", "AgentSpec", "Plan", "exposes_plans", "TopCamera"]


def __getattr__(name: str):
    if name == "TopCamera":  # lazy: importing peria_envs registers every env
        from peria_envs.camera import TopCamera

        return TopCamera
    raise AttributeError(name)
