"""activeloc: active localization of multiple targets from noisy relative measurements."""

from activeloc.env import ActiveLocalizationEnv, EnvParams

__all__ = ["ActiveLocalizationEnv", "EnvParams"]
__version__ = "0.1.0"
