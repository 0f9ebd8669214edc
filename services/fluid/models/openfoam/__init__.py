"""OpenFOAM (interFoam v1912) fluid model: case generation, runner and sampling."""

from services.fluid.models.openfoam.run import OpenFoamError, OpenFoamRun

__all__ = ["OpenFoamError", "OpenFoamRun"]
