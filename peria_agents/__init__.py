"""PERIA-Bench agents: the Agent interface and reference agents (PERIA itself lands here too)."""

from peria_agents.base import Agent, AgentSpec, Plan

__all__ = ["Agent", "AgentSpec", "Plan"]
