"""Registration of scans of any topology to the template: coarse placement, statistical fit, refinement."""

from .prior import ShapePrior, fit_prior, prior_from_basis
from .register import Quality, Registration, RegistrationSettings, register_surface

__all__ = ["ShapePrior", "fit_prior", "prior_from_basis", "Quality", "Registration", "RegistrationSettings",
           "register_surface"]
