"""Fluid unit: reduced wave models (analytic, Serre-Green-Naghdi) behind the Unit contract."""
