"""python -m studies.spatial_limits: the spatial benchmark behind torque and
rate limits (studies.beyond.spatial_limits)."""

from studies.beyond.spatial_limits import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
