"""Co-Ego hazard narration: geometric trigger, narration policy, VLM back-ends and speech.

Importing this package pulls in numpy and the standard library only; OpenCV, torch,
transformers, onnxruntime, pyttsx3 and sounddevice are imported by the modules that use them.
"""

__version__ = "0.1.0"
