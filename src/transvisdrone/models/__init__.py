"""Network modules: YOLOv5 blocks, backbone, neck, temporal blocks, head, and the detector."""

from .detector import TransVisDrone, build_model

__all__ = ["TransVisDrone", "build_model"]
