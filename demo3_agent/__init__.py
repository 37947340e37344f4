"""DEMO3 (ICML 2025) on a TD-MPC2 backbone: the reference agent for StageGym.

Work in progress: the pure maths (:mod:`demo3_agent.math`) and layers are in place; the world
model, the two training phases and the training entry point follow.
"""
