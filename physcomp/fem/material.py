"""Isotropic elastic materials: Young's modulus, Poisson's ratio, density; named presets."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from physcomp.errors import ConfigError, InvalidValue
from physcomp.settings import config_dir, from_mapping, load_yaml, preset


@dataclass(frozen=True)
class Material:
    """A homogeneous isotropic material (SI units)."""

    E: float = 5.0e5
    """Young's modulus [Pa]. SPEC default 5e5 (the paper also uses 5e4 for soft shapes)."""
    nu: float = 0.45
    """Poisson's ratio [-], in [0, 0.5)."""
    rho: float = 1000.0
    """Mass density [kg/m^3]."""
    name: str = "custom"
    """Preset name, or 'custom'."""

    def __post_init__(self):
        if not self.E > 0 or self.E != self.E or self.E == float("inf"):
            raise InvalidValue(f"E must be a positive finite number [Pa], got {self.E}")
        if not 0.0 <= self.nu < 0.5:
            raise InvalidValue(f"nu must lie in [0, 0.5), got {self.nu}")
        if not self.rho > 0 or self.rho == float("inf"):
            raise InvalidValue(f"rho must be a positive finite number [kg/m^3], got {self.rho}")


def lame(material: Material) -> tuple[float, float]:
    """Lame parameters (mu, lambda) [Pa] from E and nu."""
    E, nu = material.E, material.nu
    return E / (2.0 * (1.0 + nu)), E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))


def material_presets() -> dict[str, Material]:
    """The named presets of ``configs/materials.yaml``."""
    path = config_dir() / "materials.yaml"
    data = load_yaml(path)
    out = {}
    for name, spec in data.get("presets", {}).items():
        fields = {k: v for k, v in spec.items() if k in ("E", "nu", "rho")}
        out[name] = from_mapping(Material, {**fields, "name": name}, f"{path}:{name}")
    return out


def load_material(spec: str | Mapping | Material | None = None,
                  base: Material | None = None) -> Material:
    """A Material from a preset name, a mapping of overrides ({E, nu, rho}) or a Material.

    A mapping overrides the fields of ``base`` (default: the SPEC default material); a mapping
    with a ``preset`` key starts from that preset.
    """
    if isinstance(spec, Material):
        return spec
    base = base or Material()
    if spec is None:
        return base
    if isinstance(spec, str):
        return preset(material_presets(), spec, "material")
    if isinstance(spec, Mapping):
        spec = dict(spec)
        if "preset" in spec:
            base = load_material(spec.pop("preset"))
        merged = {"E": base.E, "nu": base.nu, "rho": base.rho, "name": base.name}
        if spec:
            merged["name"] = "custom"
        merged.update(spec)
        return from_mapping(Material, merged, "material")
    raise ConfigError(f"material: expected a preset name or a mapping, got {spec!r}")
