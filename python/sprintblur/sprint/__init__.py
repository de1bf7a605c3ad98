"""Sprint analysis: what a coach reads from a recording (the sprint model, splits, the
force-velocity profile, steps, posture). ``analyze_sprint`` runs it all; ``write_profile``
writes profile.json, CSV tables, plots and an HTML page."""
from .analysis import SprintAnalysis, analyze_sprint
from .force_velocity import air_density, force_velocity
from .model_fit import SprintFit, fit_sprint
from .profile_output import write_profile

__all__ = ["analyze_sprint", "SprintAnalysis", "fit_sprint", "SprintFit", "force_velocity", "air_density",
           "write_profile"]
