"""Every default value of rnecli, defined once: the library's keyword defaults and the command line's
option defaults both come from here, so ``--help`` and a library call cannot disagree.

Cheap to import on purpose (no numpy, nothing of rnecli): ``rnecli --help`` reads it. SI units, radians.
"""

from __future__ import annotations

# ----- the torque model -----
GRAVITY = (0.0, 0.0, -9.81)  # m/s², in the base frame
DERIVE_METHODS = ("central", "spline", "savgol")
DERIVE = "central"
SAVGOL_WINDOW = 11  # samples (odd)
SAVGOL_ORDER = 3  # polynomial degree
FRICTION = True  # viscous and Coulomb joint friction on

# ----- streaming and performance -----
CHUNK_SAMPLES = 65536  # samples read, computed and written at a time
THREADS = 1  # processes for the dynamics

# ----- MCAP input and output -----
TIME_SOURCES = ("auto", "header", "log")
TIME_SOURCE = "auto"
REORDER_WINDOW = 1.0  # s of log time within which out-of-order messages are sorted
OUTPUT_TOPIC = "/rnecli/joint_states"
MEASURED_EFFORT_TOPIC = "/rnecli/measured_effort"
WRENCH_TOPIC_PREFIX = "/rnecli/wrench/"
MCAP_FORMATS = ("cdr", "json")
MCAP_FORMAT = "cdr"

# ----- analysis -----
EFFORT_MARGIN = 1.0  # fraction of each effort limit that counts as exceeded
VELOCITY_MARGIN = 1.0
TABLE_FORMATS = ("text", "markdown", "json")
TABLE_FORMAT = "text"

# ----- retime (toppra) -----
VELOCITY_SCALE = 1.0
EFFORT_SCALE = 1.0
TORQUE_LIMITS = True  # the effort limits constrain the motion, through the dynamics
RETIME_DT = 0.001  # s, output sample period
START_VELOCITY = 0.0  # fraction of the fastest path speed the velocity limits allow
END_VELOCITY = 0.0
RETIME_TOLERANCE = 0.005  # how far over a limit a sample may stay when grid refinement stalls (0.5 %)

# ----- identify -----
IDENTIFY_PRIOR_WEIGHT = 1e-6  # pull towards the robot file's parameters, relative to the data's weight
IDENTIFY_RANK_TOLERANCE = 1e-10  # eigenvalue of the column-scaled normal matrix below which a direction is lost
IDENTIFY_POORLY_EXCITED = 0.1  # relative standard deviation above which a base parameter is poorly excited

# ----- excite -----
EXCITE_HARMONICS = 5
EXCITE_PERIOD = 10.0  # s
EXCITE_RATE = 100.0  # Hz
EXCITE_STARTS = 8  # random starts of the condition-number optimisation
EXCITE_ITERATIONS = 30  # L-BFGS-B iterations

# ----- batch -----
BATCH_OUTPUT_FORMATS = ("csv", "mcap")
BATCH_OUTPUT_FORMAT = "csv"

# ----- Rerun recordings -----
RERUN_MAX_RATE = 100.0  # Hz of trajectory time, for poses and wrench arrows
RERUN_DECIMATE = 1  # every N-th sample of the time series
