"""Frequency-domain identification: FRF estimation from time series, rational transfer-function
fitting, excitation design, and the identified-model file.

    measure u(t), y(t) ──signals──▶ one uniform grid ──frf──▶ G(f_k), σ²_k ──rational──▶ N(s)/D(s)
                                                                                  │
                                                   modelfile (write/read) ◀───────┘

* `excitation.design_multisine`: random-phase multisine, log grid, low crest factor, within the
  actuator's stroke and speed and, with a prior model, the boom's predicted roll (`shape='prior'`
  holds the lines down where the prior amplifies); `multisine_for_actuator` from a preset.
* `frf.periodic_frf` (exact per-line estimate over whole periods, with noise variances) and
  `frf.welch_frf` (H1/H2, coherence) for random excitation; `signals` puts signals sampled at
  different rates with jitter onto one grid first, and says how; a `signals.SampleComposition`
  says how each sample was made (the roll estimator's pair of left and right ranges at their ages,
  a sensor's latency), and the FRF is then that of the underlying signal.
* `rational.fit_rational`: Levy → Sanathanan–Koerner → maximum likelihood (Levenberg–Marquardt),
  covariance, natural frequency and damping, cost against its expected value;
  `rational.fisher_covariance` for the Cramér–Rao bound.
* `lpm.local_polynomial_frf`: the Local Polynomial Method for arbitrary excitation (sweeps, steps,
  noise, operating data), one record or several, in closed loop through a reference; its noise
  variances feed the ML fit on each record's DFT lines with a transient term per record.
* `order.scan_orders`: order and delay found (the cost test, MDL or AIC; nested starts; degenerate
  fits set aside); `rational.fit_rational(..., delay=None)` estimates a delay at given orders.
* `validation`: the model driven by the measured input against the measured output (fit %, whiteness).
* `sources.read_signals`: a bag or a table to typed `MeasuredSignals` (what the command reads).
* `pipeline.identify` (two sampled signals, given orders) and `pipeline.identify_records` (one or
  several `Record`s, order and delay found): all of the above; what `boom-slope identify` runs and a
  script calls, e.g.

      from boom_slope.identification import identify_records, read_signals
      result = identify_records([read_signals(p).record() for p in ("sweep1.csv", "sweep2.csv")])
      result.fit.resonance, result.fit.delay_s, result.validation[0].fit_percent
* `modelfile.write_model_file` / `read_model_file`: the YAML that `boom-slope design` reads.

End to end: `boom_slope.sim.excitation` plays the excitation on a simulated machine (the
`identification` scenario), `boom-slope identify` reads the bag; the workflow from designing the
excitation to simulating with the controller designed from the model file is in
`boom_slope.commands.identify`'s help, and test/test_identification_e2e.py checks that it recovers
the simulator's own linearised model within the fit's stated uncertainty.

Pure Python (numpy/scipy): no rclpy, no clock.
"""
from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.excitation import Multisine, design_multisine
from boom_slope.identification.frf import FrequencyResponse, periodic_frf, resolution_warnings, welch_frf
from boom_slope.identification.lpm import Experiment, local_polynomial, local_polynomial_frf
from boom_slope.identification.modelfile import (
    IdentifiedModel,
    ModelFileError,
    read_model_file,
    write_model_file,
)
from boom_slope.identification.order import OrderScan, scan_orders
from boom_slope.identification.pipeline import (
    Identification,
    Record,
    estimate_frf,
    estimate_frf_records,
    identify,
    identify_records,
)
from boom_slope.identification.rational import RationalFit, fisher_covariance, fit_rational
from boom_slope.identification.signals import SampleComposition
from boom_slope.identification.sources import (
    BagSelection,
    MeasuredSignals,
    read_bag,
    read_signals,
    read_table,
)
from boom_slope.identification.validation import Validation

__all__ = [
    "BagSelection",
    "Experiment",
    "FrequencyResponse",
    "Identification",
    "IdentificationError",
    "IdentifiedModel",
    "MeasuredSignals",
    "ModelFileError",
    "Multisine",
    "OrderScan",
    "RationalFit",
    "Record",
    "SampleComposition",
    "Validation",
    "design_multisine",
    "estimate_frf",
    "estimate_frf_records",
    "fisher_covariance",
    "fit_rational",
    "identify",
    "identify_records",
    "local_polynomial",
    "local_polynomial_frf",
    "periodic_frf",
    "read_bag",
    "read_model_file",
    "read_signals",
    "read_table",
    "resolution_warnings",
    "scan_orders",
    "welch_frf",
    "write_model_file",
]
