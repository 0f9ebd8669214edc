"""Fluid models: `analytic` (solitary wave + Goda/Takahashi), `sgn` (1D Serre-Green-Naghdi)."""
