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
COULOMB_VELOCITY = 0.0  # rad/s (m/s); 0: Coulomb friction·sign(q̇), > 0: friction·tanh(q̇/V)

# ----- streaming and performance -----
CHUNK_SAMPLES = 65536  # samples read, computed and written at a time (at most: see CHUNK_BYTES)
CHUNK_BYTES = 320 * 2**20  # a chunk's working memory: wide runs get fewer samples (rnecli.chunking)
CHUNK_ROW_BYTES = 1024  # memory per sample of a chunk, beyond its bodies (time, buffers; measured)
CHUNK_BODY_BYTES = 512  # memory per sample and moving body or base DOF (kinematics, columns; measured)
CHUNK_MIN_SAMPLES = 1024  # the automatic chunk length never goes below this
THREADS = 1  # processes for the dynamics

# ----- MCAP input and output -----
TIME_SOURCES = ("auto", "header", "log")
TIME_SOURCE = "auto"
REORDER_WINDOW = 1.0  # s of log time within which out-of-order messages are sorted
OUTPUT_TOPIC = "/rnecli/joint_states"
MEASURED_EFFORT_TOPIC = "/rnecli/measured_effort"
WRENCH_TOPIC_PREFIX = "/rnecli/wrench/"
SYNC_TOLERANCE = 0.05  # s: the longest gap between two base/wrench messages a joint sample is interpolated in
BASE_WRENCH_TOPIC = "/rnecli/base_wrench"  # a floating base's wrench (WrenchStamped, frame id = the base link)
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
RETIME_MAX_SAMPLES = 2_000_000  # output samples of one retiming (held in memory at once, ~2.3 GiB; a smaller --dt errs)
RETIME_BYTES_PER_SAMPLE = 1200  # memory a retimed sample needs while it is checked (measured: 250k samples, +278 MB)
RETIME_TOLERANCE = 0.005  # how far over a limit a sample may stay when grid refinement stalls (0.5 %)

# ----- identify -----
IDENTIFY_PRIOR_WEIGHT = 1e-6  # pull towards the robot file's parameters, relative to the data's weight
IDENTIFY_RANK_TOLERANCE = 1e-10  # eigenvalue of the column-scaled normal matrix below which a direction is lost
IDENTIFY_POORLY_EXCITED = 0.1  # relative standard deviation above which a base parameter is poorly excited

# ----- excite -----
EXCITE_HARMONICS = 5
EXCITE_PERIOD = 10.0  # s
EXCITE_RATE = 100.0  # Hz
EXCITE_STARTS = 32  # random starts of the condition-number optimisation (the best two are optimised)
EXCITE_ITERATIONS = 200  # L-BFGS-B iterations per optimised start (the time budget usually ends it first)
EXCITE_BUDGET = 30.0  # s of condition-number optimisation
EXCITE_RANDOM_DRAWS = 9  # random series whose median condition number is the baseline reported

# ----- batch -----
BATCH_OUTPUT_FORMATS = ("csv", "mcap", "parquet", "feather")
BATCH_OUTPUT_FORMAT = "csv"
SCHEDULER_TIMEOUT = 10.0  # s: batch --scheduler gives up reaching the Dask scheduler after this long

# ----- Rerun recordings -----
RERUN_MAX_RATE = 100.0  # Hz of trajectory time, for poses and wrench arrows
RERUN_DECIMATE = 1  # every N-th sample of the time series

# ----- MCAP results: the robot for viewers (/tf, /tf_static, /robot_description) -----
TF_MAX_RATE = RERUN_MAX_RATE  # Hz of trajectory time, /tf messages at most (as the Rerun recording's poses)
# ----- CSV exports of other tools -----
TIME_UNITS = ("s", "ms", "us", "ns")  # --time-unit choices (rnecli.io.csv_dialects.TIME_UNITS: their scales)
INFO_FORMATS = ("text", "json")  # rnecli info --format
INFO_FORMAT = "text"
