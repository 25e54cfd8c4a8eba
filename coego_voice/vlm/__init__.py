"""Describers: turn the image of a hazard into a short text. One interface, three back-ends
(transformers, onnxruntime, geometric), chosen through the model registry."""

from coego_voice.vlm.base import Describer, DescriberError, GeometricDescriber
from coego_voice.vlm.factory import make_describer

__all__ = ["Describer", "DescriberError", "GeometricDescriber", "make_describer"]
