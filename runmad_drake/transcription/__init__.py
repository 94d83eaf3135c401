"""Program building blocks: collocation of implicit dynamics into a Drake
``MathematicalProgram`` (``collocation``, ``static``), bounds, costs, tracking terms,
constraints (periodicity, impulse bands), the curve constraint, leg clearance, the soft
dynamics of a first stage, and initial guesses."""
