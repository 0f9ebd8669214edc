"""The scene: scenario schema (validation with clear errors) and the 2D scene built from it."""

from services.scene.builder import build_scene, load_scene
from services.scene.errors import ScenarioError
from services.scene.load import load_scenario, parse_scenario_text
from services.scene.model import Block, Gauges, Material, PorousLayer, Probes, Scene, Wall
from services.scene.schema import Scenario

__all__ = [
    "Block",
    "Gauges",
    "Material",
    "PorousLayer",
    "Probes",
    "Scenario",
    "ScenarioError",
    "Scene",
    "Wall",
    "build_scene",
    "load_scenario",
    "load_scene",
    "parse_scenario_text",
]
