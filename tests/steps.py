"""The plant step of the tests whose subject is the code around the physics.

Every test of a grasp's or a push's physics runs at the scenario's default step
(``plant_config.time_step``, 1 ms since 2026-12-25). The tests of bookkeeping (a killed
campaign resumed, a crashed episode recorded, the same seed giving the same episode) check
what holds at any step, so they run at 2 ms, the default before, which halves their
simulation time. (The Grasp Network's training tests keep the default: their time is mostly
the network's, and a 2 ms step saved a tenth of it.)
"""

BOOKKEEPING_TIME_STEP = 0.002
# As a scenario override's mapping entry, for a flow-style YAML ``--set`` string.
BOOKKEEPING_PLANT = f"plant_config: {{time_step: {BOOKKEEPING_TIME_STEP}}}"
