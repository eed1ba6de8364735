"""Calibration studies through the engine models (issue 22, spec 07): the optimiser of
:mod:`jturbo.optimize` on the operating-point models of :mod:`jturbo.engine`.

* :mod:`jturbo.studies.spec` -- STUDY.toml (engine, maps, families, cases, controls, constraints) and the
  built-in studies (``bsfc_min``),
* :mod:`jturbo.studies.cng` -- study 2, the CNG engine model, the TLF fit (3.6) and its base calibration,
* :mod:`jturbo.studies.served_model` -- the compiled model served to the SQP kernel (value + exact Jacobian),
* :mod:`jturbo.studies.run` -- a study end to end, :mod:`jturbo.studies.report` / :mod:`jturbo.studies.plot`
  -- its result folder and figures.

Layering: above jturbo.optimize and jturbo.engine; imports no cli and no lab.
"""

from jturbo import _config  # noqa: F401  (float64)
