"""tapvision from Python: YOLOv8n-rubber on the GPU (Vulkan) and the RGB-D tapping-pose pipeline.

    import tapvision
    det = tapvision.Detector("models/yolov8n-rubber.safetensors")
    found = det.detect(rgb)                 # H×W×3 uint8; bgr=True for OpenCV images
    pipe = tapvision.Pipeline("models/yolov8n-rubber.safetensors", "camera.json")
    sol = pipe.solve(rgb, depth)            # depth: H×W uint16
    sol.positions, sol.a, sol.o, sol.n      # N×3 arrays, mm and unit vectors, depth camera frame
    camera = tapvision.camera_import("ros", color="color.yaml", registered=True)  # camera.json dict

Weights are uploaded and GPU pipelines built once per object; calls release the GIL while the GPU
works. Bad input raises ValueError, GPU trouble RuntimeError, with the CLI's one-line messages.
"""

from ._native import Detections, Detector, Pipeline, Solution, __version__, camera_import

__all__ = ["Detector", "Detections", "Pipeline", "Solution", "camera_import", "__version__"]
