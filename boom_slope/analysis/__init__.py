"""Bag reading (rosbags), metrics, figures and reports.

A run's metrics: `evaluate.evaluate(run, Options(...))` runs the `sections/` (one part of the
metrics each) over a `context.RunContext`; the preset's passive suspension the run is judged against
is `passive_suspension`, a bag of ranges only is paired in `ranges_only`."""
