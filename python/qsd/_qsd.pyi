"""Typed stubs for the extension module (src/python in the qsd crate)."""

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

class Diagnostic(TypedDict):
    code: str
    severity: str  # "error" | "warning"
    message: str
    line: int  # 1-based
    column: int  # 1-based, in characters
    span: List[int]  # [start, end) byte offsets into the source
    help: Optional[str]

class BdInfo(TypedDict):
    name: str
    dim: int
    range: Tuple[float, float]  # inferred; ±inf when unbounded
    normalized: bool

class AccumulatorInfo(TypedDict):
    id: str
    kind: str
    expr: str

class SpecError(ValueError):
    """str() is the report `qsd check` prints; .diagnostics what `--format json` lists."""

    diagnostics: List[Diagnostic]
    file: str

class TrajError(ValueError):
    """Malformed trajectory input; where it is, when known."""

    stream: Optional[str]
    episode: Optional[int]
    step: Optional[int]

class EvalError(ValueError):
    """A BD could not be computed on an episode (str() points into the spec)."""

    code: str
    episode: Optional[int]
    bd: Optional[str]

class InternalError(RuntimeError):
    """A panic in the Rust library, caught at the boundary (a bug in qsd)."""

class TrainError(RuntimeError):
    """A training run (qsd.train) stopped on an error; str() is what `qsd train` prints."""

class EnvError(TrainError):
    """An env made by qsd.train's env_fn raised; str() names agent, env and step, __cause__ is the env's exception."""

StreamArrays = Mapping[str, npt.ArrayLike]

class Spec:
    @property
    def bds(self) -> List[BdInfo]: ...
    @property
    def columns(self) -> List[str]:
        """Column names of evaluate()'s result (vector BDs as name[i])."""
    @property
    def accumulators(self) -> List[AccumulatorInfo]: ...
    @property
    def streams(self) -> Dict[str, Dict[str, Any]]:
        """The schema: name -> {type, width, doc, bounds, names (discrete only)}."""
    @property
    def used_streams(self) -> List[str]: ...
    @property
    def schema(self) -> str: ...
    @property
    def warnings(self) -> List[Diagnostic]: ...
    @property
    def file(self) -> str: ...
    @property
    def source(self) -> str: ...
    def evaluate(
        self, streams: StreamArrays, episode_lengths: Sequence[int]
    ) -> npt.NDArray[np.float64]:
        """episodes x len(columns) BD values, exactly as `qsd eval`."""
    def evaluate_file(self, path: Union[str, os.PathLike[str]]) -> npt.NDArray[np.float64]: ...
    def encoder(self, num_envs: int, horizon: int = 1000) -> Encoder: ...

class Encoder:
    @property
    def num_envs(self) -> int: ...
    @property
    def num_features(self) -> int: ...
    @property
    def steps(self) -> List[int]: ...
    def reset(self, mask: Optional[Sequence[bool]] = None) -> None: ...
    def update(self, step_streams: StreamArrays, mask: Optional[Sequence[bool]] = None) -> None: ...
    def features(self) -> npt.NDArray[np.float32]: ...
    def bd_so_far(self, env: Optional[int] = None) -> npt.NDArray[np.float64]: ...
    def finalize(self, env: Optional[int] = None) -> npt.NDArray[np.float64]: ...

class Measure:
    @staticmethod
    def from_yaml(text_or_path: Union[str, os.PathLike[str]], bd_names: Sequence[str]) -> Measure: ...
    @property
    def bd_names(self) -> List[str]: ...
    @property
    def kind(self) -> str: ...
    def value(self, b: npt.ArrayLike) -> float: ...
    def value_and_grad(self, b: npt.ArrayLike) -> Tuple[float, npt.NDArray[np.float64]]: ...

def check(
    path_or_source: Union[str, os.PathLike[str]], *, schema: Optional[str] = None
) -> Spec: ...
def score(
    archive_path: Union[str, os.PathLike[str], Sequence[Union[str, os.PathLike[str]]]],
    diversity: Union[str, os.PathLike[str]],
    *,
    intervals: int = 10,
    rmin: Optional[float] = None,
    rmax: Optional[float] = None,
    population: Optional[int] = None,
    samples: int = 100,
    reduce: str = "mean",
    seed: int = 0,
    plot: Optional[Union[str, os.PathLike[str]]] = None,
) -> Any:
    """The dict (a list of dicts for several archives) `qsd score --format json` prints."""
def _train(
    config: str,
    factory: Optional[Any] = None,
    resume: Optional[str] = None,
    overwrite: bool = False,
    progress: bool = False,
    stop_after: Optional[int] = None,
) -> Dict[str, Any]:
    """The binding under qsd.train (qsd/_train.py)."""
def _rollout(
    checkpoint: str,
    factory: Optional[Any] = None,
    episodes: int = 1,
    seed: int = 0,
    greedy: bool = False,
    out: Optional[str] = None,
) -> Dict[str, Any]:
    """The binding under qsd.rollout (qsd/_train.py)."""
def _cross_eval(
    run: str,
    spec: str,
    out: str,
    factory: Optional[Any] = None,
    episodes: Optional[int] = None,
    seed: int = 0,
    greedy: bool = False,
) -> str:
    """The binding under qsd.cross_eval (qsd/_train.py)."""
