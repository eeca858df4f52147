"""python -m studies.actuator_comparison: (30), the bounded robust controller
and the sampled sliding mode on the same Monte Carlo rows
(studies.beyond.actuator_comparison)."""

from studies.beyond.actuator_comparison import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
