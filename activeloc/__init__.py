"""activeloc: active localization of multiple targets from noisy relative measurements."""

from activeloc.env import ActiveLocalizationEnv, EnvParams
from activeloc.transforms import BeliefImage, MultimodalObservation, RenderPixels, make_env

__all__ = ["ActiveLocalizationEnv", "EnvParams"]
__all__ += ["make_env", "MultimodalObservation", "BeliefImage", "RenderPixels"]
__version__ = "0.1.0"
