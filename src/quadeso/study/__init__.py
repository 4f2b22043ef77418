"""Studies: sweeps and Monte Carlo over scenario files, in chunks, to a Parquet dataset.

A study file (TOML) names a base scenario and what varies::

    [study]
    base = "../scenarios/hover_sf-eso.toml"   # a scenario file, relative to this file,
                                              # or an inline [base] table
    chunk = 256                               # scenarios per chunk (default 1024)
    seeds = 4                                 # seed = 0, 1, 2, 3 (or a list of seeds)

    [grid]                                    # one axis per key
    "estimator.omega_q" = [20.0, 40.0, 70.0]

    [[zip]]                                   # keys that vary together: one axis
    "plant.mass" = [0.5, 0.6, 0.7]
    "plant.izz" = [0.0093, 0.0103, 0.0113]

    [random]                                  # one axis of `draws` random draws
    draws = 100
    seed = 1
    [random.vary]
    "plant.ixx" = { distribution = "uniform", low = 0.005, high = 0.0065 }
    "estimator.omega_psi" = { distribution = "log-uniform", low = 5.0, high = 50.0 }
    "sensors.position_noise" = { distribution = "normal", mean = 1e-3, std = 2e-4 }

Keys are the dotted keys of the scenario file (``estimator.omega_q``,
``wind.turbulence.wind_speed_20ft``, ``controller`` with whole tables as values, ...); a value
is written as in a scenario file.  The study's scenarios are every combination of the axes
(the cartesian product, the first axis outermost, the seeds innermost); scenario i is the same
for any chunk size.

Running: the scenarios of a chunk run as one :class:`quadeso.batch.Batch` on all cores, each
built and checked by the single-scenario path (scenarios whose blocks differ run on their own
composition's loop).  Each finished chunk is written at
once, atomically, as one Parquet file of the dataset folder: Ctrl-C or a crash keeps the
chunks written, and :func:`run_study` with ``resume=True`` runs only the missing ones, giving
the same dataset as an uninterrupted run.

The dataset has one row per scenario: ``index``, the varied values (one column per key),
``label``, ``status``, ``message``, ``t_stop``, ``t_fail`` (when a failed run stopped, null
for the others) and every metric per axis (``iae_x``, ..., ``rms_psi``).  The Parquet metadata
(key ``quadeso``) holds the quadeso version, the base scenario (as a scenario file) and the
study; ``_study.json`` in the folder holds the same for the whole dataset.
"""

from quadeso.study.dataset import (
    MANIFEST,
    METADATA_KEY,
    METRICS,
    PART,
    VEHICLE_METRICS,
    BadChunk,
    chunk_path,
    identity,
    read_manifest,
    read_study,
    row_scenario,
    study_metadata,
)
from quadeso.study.plan import (
    DEFAULT_CHUNK,
    MAX_SCENARIOS,
    Axis,
    Study,
    default_folder,
    load_study,
    study_from_spec,
    study_from_text,
)
from quadeso.study.run import (
    CONNECT_TIMEOUT,
    BadChunks,
    StudyRun,
    check_chunk,
    chunk_batch,
    run_chunk,
    run_study,
)

__all__ = ["CONNECT_TIMEOUT", "DEFAULT_CHUNK", "MANIFEST", "MAX_SCENARIOS", "METADATA_KEY",
           "METRICS", "PART", "VEHICLE_METRICS",
           "Axis", "BadChunk", "BadChunks", "Study", "StudyRun", "check_chunk", "chunk_batch",
           "chunk_path", "default_folder", "identity", "load_study", "read_manifest",
           "read_study", "row_scenario", "run_chunk", "run_study", "study_from_spec",
           "study_from_text", "study_metadata"]
