"""The simulator: scenes, a vectorized ray caster for both cameras, agents, collisions.

Used by the tests (mock cameras that behave like cameras), by `coego sim` (the paper's study
reproduced) and by `coego demo`.
"""
