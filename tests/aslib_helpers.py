"""A tiny hand-written ASlib scenario (4 instances, 2 algorithms) whose numbers are worked out
by hand in the tests: cutoff 10, so PAR10 charges 100.

    inst  A                         B            feature steps (costs)
    i1    2 ok                      5 ok         base 1, extra 0.5 (unused: 100)
    i2    10 timeout (as cutoff)    3 ok
    i3    100 timeout (as 10x)      9.5 ok       -> with 1.5 feature time, B is a timeout
    i4    4 crash                   1 ok         base says presolved: solved at cost 1
"""

from __future__ import annotations

from pathlib import Path

DESCRIPTION = """\
scenario_id: tiny
performance_measures: runtime
maximize: [false]
performance_type: [runtime]
algorithm_cutoff_time: '10'
algorithm_cutoff_memory: '?'
features_cutoff_time: null
features_cutoff_memory: 0
algorithms_deterministic: [A, B]
algorithms_stochastic: ''
features_deterministic: [f1, f2, f3]
features_stochastic: null
number_of_feature_steps: 3
default_steps: [extra]
feature_steps:
  base:
    provides: [f1]
  extra:
    provides: [f2]
    requires: base
  unused:
    provides: [f3]
metainfo_algorithms:
  A: {configuration: '', deterministic: true}
  B: {configuration: '', deterministic: true}
"""

RUNS_HEAD = """\
@RELATION runs
@ATTRIBUTE instance_id STRING
@ATTRIBUTE repetition NUMERIC
@ATTRIBUTE algorithm STRING
@ATTRIBUTE runtime NUMERIC
@ATTRIBUTE runstatus {ok, timeout, memout, not_applicable, crash, other}
@DATA
"""
RUNS = [
    "i1,1,A,2,ok",
    "i1,1,B,5,ok",
    "i2,1,A,10,timeout",
    "i2,1,B,3,ok",
    "i3,1,A,100,timeout",
    "i3,1,B,9.5,ok",
    "i4,1,A,4,crash",
    "i4,1,B,1,ok",
]
VALUES = """\
@RELATION values
@ATTRIBUTE instance_id STRING
@ATTRIBUTE repetition NUMERIC
@ATTRIBUTE f1 NUMERIC
@ATTRIBUTE f2 NUMERIC
@ATTRIBUTE f3 NUMERIC
@DATA
i1,1,0.0,1.0,7
i2,1,1.0,0.0,7
i3,1,2.0,?,7
i4,1,3.0,1.0,7
"""
STATUS = """\
@RELATION status
@ATTRIBUTE instance_id STRING
@ATTRIBUTE repetition NUMERIC
@ATTRIBUTE base {ok, timeout, memout, presolved, crash, other, unknown}
@ATTRIBUTE extra {ok, timeout, memout, presolved, crash, other, unknown}
@ATTRIBUTE unused {ok, timeout, memout, presolved, crash, other, unknown}
@DATA
i1,1,ok,ok,ok
i2,1,ok,ok,ok
i3,1,ok,crash,ok
i4,1,presolved,ok,ok
"""
COSTS = """\
@RELATION costs
@ATTRIBUTE instance_id STRING
@ATTRIBUTE repetition NUMERIC
@ATTRIBUTE base NUMERIC
@ATTRIBUTE extra NUMERIC
@ATTRIBUTE unused NUMERIC
@DATA
i1,1,1,0.5,100
i2,1,1,0.5,100
i3,1,1,0.5,100
i4,1,1,?,100
"""
CV = """\
@RELATION cv
@ATTRIBUTE instance_id STRING
@ATTRIBUTE repetition NUMERIC
@ATTRIBUTE fold NUMERIC
@DATA
i1,1,1
i2,1,1
i3,1,2
i4,1,2
"""


def write_tiny(root: Path, **override: str) -> Path:
    """Write the tiny scenario into ``root``; ``override`` replaces a file's text by name
    (``description``, ``runs``, ``values``, ``status``, ``costs``, ``cv``); ``""`` omits it."""
    root.mkdir(parents=True, exist_ok=True)
    files = {
        "description": ("description.txt", DESCRIPTION),
        "runs": ("algorithm_runs.arff", RUNS_HEAD + "\n".join(RUNS) + "\n"),
        "values": ("feature_values.arff", VALUES),
        "status": ("feature_runstatus.arff", STATUS),
        "costs": ("feature_costs.arff", COSTS),
        "cv": ("cv.arff", CV),
    }
    for key, (name, text) in files.items():
        text = override.get(key, text)
        if text:
            (root / name).write_text(text, encoding="utf-8")
    return root
