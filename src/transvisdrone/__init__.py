"""TransVisDrone: spatio-temporal drone-to-drone detection in aerial video."""

from .config import ModelConfig, TemporalConfig

__version__ = "0.1.0"

__all__ = ["Detector", "ModelConfig", "TemporalConfig", "__version__"]


def __getattr__(name: str):  # lazy: `import transvisdrone` stays light for the CLI
    if name == "Detector":
        from .api import Detector

        return Detector
    raise AttributeError(name)
