"""Suite-wide settings: hypothesis draws a fixed sequence of examples (derandomized), so a
run is reproducible and a failure found once is found again."""

from hypothesis import settings

settings.register_profile("safefly", derandomize=True)
settings.load_profile("safefly")
