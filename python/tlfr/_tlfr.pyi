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
    """A buffer of camera samples and the camera constants needed to reconstruct from them,
    with the shadow light field of the scene's area light when the samples were rendered for
    soft-shadow (7D) reconstruction."""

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
    def save(self, path: _Path, index_tile: Optional[int] = None) -> None:
        """Writes the buffer in the format its extension names; ``index_tile=N`` gives a
        ``.tlfr`` file a spatial index of ``N``-pixel tiles, as ``tlfr convert`` writes. A
        buffer with a shadow light field goes to a ``.tlfr`` file only, without an index."""
    @property
    def has_shadow_field(self) -> bool:
        """Whether the buffer holds a shadow light field, from which ``reconstruct`` makes
        soft shadows."""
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
    shadows: bool = True,
    lens_integral: bool = True,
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
    shadows: bool = True,
    lens_integral: bool = True,
) -> Tuple[_Image, Dict[str, Union[float, str]]]: ...
class Features(TypedDict, total=False):
    """Reconstructed features: ``depth`` always, ``albedo`` and ``normal`` when the samples
    carry those channels; with ``shading_noise=True`` and albedo, the variances
    ``shading_noise`` (what the colour keeps of the samples' shading noise), ``sample_noise``
    (one sample's) and ``location_noise`` (what it keeps of the locations' integration of
    shading)."""

    albedo: _Image
    normal: _Image
    depth: _Image
    shading_noise: _Image
    sample_noise: _Image
    location_noise: _Image

def reconstruct_features(
    buffer: SampleBuffer,
    rps: int = 128,
    threads: Optional[int] = None,
    focus_distance: Optional[float] = None,
    aperture: Optional[float] = None,
    seed: int = 0,
    shading_noise: bool = False,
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
    frame: int = 0,
    shadow_spp: Optional[int] = None,
    shadow_grid: Optional[Tuple[int, int]] = None,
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
def write_image(path: _Path, image: npt.ArrayLike, exposure: float = 0.0) -> None:
    """Writes a ``(height, width, 3)`` image as ``tlfr reconstruct -o`` does: ``.exr``,
    ``.pfm`` (float32 RGB) or ``.png`` (8-bit sRGB, scaled by ``2**exposure`` first)."""

def read_image(path: _Path) -> _Image:
    """Reads an ``.exr`` (its first RGB layer) or ``.pfm`` image as ``(height, width, 3)``
    float32."""

_Window = Tuple[int, int, int, int]

class TilePlan:
    """What the tile-by-tile reconstruction of one ``.tlfr`` file needs from the whole file,
    and its tiles; from :func:`plan_tiles`. Pickles (as JSON)."""

    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> TilePlan: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def window(self) -> _Window:
        """The pixels reconstructed, ``(x, y, width, height)``."""
    @property
    def tile_size(self) -> int: ...
    @property
    def guard(self) -> int:
        """The widest guard band read around any tile, in pixels."""
    def region(self, tile: _Window) -> _Window:
        """The pixels whose samples ``tile`` (one of ``tiles``) reads, ``(x, y, width,
        height)``: the tile and as far around it as the blur near it reaches."""
    @property
    def nominal_spp(self) -> int: ...
    @property
    def sample_count(self) -> int: ...
    @property
    def plan_seconds(self) -> float: ...
    @property
    def tiles(self) -> List[_Window]:
        """The tiles, row-major, each ``(x, y, width, height)``."""
    @property
    def tile_bytes(self) -> int:
        """About how many bytes of memory reconstructing one tile takes."""
    def __len__(self) -> int: ...

class TilePart:
    """One reconstructed tile (estimates and box moments of its pixels); from
    :func:`reconstruct_tile`. Pickles (32 bytes a pixel)."""

    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(data: bytes) -> TilePart: ...
    @property
    def tile(self) -> _Window: ...
    @property
    def samples_read(self) -> int:
        """Samples read for the tile: its own and its guard band's."""
    @property
    def stats(self) -> Dict[str, Union[float, int]]: ...

def plan_tiles(path: _Path, tile: int = 512) -> TilePlan:
    """Plans the tile-by-tile reconstruction of a ``.tlfr`` file in tiles of ``tile`` pixels
    (a multiple of 16): one pass over its samples in bounded memory."""

def check_tile_options(
    rps: int = 128,
    method: Literal["tlfr", "box", "tent"] = "tlfr",
    threads: Optional[int] = None,
    focus_distance: Optional[float] = None,
    aperture: Optional[float] = None,
    seed: int = 0,
    box_blend: bool = True,
    tent_radius: float = 2.0,
    device: Literal["cpu", "gpu", "auto"] = "cpu",
) -> None:
    """Raises ``ValueError`` when the options of :func:`reconstruct` cannot be honoured tile
    by tile (a box or tent filter, refocusing, a GPU)."""

def reconstruct_tile(
    path: _Path,
    plan: TilePlan,
    tile: Union[int, _Window],
    rps: int = 128,
    method: Literal["tlfr", "box", "tent"] = "tlfr",
    threads: Optional[int] = None,
    focus_distance: Optional[float] = None,
    aperture: Optional[float] = None,
    seed: int = 0,
    box_blend: bool = True,
    tent_radius: float = 2.0,
    device: Literal["cpu", "gpu", "auto"] = "cpu",
) -> TilePart:
    """Reconstructs one tile (an index into ``plan.tiles`` or one of its windows) of the
    ``.tlfr`` file, reading only the samples of the tile and its guard band."""

def assemble_tiles(
    plan: TilePlan,
    parts: List[TilePart],
    rps: int = 128,
    method: Literal["tlfr", "box", "tent"] = "tlfr",
    threads: Optional[int] = None,
    focus_distance: Optional[float] = None,
    aperture: Optional[float] = None,
    seed: int = 0,
    box_blend: bool = True,
    tent_radius: float = 2.0,
    device: Literal["cpu", "gpu", "auto"] = "cpu",
) -> _Image:
    """The image of the plan's window from every tile's part, once each, in any order: bit for
    bit :func:`reconstruct` of the whole file with the same options."""
