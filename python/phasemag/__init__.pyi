from os import PathLike
from typing import Any, Dict, Iterator, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, "PathLike[str]"]
_Frames = Union[npt.NDArray[np.uint8], npt.NDArray[np.uint16], npt.NDArray[np.float32], "Recording"]

def info() -> Dict[str, Any]: ...
def bound(wavelength: float, p2p: float, epsilon: float = 1.0) -> Dict[str, Any]: ...

class Recording:
    path: str
    def __len__(self) -> int: ...
    def __getitem__(self, index: int) -> npt.NDArray[np.float32]: ...
    def __iter__(self) -> Iterator[npt.NDArray[np.float32]]: ...
    @property
    def fps(self) -> Optional[float]: ...
    @property
    def shape(self) -> Tuple[int, ...]: ...
    @property
    def bits(self) -> int: ...
    @property
    def info(self) -> Dict[str, Any]: ...

def open(path: _Path) -> Recording: ...
def magnify(
    frames: _Frames,
    alpha: float,
    band: Tuple[float, float],
    fps: Optional[float] = None,
    pyramid: str = "half-octave",
    orientations: Optional[int] = None,
    depth: str = "auto",
    temporal: str = "ideal",
    order: int = 2,
    sigma: float = 0.0,
    attenuate: bool = False,
    reference_frame: int = 0,
    keep_highpass: bool = False,
    denoise: Optional[str] = None,
    window: Tuple[int, int] = (15, 15),
    noise: Optional[float] = None,
    lambda_: float = 0.2,
    tol: float = 1e-4,
    max_iter: int = 300,
    magnification: str = "eulerian",
    field_step: int = 8,
    field_radius: float = 16.0,
    crops: Optional[str] = None,
) -> npt.NDArray[np.float32]: ...

class Magnifier:
    def __init__(
        self,
        alpha: float,
        band: Tuple[float, float],
        fps: float,
        pyramid: str = "half-octave",
        orientations: Optional[int] = None,
        depth: str = "auto",
        temporal: str = "butterworth",
        order: int = 2,
        sigma: float = 0.0,
        attenuate: bool = False,
        keep_highpass: bool = False,
    ) -> None: ...
    def push(self, frame: npt.NDArray[Any]) -> list[npt.NDArray[np.float32]]: ...
    def flush(self) -> list[npt.NDArray[np.float32]]: ...

def track(
    frames: _Frames,
    method: str = "phase",
    roi: Optional[Tuple[int, int, int, int]] = None,
    reference_frame: int = 0,
) -> npt.NDArray[np.float32]: ...
def denoise(
    frames: _Frames,
    method: str = "wiener",
    window: Tuple[int, int] = (15, 15),
    noise: Optional[float] = None,
    lambda_: float = 0.2,
    tol: float = 1e-4,
    max_iter: int = 300,
) -> npt.NDArray[np.float32]: ...
def sweep(output: _Path, input: Optional[_Path] = None, **options: Any) -> Dict[str, Any]: ...
def modes(frames: Any, output: _Path, **options: Any) -> Dict[str, Any]: ...
