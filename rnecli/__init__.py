"""rnecli: joint torques and forces along a robot motion, by recursive Newton–Euler.

The library API (the CLI, :mod:`rnecli.cli`, is a thin layer over it):

- :func:`rnecli.loaders.load_robot` — a URDF or DH-TOML robot file to a :class:`~rnecli.model.RobotModel`.
- :func:`rnecli.dynamics.inverse_dynamics` — batched Newton–Euler over a (T, n) trajectory.
- :mod:`rnecli.trajectory` — trajectories, joint-name matching, derivative estimation.
- :mod:`rnecli.pipeline` — the torque pipeline over trajectory chunks, and its :class:`~rnecli.pipeline.TorqueOptions`.
- :mod:`rnecli.run` — whole jobs, file to file: :func:`~rnecli.run.run_torques`, :func:`~rnecli.run.run_retime`.
- :mod:`rnecli.session` — what a run observes besides its result: the analysis report, the friction fit.
- :mod:`rnecli.retime` — time-optimal retiming of a path (toppra); :mod:`rnecli.batch` — many files at once.
- :mod:`rnecli.io` — trajectory readers and result writers (CSV, MCAP).
- :mod:`rnecli.defaults` — every default value; :mod:`rnecli.provenance` — what a result records of its origin.
"""

__version__ = "0.1.0"
