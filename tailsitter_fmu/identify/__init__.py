"""Parameter identification: the phi parameters of a twin-propeller tail sitter from a static
wind-tunnel campaign (``windtunnel``) or from flight data (``flight``), by weighted least squares on
the model's own wrench (docs/identification.md).

Modules, one job each:

* ``regressors``: the wrench of Eqs. 14-21, 60-68, 79, 88, 93-98 written as a linear function of
  lifted coefficients (products of the physical parameters) given the flow;
* ``parameters``: which physical parameters each command estimates, their units, what each needs;
* ``lsq``: weighted Gauss-Newton with per-value variances, the positive-definiteness constraint,
  standard errors (independent, coloured residuals, block jackknife, HC3) and correlations;
* ``noise``: a channel's noise as the residuals show it (constant, load-proportional, mixed);
* ``colored``: the coloured-residual covariance of Morelli and Klein; ``coverage``: the acceptance
  regions of coverage counts;
* ``rank``: refusing designs that cannot determine a parameter, naming it and why;
* ``constraints``: Phi symmetric positive definite (Theorem III.1) and the other physical bounds;
* ``bounds``: the values beyond physical reason that are refused before a fit;
* ``campaign``: the wind-tunnel CSV; ``windtunnel``: its fit;
* ``result_csv``: a flight's CSV; ``flight_data``: flight columns to aligned, filtered samples;
  ``flight``: its fit;
* ``synthetic``: wrenches measured through the FMU itself (test campaigns, the example file);
* ``report``, ``plots``, ``output``: the text report, the PNG, the parameter file.
"""
