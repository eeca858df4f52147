"""python -m studies.settling_time: the settling study (studies.beyond.settling)."""

from studies.beyond.settling import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
