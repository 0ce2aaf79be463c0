"""Type stubs of the tlfr extension module."""

from os import PathLike
from typing import Dict, List, Literal, Mapping, Optional, Tuple, TypedDict, Union, overload

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_Floats = npt.ArrayLike
_Image = npt.NDArray[np.float32]

class ThinLensDict(TypedDict):
    fov_y: float
    focus_distance: float
    lens_radius: float

class CheckEvidence(TypedDict):
    alternative: str
    ratio: float
    z: float

class CheckField(TypedDict):
    field: Literal["lens", "time", "coc", "motion", "y"]
    status: Literal["consistent", "suspect", "not testable"]
    message: str
    alternative: Optional[str]
    evidence: List[CheckEvidence]

class CheckReport(TypedDict):
    consistent: bool
    samples_used: int
    samples_tested: int
    fields: List[CheckField]

class SampleBuffer:
    """A buffer of camera samples and the camera constants needed to reconstruct from them."""

    @staticmethod
    def from_arrays(
        width: int,
        height: int,
        *,
        x: _Floats,
        y: _Floats,
        u: _Floats,
        v: _Floats,
        t: _Floats,
        w: _Floats,
        radiance: _Floats,
        motion: Optional[_Floats] = None,
        dwdx: Optional[_Floats] = None,
        dwdy: Optional[_Floats] = None,
        coc: Tuple[float, float] = (0.0, 0.0),
        thin_lens: Optional[Mapping[str, float]] = None,
        shutter: Tuple[float, float] = (0.0, 1.0),
        albedo: Optional[_Floats] = None,
        normal: Optional[_Floats] = None,
        channels: Optional[Mapping[str, _Floats]] = None,
    ) -> SampleBuffer: ...
    def save(self, path: _Path) -> None: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def len(self) -> int: ...
    def __len__(self) -> int: ...
    @property
    def coc(self) -> Tuple[float, float]: ...
    @property
    def thin_lens(self) -> Optional[ThinLensDict]: ...
    @property
    def shutter(self) -> Tuple[float, float]: ...
    @property
    def display_window(self) -> Optional[Tuple[int, int, int, int]]: ...
    @property
    def spp_range(self) -> Tuple[int, int]: ...
    @property
    def channel_names(self) -> List[str]: ...
    @property
    def x(self) -> npt.NDArray[np.float32]: ...
    @property
    def y(self) -> npt.NDArray[np.float32]: ...
    @property
    def u(self) -> npt.NDArray[np.float32]: ...
    @property
    def v(self) -> npt.NDArray[np.float32]: ...
    @property
    def t(self) -> npt.NDArray[np.float32]: ...
    @property
    def w(self) -> npt.NDArray[np.float32]: ...
    @property
    def dwdx(self) -> npt.NDArray[np.float32]: ...
    @property
    def dwdy(self) -> npt.NDArray[np.float32]: ...
    @property
    def radiance(self) -> npt.NDArray[np.float32]: ...
    @property
    def motion(self) -> npt.NDArray[np.float32]: ...
    def channel(self, name: str) -> Optional[npt.NDArray[np.float32]]: ...
    def arrays(self) -> Dict[str, npt.NDArray[np.float32]]: ...

def load(path: _Path) -> SampleBuffer: ...
def check(buffer: SampleBuffer) -> CheckReport: ...
@overload
def reconstruct(
    buffer: SampleBuffer,
    rps: int = 128,
    method: Literal["tlfr", "box", "tent"] = "tlfr",
    threads: Optional[int] = None,
    focus_distance: Optional[float] = None,
    aperture: Optional[float] = None,
    seed: int = 0,
    stats: Literal[False] = False,
    box_blend: bool = True,
    tent_radius: float = 2.0,
    device: Literal["cpu", "gpu", "auto"] = "cpu",
) -> _Image: ...
@overload
def reconstruct(
    buffer: SampleBuffer,
    rps: int = 128,
    method: Literal["tlfr", "box", "tent"] = "tlfr",
    threads: Optional[int] = None,
    focus_distance: Optional[float] = None,
    aperture: Optional[float] = None,
    seed: int = 0,
    *,
    stats: Literal[True],
    box_blend: bool = True,
    tent_radius: float = 2.0,
    device: Literal["cpu", "gpu", "auto"] = "cpu",
) -> Tuple[_Image, Dict[str, Union[float, str]]]: ...
class Features(TypedDict, total=False):
    """Reconstructed features: ``depth`` always, ``albedo`` and ``normal`` when the samples
    carry those channels."""

    albedo: _Image
    normal: _Image
    depth: _Image

def reconstruct_features(
    buffer: SampleBuffer,
    rps: int = 128,
    threads: Optional[int] = None,
    focus_distance: Optional[float] = None,
    aperture: Optional[float] = None,
    seed: int = 0,
) -> Features: ...
def render(
    scene: str,
    spp: int,
    width: int = 320,
    height: int = 180,
    seed: int = 0,
    extra_channels: bool = False,
    threads: Optional[int] = None,
    overscan: int = 0,
    sampler: str = "sobol",
) -> SampleBuffer: ...
def render_reference(
    scene: str,
    spp: int,
    width: int = 320,
    height: int = 180,
    seed: int = 0,
    threads: Optional[int] = None,
) -> _Image: ...
def preset_names() -> List[str]: ...
def psnr(test: npt.ArrayLike, reference: npt.ArrayLike) -> float: ...
def relmse(test: npt.ArrayLike, reference: npt.ArrayLike) -> float: ...
def ssim(test: npt.ArrayLike, reference: npt.ArrayLike) -> float: ...
