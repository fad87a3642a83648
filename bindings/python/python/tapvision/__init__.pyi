"""Type stubs of tapvision's Python API (the classes live in the compiled `tapvision._native`)."""

from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

class Detections:
    """Instances found in one image."""

    boxes: npt.NDArray[np.float32]
    """N×4 boxes (x1, y1, x2, y2) in the image's pixels."""
    scores: npt.NDArray[np.float32]
    """N confidence scores."""
    classes: npt.NDArray[np.int64]
    """N class ids, indices into `names`."""
    masks: npt.NDArray[np.bool_]
    """N×H×W instance masks at the image's resolution."""
    names: List[str]
    """The model's class names by id."""
    timing_ms: Dict[str, float]
    """Milliseconds per stage: preprocess, forward, decode_nms, masks, total."""
    def __len__(self) -> int: ...

class Detector:
    """A segmentation model on the GPU; the defaults are ultralytics predict's."""

    def __init__(
        self,
        weights: Union[str, PathLike],
        imgsz: Optional[int] = None,
        conf: float = 0.25,
        iou: float = 0.7,
        max_det: int = 300,
        classes: Optional[Sequence[int]] = None,
        agnostic: bool = False,
        square: bool = False,
    ) -> None:
        """Load a tapvision weights file (.safetensors); imgsz None takes the file's own."""
    @property
    def names(self) -> List[str]: ...
    @property
    def imgsz(self) -> int: ...
    def detect(self, image: npt.NDArray[np.uint8], bgr: bool = False) -> Detections:
        """Detections in an H×W×3 uint8 C-contiguous image (RGB, or BGR with bgr=True)."""

class Solution:
    """One frame's tapping poses, in mm in the depth camera's frame."""

    status: str
    """"ok" or "failed"."""
    reason: Optional[str]
    """Why the frame failed, None when solved."""
    positions: npt.NDArray[np.float64]
    """N×3 cut points."""
    a: npt.NDArray[np.float64]
    """N×3 unit vectors from each cut point to the trunk axis."""
    o: npt.NDArray[np.float64]
    """N×3 unit vectors along the cut, perpendicular to a."""
    n: npt.NDArray[np.float64]
    """N×3 unit vectors a × o."""
    rotations: npt.NDArray[np.float64]
    """N×3×3 tool rotations: columns (o, n, a), i.e. tool z = a, x = o, y = n."""
    quaternions_xyzw: npt.NDArray[np.float64]
    """N×4 unit quaternions (x, y, z, w) of the rotations, w ≥ 0 (ROS's order)."""
    skeleton: npt.NDArray[np.float64]
    """M×3 points of the trunk's skeleton, every 10 mm."""
    axis: Optional[Tuple[float, float, float]]
    radius_mm: Optional[float]
    timing_ms: Dict[str, float]
    """Milliseconds per stage, as poses.json's timing_ms, plus library_call (the whole call)."""
    detections: Detections
    @property
    def ok(self) -> bool: ...

class Pipeline:
    """Detection and the pose pipeline for one RGB-D camera."""

    def __init__(
        self,
        weights: Union[str, PathLike],
        camera: Union[str, PathLike, Dict[str, Any]],
        imgsz: Optional[int] = None,
        conf: float = 0.25,
    ) -> None:
        """camera: a camera.json path or a dict in its format."""
    def solve(
        self, color: npt.NDArray[np.uint8], depth: npt.NDArray[np.uint16], bgr: bool = False
    ) -> Solution:
        """Poses for one frame: colour H×W×3 uint8 at the camera's colour size, depth H×W uint16."""

def camera_import(
    source: str,
    *,
    color: Optional[Union[str, PathLike]] = None,
    depth: Optional[Union[str, PathLike]] = None,
    depth_to_color: Optional[Union[str, PathLike]] = None,
    calibration: Optional[Union[str, PathLike]] = None,
    registered: bool = False,
    depth_unit_mm: float = 1.0,
    depth_mode: str = "nfov-unbinned",
    color_resolution: str = "1080p",
) -> Dict[str, Any]:
    """camera.json as a dict from driver calibration files, as `tapvision camera import`:
    source "ros" or "open3d" (color, and depth with depth_to_color or registered=True), "k4a"
    (calibration, depth_mode, color_resolution, registered) or "realsense" (calibration,
    registered). Bad files raise ValueError with the CLI's one-line message."""
