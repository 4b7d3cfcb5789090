"""Commissioning a machine in one run (issue 20): checks against the machine at rest, an excitation
played with the controller OFF under stated limits, identification with uncertainty, a robust design,
the new design against the current one, the switch-over on confirmation, an HTML report.

* `core`: pure (no rclpy, no clock): the `Sequencer` (phases, checks, the watch and its aborts), `Limits`,
  `Plan`, the checks' verdicts.
* `simlink`: the in-process simulator as the machine (`SimulatorLink`), `truth_machine` (a machine whose
  resonance and damping differ from its preset's).
* `run.commission`: every step, what `boom-slope commission` runs.
"""
