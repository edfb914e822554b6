"""Benchmark systems of the trajectory-optimization literature that the package does not ship (issue 19).

One model file per system, each a plain `bo_ddp_gym.DynamicsModel` subclass (docs/byo_model.md), so
`bo-ddp plan benchmarks/systems/acrobot.py:Acrobot` works on any of them. `benchmarks/zoo.py` runs the
solver on these, the package's cart-pole and the quadcopter with drag, from the solver's defaults,
against IPOPT (`planners/nlp.py`).
"""
