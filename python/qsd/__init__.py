"""qsd: the `.bd` behavior-descriptor language for Python RL code.

Check a spec, evaluate its BDs on NumPy trajectories (exactly as `qsd eval`),
stream them step by step with the encoder, score populations by diversity,
put a spec's BD into Gymnasium's ``info["bd"]`` (``qsd.gym``), and train a
QSD-PBT population with the Rust trainer on a Gymnasium env (``qsd.train``).

>>> import numpy as np, qsd
>>> spec = qsd.check("streams { x: number }\\nbd mean_x = mean(x)\\n")
>>> spec.evaluate({"x": np.array([1.0, 2.0, 3.0, 5.0])}, [3, 1]).tolist()
[[2.0], [5.0]]
"""

from ._qsd import (
    Encoder,
    EnvError,
    EvalError,
    InternalError,
    Measure,
    Spec,
    SpecError,
    TrainError,
    TrajError,
    __version__,
    check,
    score,
)
from ._train import cross_eval, rollout, train

__all__ = [
    "Encoder",
    "EnvError",
    "EvalError",
    "InternalError",
    "Measure",
    "Spec",
    "SpecError",
    "TrainError",
    "TrajError",
    "__version__",
    "check",
    "cross_eval",
    "rollout",
    "score",
    "train",
]
