"""Physical parameters of the paper's planar two-link free flyer (MODEL.md).

The geometry reading (the paper shows it only as a figure) is documented in
docs/model.md and in each SDF file: with
e(phi) = [cos phi, sin phi] and absolute angles phi0 = q0, phi1 = q0 + q1,
phi2 = q0 + q1 + q2,

- joint 1 sits at J1 = r0 + b0 e(phi0), the link-1 COM at J1 + a1 e(phi1);
- joint 2 sits at J2 = J1 + (a1 + b1) e(phi1), the link-2 COM at J2 + a2 e(phi2);
- the end effector is E = J2 + (a2 + b2) e(phi2) and the target (welded to
  link 2) has its COM at E + a3 e(phi2 + qt).
"""

import dataclasses
import math

__all__ = ["PlanarFreeFlyerParameters", "NOMINAL_PARAMETERS", "ACTUAL_PARAMETERS"]


@dataclasses.dataclass(frozen=True)
class PlanarFreeFlyerParameters:
    """Masses (kg), inertias about the COM (kg m^2), lengths (m), angle (rad)."""

    m0: float
    m1: float
    m2: float
    mt: float
    I0: float
    I1: float
    I2: float
    It: float
    b0: float
    a1: float
    b1: float
    a2: float
    b2: float
    a3: float
    qt: float

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not math.isfinite(value):
                raise ValueError(f"{field.name}={value!r} must be finite")
            if field.name != "qt" and value <= 0:
                raise ValueError(f"{field.name}={value!r} must be > 0")

    @property
    def total_mass(self) -> float:
        return self.m0 + self.m1 + self.m2 + self.mt


# The controller's model (paper, Section 4: the starred values).
NOMINAL_PARAMETERS = PlanarFreeFlyerParameters(
    m0=60.0, m1=6.0, m2=5.0, mt=10.0,
    I0=22.5, I1=1.125, I2=0.9375, It=2.0,
    b0=0.75, a1=0.75, b1=0.75, a2=0.75, b2=0.75, a3=0.5,
    qt=math.pi / 6,
)  # fmt: skip

# The simulated plant (paper, Section 4: the actual values).
ACTUAL_PARAMETERS = PlanarFreeFlyerParameters(
    m0=64.0, m1=7.2, m2=5.6, mt=16.0,
    I0=24.8, I1=1.44, I2=1.2, It=2.7,
    b0=0.75, a1=0.75, b1=0.75, a2=0.75, b2=0.75, a3=0.62,
    qt=math.pi / 6,
)  # fmt: skip
