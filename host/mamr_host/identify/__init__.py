"""Identify the robot from its logs: excitation experiments, and a grey-box fit of the dynamics
model's parameters (``mamr-host experiment``, ``mamr-host identify``; docs/identification.md).

* :mod:`.experiments`: open-loop command schedules, and running them on the model;
* :mod:`.logdata`: a run log as measured poses plus the commands in force;
* :mod:`.freeparams`: the parameters that can be fitted, their units and bounds;
* :mod:`.fit`: the fit (segment-wise restarts, latency as a parameter, uncertainties);
* :mod:`.report`: the printed estimates, the fitted preset file and the validation figure.
"""
