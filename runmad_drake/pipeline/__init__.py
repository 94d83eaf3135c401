"""The study workflow: a problem, how to solve it, and one output folder.

A study is a :class:`~runmad_drake.problems.base.Problem` (built by
:func:`~runmad_drake.problems.build_standing`, :func:`~runmad_drake.problems.build_running`
or :func:`~runmad_drake.problems.build_curved`) plus :class:`JobSettings` (solver, start,
iteration limits). :func:`solve_problem` runs it and returns a
:class:`~runmad_drake.io.results.Result`; :func:`write_outputs` writes its folder::

    from runmad_drake.data import load_bundled
    from runmad_drake.dynamics import RunmadDynamics
    from runmad_drake.model import load_runmad
    from runmad_drake.pipeline import JobSettings, solve_problem, write_outputs
    from runmad_drake.problems import RunningSettings, build_running
    from runmad_drake.problems.running import recommended_duration_bounds

    model, data = load_runmad(), load_bundled("straight")
    dynamics = RunmadDynamics(model)
    settings = RunningSettings(50, vertical_impulse_band=(0.98, 1.02),
                               foot_impulse_band=(0.4, 0.6), symmetry="half",
                               duration_bounds=recommended_duration_bounds(data))
    problem = build_running(model, dynamics, data, settings)  # as ``runmad run``
    result, _ = solve_problem(problem, JobSettings(init="random", seed=0))
    write_outputs(result, model, dynamics, "out/running", tracking=problem.data)

What :func:`solve_problem` does, in order (:mod:`.stages`):

1. **Start.** ``JobSettings.init``: a random start (every variable uniform within its
   bounds, the feet grounded), the problem's data guess, or a previous result (a standing
   pose repeated along the cycle, the problem's own ``warm_guess``, or the result
   resampled by phase). The IPOPT barrier start follows the start
   (:data:`WARM_START_IPOPT_OPTIONS`, :data:`DATA_START_IPOPT_OPTIONS`).
2. **Multi-start** (:mod:`.multistart`): a random start tries seed after seed until one
   converges and the problem accepts it (``Problem.accept_random_start``: standing on flat
   feet, a running gait), up to ``JobSettings.random_attempts``.
3. **Stages**: optionally the problem at a coarse N first (``coarse_nodes``); for a start
   far from any solution (random, or standing → running) a soft first stage, the
   multibody rows as a penalty (the problem's recipe, :func:`soft_start_recipe`); then the
   exact problem, restarted once from its last iterate when it stalls feasibly at
   ``max_iter``. Iterations and times of all stages and attempts are summed.
4. **Result** (:mod:`.packaging`): states, controls, duration, settings, solver status,
   history and the model hash. Converged is not accepted: the verdict on a running cycle
   is :func:`~runmad_drake.analysis.acceptance.running_verdict`.

:func:`write_outputs` (:mod:`.outputs`) saves the result (atomically; a failed solve
never replaces a successful ``result.npz``), the OpenSim files, ``summary.json`` with the
checks of :mod:`runmad_drake.analysis.checks`, the figures and the 3D animation.
"""

from runmad_drake.pipeline.multistart import choose_attempt
from runmad_drake.pipeline.outputs import EXPORT_FILES, export_opensim, write_outputs
from runmad_drake.pipeline.packaging import add_earlier_stage, package_result
from runmad_drake.pipeline.settings import (
    AUTO,
    DATA_START_IPOPT_OPTIONS,
    FIRST_STAGE_IPOPT_OPTIONS,
    NAMED_INITS,
    RANDOM_INITS,
    WARM_START_IPOPT_OPTIONS,
    JobSettings,
    SoftStartRecipe,
    soft_start_recipe,
)
from runmad_drake.pipeline.stages import initial_guess, is_static_start, solve_problem

__all__ = [
    "AUTO",
    "DATA_START_IPOPT_OPTIONS",
    "EXPORT_FILES",
    "FIRST_STAGE_IPOPT_OPTIONS",
    "NAMED_INITS",
    "RANDOM_INITS",
    "WARM_START_IPOPT_OPTIONS",
    "JobSettings",
    "SoftStartRecipe",
    "add_earlier_stage",
    "choose_attempt",
    "export_opensim",
    "initial_guess",
    "is_static_start",
    "package_result",
    "soft_start_recipe",
    "solve_problem",
    "write_outputs",
]
